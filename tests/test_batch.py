"""`toonlit batch` through the real command line: manifests, resume, shards, failures, and the
container and Kubernetes recipes."""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest

from service.batch import parse_shard, shard_of
from service.render import STAGES
from tests.conftest import EXAMPLES, ROOT, TOONLIT

VARIATIONS = 14
SCENES = len(list(EXAMPLES.glob("*.json"))) + VARIATIONS  # what make_source writes


def make_source(root: Path) -> Path:
    """The examples and generated variations of a small toon scene: SCENES scenes."""
    src = root / "scenes"
    shutil.copytree(EXAMPLES, src, ignore=shutil.ignore_patterns("README.md"))
    for i in range(VARIATIONS):
        scene = {
            "mesh": {"builtin": ["sphere", "torus", "knot", "cube"][i % 4], "detail": 2 + i % 3},
            "image": {"width": 96, "height": 96},
            "lights": [
                {
                    "kind": "directional",
                    "direction": [-1.0 + 0.15 * i, -1.0, -1.0],
                    "color": [255, 0, 255, 255],
                }
            ],
            "channels": {
                "color0": {"lighting": False},
                "color1": {"lighting": True, "diffuse": "clamp", "attenuation": "none"},
            },
            "registers": {
                "material1": [255, 64 * (i % 4), 255, 255],
                "ambient1": [20 + 5 * i, 255, 0, 255],
            },
            "texgens": [{"source": "color1"}],
            "textures": [
                {"rows": [[[30, 20, 60, 255], [120, 60, 140, 255], [250, 200, 170, 255]]] * 4}
            ],
            "stages": [{"preset": "replace"}],
            "accuracy": ["hardware", "fast", "reference"][i % 3],
        }
        (src / "variations").mkdir(exist_ok=True)
        (src / "variations" / f"v{i:02d}.json").write_text(json.dumps(scene))
    return src


