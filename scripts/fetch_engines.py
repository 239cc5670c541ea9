"""The game engines the sheet tests load in headless Chromium (tests/test_engines.py): Phaser 3
and PixiJS 8, fetched once by `make test`'s set-up from the npm registry, each checked against
the sha512 pinned here, into tests/.engines/ (ignored by git). Only each engine's browser build
is kept. Nothing at test time reaches the network.

Run: python3 scripts/fetch_engines.py
"""

from __future__ import annotations

import base64
import hashlib
import io
import sys
import tarfile
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEST = ROOT / "tests" / ".engines"
# name, version, the registry's integrity (sha512), the file kept from the package
ENGINES = (
    (
        "phaser",
        "3.90.0",
        "sha512-/cziz/5ZIn02uDkC9RzN8VF9x3Gs3XdFFf9nkiMEQT3p7hQlWuyjy4QWosU802qqno2YSLn2BfqwOKLv/sSVfQ==",
        "package/dist/phaser.min.js",
    ),
    (
        "pixi.js",
        "8.23.0",
        "sha512-RkWSwo+mAR0d7MKnJ20IjKkWGPdFh1C0adBRYYLa+SGdxTfbrr6RnQyZZRwjBaG/bDAIQqgBcTBbiNsN6iKFVQ==",
        "package/dist/pixi.min.js",
    ),
)


def integrity_holds(data: bytes, integrity: str) -> bool:
    """Whether `data` has the npm registry's `integrity` ("sha512-<base64>")."""
    algo, _, want = integrity.partition("-")
    return base64.b64encode(hashlib.new(algo, data).digest()).decode() == want


def kept(name: str, version: str, member: str) -> Path:
    return DEST / f"{name}-{version}" / Path(member).name


def main() -> int:
    for name, version, integrity, member in ENGINES:
        target = kept(name, version, member)
        if target.is_file():
            continue
        url = f"https://registry.npmjs.org/{name}/-/{name.split('/')[-1]}-{version}.tgz"
        try:
            data = urllib.request.urlopen(url, timeout=120).read()
        except OSError as e:
            print(f"fetch_engines: cannot reach the npm registry ({e})", file=sys.stderr)
            return 1
        if not integrity_holds(data, integrity):
            print(f"fetch_engines: {name} {version} does not match its pinned hash", file=sys.stderr)
            return 1
        with tarfile.open(fileobj=io.BytesIO(data), mode="r:gz") as tar:
            source = tar.extractfile(member)
            if source is None:
                print(f"fetch_engines: {name} {version} has no {member}", file=sys.stderr)
                return 1
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(source.read())
    return 0


if __name__ == "__main__":
    sys.exit(main())
