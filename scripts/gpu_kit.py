"""make gpu-kit: the wheels a GPU machine needs to run scripts/gpu-bench.sh, built here.

The GPU machine that may be lent reaches no network, runs Python 3.12 (itself a virtualenv) with
numpy, Pillow, prometheus-client, httpx, tqdm and pytest, may lack the EGL loader libraries
(libglvnd, libEGL, libGL: the device guide says to bring them), and takes at most 64 MiB of files
with the working tree. So the kit holds x86-64 CPython 3.12 wheels of every other runtime
dependency, at the versions requirements.lock pins (the image's), the project's own wheel, the
loader packages as Debian .debs for amd64 (debs/, unpacked by gpu-bench.sh only where the GL
library is missing), and the shared test models the golden scenes read, within KIT_LIMIT. What
does not fit, or could not be had, is left out and named in kit.json, with the figures that need
it; gpu-bench.sh reads that.

Run: .venv/bin/python scripts/gpu_kit.py [--out gpu-kit] [--cache .gpu-kit-cache]
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
KIT_LIMIT = 60 * 2**20  # with the working tree (about 3 MiB) under the machine's 64 MiB
# what the GPU machine has already: its own versions are used
ON_THE_MACHINE = {"numpy", "pillow", "prometheus-client", "httpx", "tqdm", "pytest"}
PLATFORMS = [
    "manylinux_2_28_x86_64",
    "manylinux_2_27_x86_64",
    "manylinux_2_24_x86_64",
    "manylinux_2_17_x86_64",
    "manylinux2014_x86_64",
    "manylinux_2_5_x86_64",
    "manylinux1_x86_64",
]
# the EGL and GL loaders (libglvnd) that the device guide names; glcontext opens libEGL.so.1 and
# libGL.so.1 (renderer/gl/context.py), and libglvnd finds NVIDIA's vendor library through them
EGL_DEBS = ["libglvnd0", "libegl1", "libgl1", "libglx0", "libopengl0", "libgles2"]
# what each optional part is needed for, should it be left out
NEEDED_FOR = {
    "openimageio": "texture decoding: the golden scenes with textures (duck, truck) and bench "
    "finish and frames' textured models; bench render, encode and http do not need it",
    "dracopy": "Draco-compressed models (none of the benchmarks)",
    **{
        n: "a machine without the EGL/GL loader libraries (every figure); one that has them "
        "needs nothing from debs/"
        for n in EGL_DEBS
    },
}
# the shared test models the golden scenes read (tests/golden.py)
ASSETS = ["rgb_cube_with_primitives.gltf", "CesiumMilkTruck.glb"]


def pinned(lock: Path) -> dict[str, str]:
    """name -> version of every package requirements.lock pins."""
    out = {}
    for line in lock.read_text().splitlines():
        m = re.match(r"^([A-Za-z0-9_.\-]+)==([^\s;\\]+)", line)
        if m:
            out[m.group(1).lower().replace("_", "-")] = m.group(2)
    return out


def download(specs: list[str], dest: Path) -> None:
    dest.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "pip", "download", "-q", "--no-deps", "--only-binary=:all:"]
    cmd += ["--python-version", "3.12", "--implementation", "cp", "-d", str(dest)]
    for p in PLATFORMS:
        cmd += ["--platform", p]
    subprocess.run([*cmd, *specs], check=True)


def download_debs(names: list[str], cache: Path) -> dict[str, str]:
    """The amd64 .debs of `names` into cache/debs, with their own package lists (so neither the
    system's lists nor its architecture matter); returns name -> why for those that failed."""
    debs = cache / "debs"
    have = {p.name.split("_")[0] for p in debs.glob("*.deb")}
    wanted = [n for n in names if n not in have]
    if not wanted:
        return {}
    lists = cache / "apt-lists"
    (lists / "partial").mkdir(parents=True, exist_ok=True)
    debs.mkdir(parents=True, exist_ok=True)
    opts = ["-qq", "-oAPT::Architecture=amd64", "-oAPT::Architectures=amd64",
            f"-oDir::State::Lists={lists}"]  # fmt: skip
    why = "apt-get download failed"
    try:
        subprocess.run(["apt-get", *opts, "update"], check=True, capture_output=True, timeout=300)
        subprocess.run(
            ["apt-get", *opts, "download", *wanted],
            check=True, capture_output=True, timeout=300, cwd=debs,
        )  # fmt: skip
    except (OSError, subprocess.SubprocessError) as e:
        why = f"apt-get download failed ({type(e).__name__}: {str(e)[:200]})"
    have = {p.name.split("_")[0] for p in debs.glob("*.deb")}
    return {n: why for n in names if n not in have}


def wheel_name(path: Path) -> str:
    return path.name.split("-")[0].lower().replace("_", "-")


def build(out: Path, cache: Path) -> dict[str, object]:
    versions = pinned(ROOT / "requirements.lock")
    wanted = {n: v for n, v in versions.items() if n not in ON_THE_MACHINE}
    download([f"{n}=={v}" for n, v in sorted(wanted.items())], cache)
    if out.exists():
        shutil.rmtree(out)
    wheels = out / "wheels"
    wheels.mkdir(parents=True)
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels), str(ROOT)],
        check=True,
    )
    have = {wheel_name(p): p for p in cache.glob("*.whl")}
    missing = {
        n: "no CPython 3.12 x86-64 wheel of the pinned version" for n in wanted if n not in have
    }
    for n in wanted:
        if n in have:
            shutil.copy2(have[n], wheels / have[n].name)
    failed_debs = download_debs(EGL_DEBS, cache)
    (out / "debs").mkdir()
    for deb in sorted((cache / "debs").glob("*.deb")):
        if deb.name.split("_")[0] in EGL_DEBS:
            shutil.copy2(deb, out / "debs" / deb.name)
    assets = out / "assets"
    assets.mkdir()
    shared = ROOT.parent / "shared" / "assets"
    for name in ASSETS:
        for src in (shared / name, ROOT / "examples" / "models" / name):
            if src.is_file():
                shutil.copy2(src, assets / name)
                break

    def size() -> int:
        return sum(p.stat().st_size for p in out.rglob("*") if p.is_file())

    left_out: dict[str, str] = {n: why for n, why in missing.items()}
    left_out |= failed_debs
    # over the limit: the largest optional wheels go first, each named with what needs it
    for name in ("openimageio", "dracopy"):
        if size() <= KIT_LIMIT:
            break
        for p in wheels.glob("*.whl"):
            if wheel_name(p) == name:
                p.unlink()
                left_out[name] = f"over the kit's size limit; needed for {NEEDED_FOR[name]}"
    report = {
        "python": "3.12",
        "platform": "manylinux x86-64",
        "bytes": size(),
        "limit": KIT_LIMIT,
        "wheels": sorted(p.name for p in wheels.glob("*.whl")),
        "debs": sorted(p.name for p in (out / "debs").glob("*.deb")),
        "assets": sorted(p.name for p in assets.iterdir()),
        "on_the_machine": sorted(ON_THE_MACHINE),
        "left_out": left_out,
        "needed_for": {n: NEEDED_FOR.get(n, "") for n in left_out},
    }
    (out / "kit.json").write_text(json.dumps(report, indent=1))
    if report["bytes"] > KIT_LIMIT:  # type: ignore[operator]
        raise SystemExit(f"gpu-kit: {report['bytes']} bytes, over the limit {KIT_LIMIT}")
    return report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "gpu-kit"))
    ap.add_argument("--cache", default=str(ROOT / ".gpu-kit-cache"))
    args = ap.parse_args()
    report = build(Path(args.out), Path(args.cache))
    mib = report["bytes"] / 2**20  # type: ignore[operator]
    print(f"gpu-kit: {len(report['wheels'])} wheels, {mib:.1f} MiB in {args.out}")  # type: ignore[arg-type]
    for name, why in report["left_out"].items():  # type: ignore[attr-defined]
        print(f"  left out {name}: {why}")


if __name__ == "__main__":
    main()
