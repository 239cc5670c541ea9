"""The GPU kit (make gpu-kit) and scripts/gpu-bench.sh, exercised here without a GPU: the kit
fits and installs with no index, and the script runs every step on llvmpipe when told to."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

from tests.conftest import ROOT

CACHE = ROOT / ".gpu-kit-cache"  # the downloaded wheels, kept between runs (gitignored)


def _kit_platforms() -> list[str]:
    """The wheel platforms the kit builder downloads for (scripts/gpu_kit.py)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("gpu_kit", ROOT / "scripts" / "gpu_kit.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return list(module.PLATFORMS)


PLATFORMS = _kit_platforms()


def _pip(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "pip", *args], capture_output=True, text=True, timeout=600
    )


def _python312() -> str | None:
    """A CPython 3.12 that runs here, if there is one (a pyenv shim may name one it lacks)."""
    candidates = [
        shutil.which("python3.12"),
        *map(str, Path.home().glob(".pyenv/versions/3.12*/bin/python3.12")),
    ]
    for c in candidates:
        if c and subprocess.run([c, "-c", "pass"], capture_output=True, timeout=30).returncode == 0:
            return c
    return None


def test_the_gpu_kit_fits_and_installs_into_an_empty_target_with_no_index(tmp_path: Path) -> None:
    kit = tmp_path / "gpu-kit"
    r = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "gpu_kit.py"), "--out", str(kit), "--cache", str(CACHE)],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    report = json.loads((kit / "kit.json").read_text())
    size = sum(p.stat().st_size for p in kit.rglob("*") if p.is_file())
    # kit.json reports the kit's size before it is written itself
    assert size - (kit / "kit.json").stat().st_size == report["bytes"]
    assert size <= 60 * 2**20
    names = {w.split("-")[0].lower() for w in report["wheels"]}
    assert {"toonlit", "moderngl", "glcontext", "fastapi", "pydantic_core"} <= names
    assert not names & {"numpy", "pillow", "pytest"}  # the GPU machine has its own
    assert "CesiumMilkTruck.glb" in report["assets"]
    # the machine's own packages, as wheels, stand in for what it has installed
    machine = CACHE / "machine"
    got = _pip(
        "download", "-q", "--no-deps", "--only-binary=:all:", "--python-version", "3.12",
        "--implementation", "cp", *[f"--platform={p}" for p in PLATFORMS], "-d", str(machine),
        "numpy", "pillow", "prometheus-client", "httpx", "httpcore", "certifi", "sniffio",
        "tqdm", "pytest", "iniconfig", "pluggy",
    )  # fmt: skip
    assert got.returncode == 0, got.stderr
    target = tmp_path / "target"
    installed = _pip(
        "install", "-q", "--no-index", "--find-links", str(kit / "wheels"),
        "--find-links", str(machine), "--target", str(target), "--python-version", "3.12",
        "--implementation", "cp", *[f"--platform={p}" for p in PLATFORMS],
        "--only-binary=:all:", "toonlit",
    )  # fmt: skip
    assert installed.returncode == 0, installed.stderr
    for package in ("renderer", "service", "schemas", "moderngl", "OpenImageIO", "fastapi"):
        assert (target / package).exists(), package
    python312 = _python312()
    if python312:  # this machine has one too: the installed kit creates an EGL context
        code = (
            "import sys; sys.path.insert(0, sys.argv[1]); "
            "from renderer.gl.context import create_context, renderer_name; "
            "print(renderer_name(create_context()))"
        )
        ran = subprocess.run(
            [python312, "-c", code, str(target)], capture_output=True, text=True, timeout=120
        )
        assert ran.returncode == 0 and "llvmpipe" in ran.stdout, ran.stderr


def test_the_gpu_bench_script_runs_every_step_on_llvmpipe_when_told_to(tmp_path: Path) -> None:
    env = {**os.environ, "OUT": str(tmp_path / "out"), "PYTHON": sys.executable}
    script = str(ROOT / "scripts" / "gpu-bench.sh")
    refused = subprocess.run(
        ["bash", script, "--no-install", "--quick"], env=env, capture_output=True, text=True, timeout=120
    )  # fmt: skip
    assert refused.returncode == 3 and "not the GPU" in refused.stderr
    r = subprocess.run(
        ["bash", script, "--no-install", "--allow-llvmpipe", "--quick"],
        env=env, capture_output=True, text=True, timeout=480,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    report = json.loads((tmp_path / "out" / "gpu-bench.json").read_text())
    assert "llvmpipe" in report["gl_renderer"]
    steps = report["steps"]
    assert set(steps) == {
        "goldens", "bench render", "bench finish", "bench encode", "bench frames",
        "bench http", "render 4096x4096",
    }  # fmt: skip
    assert all(s["ok"] for s in steps.values()), {k: s.get("error") for k, s in steps.items()}
    goldens = steps["goldens"]["result"]
    assert goldens and all(v.get("identical") for v in goldens.values() if "skipped" not in v)
    table = (tmp_path / "out" / "gpu-bench.md").read_text()
    assert "| GL renderer |" in table and "render 4096x4096" in table and "http 1 worker" in table