def batch(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [TOONLIT, "batch", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )


def without_timings(manifest: dict[str, Any]) -> dict[str, Any]:
    """Manifests are equal but for the measured timings (and which shard wrote them)."""
    scenes = [{k: v for k, v in s.items() if k != "timings_ms"} for s in manifest["scenes"]]
    return {"scenes": scenes, "summary": manifest["summary"]}


def tree(out: Path) -> dict[str, bytes]:
    """Every output file of a run, by relative path (records and manifests hold timings, and
    each shard's writer lock is named for its shard)."""
    return {
        p.relative_to(out).as_posix(): p.read_bytes()
        for p in sorted(out.rglob("*"))
        if p.is_file()
        and p.name != "record.json"
        and not p.name.startswith("manifest")
        and not (p.name.startswith(".toonlit-batch-") and p.suffix == ".lock")
    }


@pytest.fixture(scope="module")
def source(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_source(tmp_path_factory.mktemp("batch"))


@pytest.fixture(scope="module")
def reference_run(source: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reference") / "out"
    r = batch(str(source), "--out", str(out), "--jobs", "2")
    assert r.returncode == 0, r.stderr
    return out


def test_batch_over_the_examples_and_variations_writes_a_manifest_whose_hashes_match(
    reference_run: Path,
) -> None:
    manifest = json.loads((reference_run / "manifest.json").read_text())
    assert manifest["summary"] == {"scenes": SCENES, "done": SCENES, "failed": 0}
    for scene in manifest["scenes"]:
        assert scene["status"] == "done" and "final.png" in {o["file"] for o in scene["outputs"]}
        assert set(scene["timings_ms"]) >= {*STAGES, "total"}
        for item in scene["outputs"]:
            data = (reference_run / scene["id"] / item["file"]).read_bytes()
            assert hashlib.sha256(data).hexdigest() == item["sha256"]


def test_progress_bar_reports_done_failed_rate_and_eta(source: Path, tmp_path: Path) -> None:
    r = batch(str(source / "variations"), "--out", str(tmp_path / "o"))
    assert r.returncode == 0
    lines = r.stderr.strip().splitlines()
    assert re.search(
        r"\[#+\] 14/14 done 14, failed 0, skipped 0, [\d.]+ scenes/s, ETA 0s", lines[-1]
    ), lines[-1]
    assert len(lines) == len(set(lines))  # the last line once, not twice
    # no estimate from the first render alone (it carries the workers' start-up)
    assert "ETA ?" in lines[0] and "1/14" in lines[0]
    assert r.stdout.strip() == "14 scenes: 14 rendered, 0 failed, 0 skipped"


def test_a_killed_run_resumes_and_matches_an_uninterrupted_one(
    source: Path, reference_run: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [TOONLIT, "batch", str(source), "--out", str(out)],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )

    deadline = time.monotonic() + 120
    # a scene's "started" mark is a record.json too, until it ends
    while len(_done_records(out)) < 3 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert proc.poll() is None, "the batch finished before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = [
        p for p in out.glob("*/record.json") if json.loads(p.read_text())["status"] == "done"
    ]
    assert 3 <= len(finished) < SCENES
    assert not (out / "manifest.json").exists()
    r = batch(str(source), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert (
        f"{SCENES} scenes: {SCENES - len(finished)} rendered, 0 failed, {len(finished)} skipped"
        in r.stdout
    )
    assert tree(out) == tree(reference_run)  # byte for byte
    assert without_timings(json.loads((out / "manifest.json").read_text())) == without_timings(
        json.loads((reference_run / "manifest.json").read_text())
    )


def test_a_changed_scene_is_rendered_again(source: Path, tmp_path: Path) -> None:
    src = tmp_path / "src"
    shutil.copytree(source / "variations", src)
    out = tmp_path / "out"
    assert batch(str(src), "--out", str(out)).returncode == 0
    scene = json.loads((src / "v03.json").read_text())
    scene["registers"]["ambient1"] = [200, 255, 0, 255]
    (src / "v03.json").write_text(json.dumps(scene))
    r = batch(str(src), "--out", str(out))
    assert "14 scenes: 1 rendered, 0 failed, 13 skipped" in r.stdout


def test_three_shards_cover_every_scene_once(
    source: Path, reference_run: Path, tmp_path: Path
) -> None:
    out = tmp_path / "out"
    procs = [
        subprocess.Popen(
            [TOONLIT, "batch", str(source), "--out", str(out), "--shard", f"{i}/3"],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        for i in range(3)
    ]
    for p in procs:
        p.communicate(timeout=300)
        assert p.returncode == 0
    parts = [json.loads((out / f"manifest.part-{i}-of-3.json").read_text()) for i in range(3)]
    ids = [s["id"] for part in parts for s in part["scenes"]]
    assert len(ids) == len(set(ids)) == SCENES
    assert all(part["scenes"] for part in parts)  # every shard got work
    r = batch("--merge", str(out))
    assert r.returncode == 0 and f"merged {SCENES} scenes: {SCENES} done, 0 failed" in r.stdout
    merged = json.loads((out / "manifest.json").read_text())
    unsharded = json.loads((reference_run / "manifest.json").read_text())
    assert without_timings(merged) == without_timings(unsharded)
    assert tree(out) == tree(reference_run)


def test_merge_refuses_missing_shards(source: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert batch(str(source / "variations"), "--out", str(out), "--shard", "0/2").returncode == 0
    r = batch("--merge", str(out))
    assert r.returncode == 2 and "shards [1] of 2" in r.stderr


def test_a_failing_scene_is_recorded_and_the_rest_complete(tmp_path: Path) -> None:
    src = tmp_path / "src"
    src.mkdir()
    good = {"mesh": {"builtin": "cube"}, "image": {"width": 32, "height": 32}}
    (src / "a_good.json").write_text(json.dumps(good))
    (src / "b_invalid.json").write_text(
        json.dumps({"mesh": {"builtin": "cube"}, "image": {"width": -3}})
    )
    (src / "c_missing_mesh.json").write_text(json.dumps({"mesh": {"file": "nowhere.glb"}}))
    (src / "d_not_json.json").write_text("{ this is not json")
    (src / "e_good.json").write_text(json.dumps({**good, "accuracy": "fast"}))
    out = tmp_path / "out"
    r = batch(str(src), "--out", str(out), "--jobs", "2")
    assert r.returncode == 1  # some failed
    manifest = json.loads((out / "manifest.json").read_text())
    status = {s["id"]: s["status"] for s in manifest["scenes"]}
    assert status == {
        "a_good": "done",
        "b_invalid": "failed",
        "c_missing_mesh": "failed",
        "d_not_json": "failed",
        "e_good": "done",
    }
    messages = {s["id"]: s.get("message", "") for s in manifest["scenes"]}
    assert "image.width" in messages["b_invalid"]
    assert "nowhere.glb" in messages["c_missing_mesh"]
    assert "Invalid JSON" in messages["d_not_json"]
    assert "failed b_invalid" in r.stderr
    assert (out / "a_good" / "final.png").is_file() and (out / "e_good" / "final.png").is_file()


def test_jsonl_manifest_source(tmp_path: Path) -> None:
    (tmp_path / "s.json").write_text(
        json.dumps({"mesh": {"builtin": "torus"}, "image": {"width": 16, "height": 16}})
    )
    lines = [
        json.dumps({"mesh": {"builtin": "cube"}, "image": {"width": 16, "height": 16}}),
        json.dumps("s.json"),
        "",
    ]
    (tmp_path / "jobs.jsonl").write_text("\n".join(lines))
    r = batch(str(tmp_path / "jobs.jsonl"), "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    ids = [s["id"] for s in json.loads((tmp_path / "out" / "manifest.json").read_text())["scenes"]]
    assert ids == ["jobs-00001", "jobs-00002-s"]


def test_shard_assignment_is_deterministic_and_from_the_job_variables() -> None:
    assert parse_shard(None, {}) == (0, 1)
    assert parse_shard("2/5", {}) == (2, 5)
    assert parse_shard(None, {"JOB_COMPLETION_INDEX": "3", "JOB_COMPLETIONS": "8"}) == (3, 8)
    with pytest.raises(ValueError):
        parse_shard("5/5", {})
    ids = [f"scene-{i}" for i in range(200)]
    assert [shard_of(i, 4) for i in ids] == [shard_of(i, 4) for i in ids]
    assert {shard_of(i, 4) for i in ids} == {0, 1, 2, 3}


# ---- container and Kubernetes recipes ---------------------------------------------------------


def dockerfile() -> dict[str, Any]:
    text = (ROOT / "docker" / "Dockerfile").read_text()
    entry = json.loads(re.search(r"^ENTRYPOINT (.+)$", text, re.M).group(1))  # type: ignore[union-attr]
    cmd = json.loads(re.search(r"^CMD (.+)$", text, re.M).group(1))  # type: ignore[union-attr]
    return {"text": text, "entrypoint": entry, "cmd": cmd}


def test_dockerfile_recipe() -> None:
    d = dockerfile()
    assert re.search(r"^FROM debian:\w+-slim$", d["text"], re.M)
    assert "bash scripts/setup.sh" in d["text"]  # the same set-up script as make
    assert re.search(r"^USER (?!root)\w+$", d["text"], re.M)
    assert d["entrypoint"] == ["toonlit"] and d["cmd"][0] == "serve"
    assert "NVIDIA_DRIVER_CAPABILITIES=graphics,compute,utility" in d["text"]
    assert "scripts/setup.sh" in (ROOT / "Makefile").read_text()


# ------------------------------------------------------------------ inputs a batch cannot trust

GOOD = {"mesh": {"builtin": "cube"}, "image": {"width": 16, "height": 16}}


def _messages(out: Path) -> dict[str, str]:
    manifest = json.loads((out / "manifest.json").read_text())
    return {s["id"]: s.get("message", s["status"]) for s in manifest["scenes"]}


def test_files_outside_the_batch_root_are_refused_alike(tmp_path: Path) -> None:
    outside_glb = tmp_path / "outside.glb"
    shutil.copy(EXAMPLES / "models" / "Duck.glb", outside_glb)
    src = tmp_path / "src"
    src.mkdir()
    (src / "link.glb").symlink_to(outside_glb)
    shutil.copy(EXAMPLES / "models" / "Duck.glb", src / "inside.glb")
    cases = {
        "absolute_existing": "/etc/passwd",
        "absolute_missing": "/etc/no-such-file-here.glb",
        "dotdot": "../outside.glb",
        "symlink": "link.glb",
    }
    for name, file in cases.items():
        (src / f"{name}.json").write_text(json.dumps({**GOOD, "mesh": {"file": file}}))
    (src / "inside.json").write_text(json.dumps({**GOOD, "mesh": {"file": "inside.glb"}}))
    out = tmp_path / "out"
    r = batch(str(src), "--out", str(out))
    assert r.returncode == 1
    messages = _messages(out)
    assert messages["inside"] == "done"
    for name in cases:
        assert "is outside the batch root" in messages[name], (name, messages[name])
    # the same words whether the forbidden file exists or not: nothing learnt about /etc
    existing = messages["absolute_existing"].replace("/etc/passwd", "X")
    missing = messages["absolute_missing"].replace("/etc/no-such-file-here.glb", "X")
    assert existing == missing
    # a wider --root lets the model outside the folder in
    r = batch(str(src), "--out", str(tmp_path / "wide"), "--root", str(tmp_path))
    wide = _messages(tmp_path / "wide")
    assert wide["dotdot"] == "done" and wide["symlink"] == "done"
    assert "outside the batch root" in wide["absolute_existing"]


def test_a_manifest_line_outside_the_root_fails_alone(tmp_path: Path) -> None:
    (tmp_path / "outside.json").write_text(json.dumps(GOOD))
    jobs = tmp_path / "jobs"
    jobs.mkdir()
    (jobs / "in.json").write_text(json.dumps(GOOD))
    (jobs / "list.jsonl").write_text("in.json\n../outside.json\n/etc/passwd.json\n")
    r = batch(str(jobs / "list.jsonl"), "--out", str(tmp_path / "out"))
    messages = _messages(tmp_path / "out")
    assert r.returncode == 1
    assert messages["list-00001-in"] == "done"
    assert "outside the batch root" in messages["list-00002-outside"]
    assert "outside the batch root" in messages["list-00003-passwd"]


def test_bytes_that_are_not_utf8_fail_their_scene_and_the_run_goes_on(tmp_path: Path) -> None:
    src = tmp_path / "src"
    src.mkdir()
    (src / "a.json").write_text(json.dumps(GOOD))
    (src / "b.json").write_bytes(b'{"mesh": {"builtin": "cube\xff"}}')
    out = tmp_path / "out"
    r = batch(str(src), "--out", str(out))
    assert r.returncode == 1 and (out / "manifest.json").is_file()
    messages = _messages(out)
    assert messages["a"] == "done" and "not UTF-8" in messages["b"]
    lines = [
        json.dumps(GOOD).encode(),
        b'{"mesh": "\xfe"}',
        b"{broken json",
        json.dumps(GOOD).encode(),
    ]
    (tmp_path / "m.jsonl").write_bytes(b"\n".join(lines))
    r = batch(str(tmp_path / "m.jsonl"), "--out", str(tmp_path / "o2"))
    messages = _messages(tmp_path / "o2")
    assert messages["m-00001"] == "done" and messages["m-00004"] == "done"
    assert "line 2 is not UTF-8" in messages["m-00002"]
    # a line that is no JSON is not taken for a path: it fails under its line number
    assert "line 3 is not JSON" in messages["m-00003"]
    assert not any("broken" in p.name for p in (tmp_path / "o2").iterdir())


def test_outputs_inside_the_source_are_never_taken_for_scenes(tmp_path: Path) -> None:
    src = tmp_path / "src"
    src.mkdir()
    for k in range(3):
        (src / f"s{k}.json").write_text(json.dumps({**GOOD, "accuracy": "fast"}))
    out = src / "renders"
    for _ in range(2):
        r = batch(str(src), "--out", str(out))
        assert r.returncode == 0, r.stdout + r.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    assert [s["id"] for s in manifest["scenes"]] == ["s0", "s1", "s2"]
    assert "3 scenes: 0 rendered, 0 failed, 3 skipped" in r.stdout
    r = batch(str(src), "--out", str(src))
    assert r.returncode == 2 and "source folder" in r.stderr


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_workers_end_with_their_parent(tmp_path: Path) -> None:
    """SIGKILL the run while both workers are inside long renders: they die with it at once,
    and write nothing after."""
    src = tmp_path / "slow"
    src.mkdir()
    slow = {
        "mesh": {"builtin": "sphere", "detail": 6},
        "image": {"width": 1024, "height": 1024},
        "accuracy": "reference",
        "lighting_rate": "pixel",
    }
    (src / "a_quick.json").write_text(json.dumps(GOOD))
    for k in range(4):
        (src / f"s{k}.json").write_text(
            json.dumps({**slow, "image": {"width": 1024 + k, "height": 1024}})
        )
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [TOONLIT, "batch", str(src), "--out", str(out), "--jobs", "2"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    deadline = time.monotonic() + 120
    while not list(out.glob("*/record.json")) and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.3)  # both workers now inside a slow scene
    workers = [k for k in _children(proc.pid) if _alive(k) and b"spawn_main" in _cmdline(k)]
    assert proc.poll() is None and len(workers) == 2, "no workers to watch"
    records = len(list(out.glob("*/record.json")))
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    deadline = time.monotonic() + 1.5
    while any(_alive(k) for k in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(k) for k in workers)
    time.sleep(3)  # a slow scene's render would have ended by now
    assert len(list(out.glob("*/record.json"))) == records  # nothing written after the death


def test_one_shard_convention_from_0(source: Path, tmp_path: Path) -> None:
    r = batch(str(source / "variations"), "--out", str(tmp_path / "o"), "--shard", "2/2")
    assert r.returncode == 2 and "count from 0" in r.stderr and "0 to 1" in r.stderr
    helptext = (
        batch("--help").stdout
        + subprocess.run(
            [TOONLIT, "batch", "--help"], capture_output=True, text=True, cwd=ROOT
        ).stdout
    )
    assert "counting from 0" in " ".join(helptext.split())
    r = batch(str(source / "variations"), "--out", str(tmp_path / "o"), "--shard", "1/2")
    assert r.returncode == 0 and "(shard 1 of 2, counting from 0)" in r.stdout
    assert (tmp_path / "o" / "manifest.part-1-of-2.json").is_file()
    r = batch(str(source / "variations"), "--out", str(tmp_path / "u"))
    assert "(shard" not in r.stdout


def test_jobs_share_the_cores_and_the_default_is_measured() -> None:
    import os
    import sys

    from service.batch import default_jobs, rasteriser_threads

    assert rasteriser_threads(2, cpus=2) == 1 and rasteriser_threads(3, cpus=16) == 5
    assert rasteriser_threads(4, cpus=2) == 1  # never none
    assert default_jobs(1000, cpus=2) == 1  # on 2 cores one process is never slower
    assert default_jobs(1000, cpus=16) == 8 and default_jobs(20, cpus=16) == 2
    assert default_jobs(3, cpus=16) == 1
    code = (
        "import os; from service.batch import _worker_start; "
        "_worker_start(os.getppid(), 2); print(os.environ['LP_NUM_THREADS'])"
    )
    env = {k: v for k, v in os.environ.items() if k != "LP_NUM_THREADS"}
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env
    )
    assert r.stdout.strip() == str(rasteriser_threads(2)), r.stderr
    env["LP_NUM_THREADS"] = "7"  # the user's choice wins
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env
    )
    assert r.stdout.strip() == "7", r.stderr
    assert batch("x", "--out", "y", "--jobs", "0").returncode == 2


def test_batch_uses_the_optimising_jit_unless_told(tmp_path: Path) -> None:
    import os

    src = tmp_path / "src"
    src.mkdir()
    (src / "a.json").write_text(json.dumps(GOOD))
    env = {k: v for k, v in os.environ.items() if k not in ("TOONLIT_JIT_OPTIMISE", "GALLIVM_PERF")}
    for extra, want in (({}, "optimising"), ({"TOONLIT_JIT_OPTIMISE": "0"}, "nopt")):
        out = tmp_path / f"out-{want}"
        r = subprocess.run(
            [TOONLIT, "batch", str(src), "--out", str(out)],
            capture_output=True,
            text=True,
            cwd=ROOT,
            env={**env, **extra},
            timeout=120,
        )
        assert r.returncode == 0, r.stderr
        manifest = json.loads((out / "manifest.json").read_text())
        assert manifest["jit"] == want and manifest["jobs"] == 1


def test_each_scene_is_validated_for_its_hash_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The batch hashes a scene (which validates it) to skip finished work; the render
    reuses that hash instead of validating the scene a third time."""
    import io

    from service import batch as batch_module
    from service.batch import runner

    src = tmp_path / "src"
    src.mkdir()
    for k in range(3):
        doc = {"mesh": {"builtin": "cube"}, "image": {"width": 8 + k, "height": 8}}
        (src / f"s{k}.json").write_text(json.dumps(doc))
    hashed: list[str] = []
    real = batch_module.scene_hash
    monkeypatch.setattr(runner, "scene_hash", lambda t: hashed.append(t.id) or real(t))
    manifest = batch_module.run(src, tmp_path / "out", jobs=1, stream=io.StringIO())["manifest"]
    assert manifest["summary"] == {"scenes": 3, "done": 3, "failed": 0}
    assert sorted(hashed) == ["s0", "s1", "s2"]  # once each, in the batch, none in the render
    tasks = {t.id: t for t in batch_module.discover(src)}
    for record in manifest["scenes"]:
        assert record["scene_hash"] == real(tasks[record["id"]])


def test_jobs_follow_the_cgroup_cpu_quota_not_the_node(tmp_path: Path) -> None:
    """A pod limited to 2 CPUs on a big node: cgroup v2's cpu.max (and v1's cfs files) cap
    the cores that --jobs and the rasteriser threads are sized from."""
    from renderer.cpus import usable_cpus
    from service.batch import default_jobs

    cores = len(os.sched_getaffinity(0))
    v2 = tmp_path / "v2"
    v2.mkdir()
    (v2 / "cpu.max").write_text("max 100000\n")
    assert usable_cpus(v2) == cores
    (v2 / "cpu.max").write_text("150000 100000\n")  # 1.5 CPUs: rounded up
    assert usable_cpus(v2) == min(cores, 2)
    (v2 / "cpu.max").write_text("50000 100000\n")
    assert usable_cpus(v2) == 1
    v1 = tmp_path / "v1"
    (v1 / "cpu").mkdir(parents=True)
    (v1 / "cpu" / "cpu.cfs_quota_us").write_text("100000\n")
    (v1 / "cpu" / "cpu.cfs_period_us").write_text("100000\n")
    assert usable_cpus(v1) == 1
    (v1 / "cpu" / "cpu.cfs_quota_us").write_text("-1\n")
    assert usable_cpus(v1) == cores
    assert usable_cpus(tmp_path / "none") == cores
    # the rule itself: 2 usable cores make one job whatever the node has
    assert default_jobs(800, cpus=2) == 1 and default_jobs(800, cpus=16) == 8


# ------------------------------------------------------------ hostile inputs and stops (issue 23)


def _small_scenes(src: Path, n: int, side: int = 16) -> None:
    src.mkdir(parents=True, exist_ok=True)
    for k in range(n):
        doc = {
            "mesh": {"builtin": "sphere", "detail": 2},
            "image": {"width": side + k, "height": side},
        }
        (src / f"s{k:02d}.json").write_text(json.dumps(doc))


def _batch(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [TOONLIT, "batch", *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT
    )


def test_fifos_and_huge_files_are_failed_records_not_a_hang(tmp_path: Path) -> None:
    src = tmp_path / "src"
    _small_scenes(src, 2)
    os.mkfifo(src / "pipe.json")  # a scene that is a FIFO
    os.mkfifo(src / "model.glb")
    (src / "uses-fifo.json").write_text(json.dumps({"mesh": {"file": "model.glb"}}))
    with (src / "huge.json").open("wb") as f:  # sparse: 65 MiB claimed, nothing written
        f.truncate(65 << 20)
    r = _batch(str(src), "--out", str(tmp_path / "out"), timeout=60)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    by_id = {s["id"]: s for s in manifest["scenes"]}
    assert by_id["pipe"]["status"] == "failed" and "not a regular file" in by_id["pipe"]["message"]
    assert "not a regular file" in by_id["uses-fifo"]["message"]
    assert by_id["huge"]["status"] == "failed" and "at most" in by_id["huge"]["message"]
    assert by_id["s00"]["status"] == by_id["s01"]["status"] == "done"


def test_two_batches_into_one_folder_both_finish(tmp_path: Path) -> None:
    """A replacement pod starting while the old one still renders: the second waits for the
    first, then resumes from its records; neither aborts, and the manifest is complete."""
    src = tmp_path / "src"
    _small_scenes(src, 8, side=64)
    out = tmp_path / "out"
    cmd = [TOONLIT, "batch", str(src), "--out", str(out), "--jobs", "1"]
    first = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT
    )
    time.sleep(0.3)
    second = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT
    )
    (out1, err1), (out2, err2) = first.communicate(120), second.communicate(120)
    assert first.returncode == 0 and second.returncode == 0, (err1, err2)
    assert "Traceback" not in err1 + err2
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["summary"] == {"scenes": 8, "done": 8, "failed": 0}
    assert not list(out.glob(".*.partial"))
    assert "8 skipped" in out1 + out2 or "waiting" in err2  # the second resumed, or waited


def test_a_full_disk_fails_scenes_cleans_up_and_resumes(tmp_path: Path) -> None:
    """--out on a small tmpfs nearly filled: the scenes that do not fit fail with a clear
    message (no traceback, no .partial folder left); with room again, a rerun renders the
    rest and the manifest counts what it skipped."""
    disk = tmp_path / "disk"
    disk.mkdir()
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(disk)], check=True)
    try:
        src = tmp_path / "src"
        _small_scenes(src, 6, side=48)
        out = disk / "out"
        filler = disk / "filler"
        filler.write_bytes(b"\0" * (1024 * 1024 - 160 * 1024))
        r = _batch(str(src), "--out", str(out))
        assert r.returncode != 0 and "Traceback" not in r.stderr, r.stderr
        assert "No space left" in r.stdout + r.stderr or "cannot be written" in r.stderr
        assert not list(out.glob(".*.partial"))
        done = [p for p in out.glob("*/record.json") if '"done"' in p.read_text()]
        assert 0 < len(done) < 6
        filler.unlink()
        again = _batch(str(src), "--out", str(out))
        assert again.returncode == 0, again.stderr
        manifest = json.loads((out / "manifest.json").read_text())
        assert manifest["summary"] == {"scenes": 6, "done": 6, "failed": 0}
        assert manifest["run"]["skipped"] == len(done)
        assert manifest["run"]["rendered"] == 6 - len(done)
    finally:
        subprocess.run(["umount", str(disk)], check=True)


def _done_records(out: Path) -> list[Path]:
    found = []
    for p in out.glob("*/record.json"):
        try:
            if json.loads(p.read_text())["status"] == "done":
                found.append(p)
        except (OSError, ValueError):
            continue  # being replaced
    return found


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_ctrl_c_finishes_the_scenes_in_hand_and_writes_the_manifest(
    tmp_path: Path, jobs: str
) -> None:
    src = tmp_path / "src"
    _small_scenes(src, 40, side=96)
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [TOONLIT, "batch", str(src), "--out", str(out), "--jobs", jobs],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        start_new_session=True,  # its own process group, as a terminal's foreground job
    )
    deadline = time.time() + 90
    while time.time() < deadline and not _done_records(out):  # a "started" mark is not one
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C: the whole group
    _, stderr = proc.communicate(120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr
    m = re.search(r"interrupted: (\d+) done, (\d+) left; rerun to resume", stderr)
    assert m is not None, stderr
    done, left = int(m.group(1)), int(m.group(2))
    assert done >= 1 and left >= 1 and done + left == 40
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["run"]["interrupted"] is True and manifest["run"]["left"] == left
    assert manifest["summary"]["done"] == done and manifest["summary"]["pending"] == left
    records = list(out.glob("*/record.json"))
    assert len(records) == done  # the scenes in hand finished; none half-written
    assert not list(out.glob(".*.partial"))
    again = _batch(str(src), "--out", str(out), "--jobs", jobs)
    assert again.returncode == 0, again.stderr
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["run"]["skipped"] == done and manifest["summary"]["done"] == 40
