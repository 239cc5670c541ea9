"""The GPU kit (make gpu-kit) and scripts/gpu-bench.sh, exercised here without a GPU: the kit
fits, and the script runs every step on llvmpipe, installed from the kit with no index into a
machine built as the GPU machine is (its python3 a CPython 3.12 virtualenv holding only the
packages that machine has, tests/data/gpu-machine.lock)."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

CACHE = ROOT / ".gpu-kit-cache"  # the downloaded wheels and debs, kept between runs (gitignored)
SCRIPT = str(ROOT / "scripts" / "gpu-bench.sh")
STEPS = {
    "goldens", "bench render", "bench finish", "bench encode", "bench frames",
    "bench http", "render 4096x4096",
}  # fmt: skip


def _python312() -> str | None:
    """A CPython 3.12 that runs here, if there is one (a pyenv shim may name one it lacks)."""
    candidates = [
        shutil.which("python3.12"),
        *map(str, sorted(Path.home().glob(".pyenv/versions/3.12*/bin/python3.12"))),
        "/usr/bin/python3.12",
    ]
    for c in candidates:
        if c and Path(c).exists():
            ran = subprocess.run([c, "-c", "import venv"], capture_output=True, timeout=30)
            if ran.returncode == 0:
                return c
    return None


@pytest.fixture(scope="module")
def kit(tmp_path_factory: pytest.TempPathFactory) -> Path:
    kit = tmp_path_factory.mktemp("kit") / "gpu-kit"
    r = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "gpu_kit.py"), "--out", str(kit), "--cache", str(CACHE)],
        capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    return kit


def test_the_gpu_kit_fits_and_carries_the_egl_loaders(kit: Path) -> None:
    report = json.loads((kit / "kit.json").read_text())
    size = sum(p.stat().st_size for p in kit.rglob("*") if p.is_file())
    # kit.json reports the kit's size before it is written itself
    assert size - (kit / "kit.json").stat().st_size == report["bytes"]
    # with the working tree (its tracked files, a few MiB) under the device's 64 MiB carry
    tree = subprocess.run(
        ["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True
    ).stdout.split(b"\0")
    tracked = sum(
        (ROOT / f.decode()).stat().st_size for f in tree if f and (ROOT / f.decode()).is_file()
    )
    assert size <= 60 * 2**20 and size + tracked < 64 * 2**20, (size, tracked)
    names = {w.split("-")[0].lower() for w in report["wheels"]}
    assert {"toonlit", "moderngl", "glcontext", "fastapi", "pydantic_core"} <= names
    assert not names & {"numpy", "pillow", "pytest"}  # the GPU machine has its own
    assert "CesiumMilkTruck.glb" in report["assets"]
    debs = {d.split("_")[0] for d in report["debs"]}
    assert {"libglvnd0", "libegl1", "libgl1", "libglx0"} <= debs, report["left_out"]
    assert all(d.endswith("_amd64.deb") for d in report["debs"])


@pytest.fixture(scope="module")
def gpu_machine(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of commands whose python3 is the GPU machine's: a CPython 3.12 virtualenv with
    numpy, Pillow, prometheus-client, httpx, tqdm and pytest alone, at hash-checked versions."""
    python312 = _python312()
    if python312 is None:
        pytest.skip(
            "this machine has no CPython 3.12, so the GPU machine's python3 cannot be built"
        )
    venv = tmp_path_factory.mktemp("machine") / "venv"
    subprocess.run([python312, "-m", "venv", str(venv)], check=True, timeout=120)
    got = subprocess.run(
        [str(venv / "bin" / "python3"), "-m", "pip", "install", "-q", "--require-hashes",
         "--only-binary=:all:", "-r", str(ROOT / "tests" / "data" / "gpu-machine.lock")],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert got.returncode == 0, got.stderr
    return venv / "bin"


def _machine_env(bin_dir: Path, out: Path) -> dict[str, str]:
    env = {
        k: v for k, v in os.environ.items() if not k.startswith(("PIP_", "PYTHON", "VIRTUAL_ENV"))
    }
    # no network: anything that tried one would meet a closed port (loopback stays reachable)
    dead = "http://127.0.0.1:9"
    env |= {"PATH": f"{bin_dir}:{env['PATH']}", "OUT": str(out), "http_proxy": dead,
            "https_proxy": dead, "HTTP_PROXY": dead, "HTTPS_PROXY": dead,
            "no_proxy": "127.0.0.1,localhost", "NO_PROXY": "127.0.0.1,localhost"}  # fmt: skip
    return env


def test_the_gpu_bench_script_runs_as_on_the_gpu_machine(
    kit: Path, gpu_machine: Path, tmp_path: Path
) -> None:
    """`scripts/gpu-bench.sh --allow-llvmpipe --quick` from the built kit, with python3 the
    machine's virtualenv and the kit's own EGL loader (--kit-egl: this machine has one, the GPU
    machine may not): every step runs and every figure is in the table."""
    out = tmp_path / "out"
    env = _machine_env(gpu_machine, out)
    env["TMPDIR"] = str(tmp_path)
    which = subprocess.run(["python3", "-c", "import sys; print(sys.prefix)"], env=env,
                           capture_output=True, text=True, check=True)  # fmt: skip
    assert Path(which.stdout.strip()) == gpu_machine.parent  # python3 is the machine's
    r = subprocess.run(
        ["bash", SCRIPT, "--kit", str(kit), "--kit-egl", "--allow-llvmpipe", "--quick"],
        env=env, capture_output=True, text=True, timeout=540, cwd=ROOT,
    )  # fmt: skip
    log = r.stdout[-3000:] + r.stderr[-3000:]
    assert r.returncode == 0, log
    assert "wheels installed into" in r.stdout and "EGL loader from the kit" in r.stdout, log
    # the EGL devices and the renderer are printed before any figure
    first_figure = r.stdout.index("gpu-bench: goldens:")
    assert -1 < r.stdout.find("EGL devices") < first_figure, log
    assert -1 < r.stdout.find("GL renderer") < first_figure, log
    report = json.loads((out / "gpu-bench.json").read_text())
    assert "llvmpipe" in report["gl_renderer"]
    assert report["python"].startswith("3.12")
    assert len(report["egl"]["devices"]) >= 1
    steps = report["steps"]
    assert set(steps) == STEPS
    assert all(s["ok"] for s in steps.values()), {k: s.get("error") for k, s in steps.items()}
    goldens = steps["goldens"]["result"]
    assert goldens and all(v.get("identical") for v in goldens.values() if "skipped" not in v)
    table = (out / "gpu-bench.md").read_text()
    rows = dict(re.findall(r"^\| (.+?) \| (.+?) \|$", table, re.M))
    rows.pop("step")  # the header
    assert "llvmpipe" in rows["GL renderer"]
    assert re.fullmatch(r"(\d+) of \1", rows["goldens identical"]), rows["goldens identical"]
    assert float(rows["render: standard scene 512x512 to PNG (median ms)"]) > 0
    assert float(rows["render: against the fair floor"].rstrip("x")) > 0
    for name in ("bench finish", "bench encode", "bench frames", "bench http"):
        assert re.search(r"\d", rows[name]), (name, rows[name])
    assert re.fullmatch(r"1 client: [\d.]+ req/s, 8 clients: [\d.]+ req/s", rows["http 1 worker"])
    assert float(rows["render 4096x4096 to PNG (median ms)"]) > 0
    assert not [k for k in rows if "FAILED" in k]


def test_the_gpu_bench_script_refuses_llvmpipe_unless_told(tmp_path: Path) -> None:
    env = {**os.environ, "OUT": str(tmp_path / "out"), "PYTHON": sys.executable}
    refused = subprocess.run(
        ["bash", SCRIPT, "--no-install", "--quick"], env=env, capture_output=True, text=True, timeout=120
    )  # fmt: skip
    assert refused.returncode == 3 and "not the GPU" in refused.stderr
    assert "EGL devices" in refused.stdout  # said before it stops
    missing = subprocess.run(
        ["bash", SCRIPT, "--kit", str(tmp_path / "nothing")], env=env, capture_output=True,
        text=True, timeout=60,
    )  # fmt: skip
    assert missing.returncode == 2 and "no kit at" in missing.stderr
