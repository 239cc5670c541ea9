"""The three.js files the viewer reference test loads (tests/test_viewer_reference.py), fetched
once by `make test`'s set-up from the npm registry and checked against the registry's sha512,
into tests/.three/ (ignored by git). Only the module build and the glTF loader with what it
imports are kept. Nothing at test time reaches the network.

Run: python3 scripts/fetch_three.py
"""

from __future__ import annotations

import io
import json
import sys
import tarfile
import urllib.request
from pathlib import Path

from fetch_engines import integrity_holds  # scripts/, beside this file

VERSION = "0.187.0"  # three.js r187, the release the issue compared against
ROOT = Path(__file__).resolve().parent.parent
DEST = ROOT / "tests" / ".three"
KEEP = (
    "package/build/three.module.js",
    "package/build/three.core.js",
    "package/examples/jsm/loaders/GLTFLoader.js",
    "package/examples/jsm/utils/BufferGeometryUtils.js",
    "package/examples/jsm/utils/SkeletonUtils.js",
    # the decoders of compressed files (KHR_draco_mesh_compression, EXT_meshopt_compression)
    "package/examples/jsm/loaders/DRACOLoader.js",
    "package/examples/jsm/libs/draco/gltf/draco_decoder.js",
    "package/examples/jsm/libs/draco/gltf/draco_wasm_wrapper.js",
    "package/examples/jsm/libs/draco/gltf/draco_decoder.wasm",
    "package/examples/jsm/libs/meshopt_decoder.module.js",
)
OPTIONAL = ("package/build/three.core.js",)  # exists from r171 on


def main() -> int:
    stamp = DEST / "VERSION"
    kept = [DEST / _relative(n) for n in KEEP if n not in OPTIONAL]
    if stamp.is_file() and stamp.read_text().strip() == VERSION and all(f.is_file() for f in kept):
        return 0
    url = f"https://registry.npmjs.org/three/{VERSION}"
    try:
        meta = json.load(urllib.request.urlopen(url, timeout=60))
        data = urllib.request.urlopen(meta["dist"]["tarball"], timeout=120).read()
    except OSError as e:
        print(
            f"fetch_three: cannot reach the npm registry ({e}); the viewer test needs it once",
            file=sys.stderr,
        )
        return 1
    if not integrity_holds(data, meta["dist"]["integrity"]):
        print(f"fetch_three: three {VERSION} does not match the registry's hash", file=sys.stderr)
        return 1
    DEST.mkdir(parents=True, exist_ok=True)
    with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
        for name in KEEP:
            try:
                member = tar.extractfile(name)
            except KeyError:
                member = None
            if member is None:
                if name in OPTIONAL:
                    continue
                print(f"fetch_three: three {VERSION} has no {name}", file=sys.stderr)
                return 1
            out = DEST / _relative(name)
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_bytes(member.read())
    stamp.write_text(VERSION + "\n")
    print(f"fetch_three: three.js {VERSION} in {DEST}")
    return 0


def _relative(name: str) -> str:
    # build/ and jsm/ as the package lays them out: the loader imports ../utils/
    return name.removeprefix("package/").removeprefix("examples/")


if __name__ == "__main__":
    sys.exit(main())
