"""`toonlit batch` through the real command line: manifests, resume, shards, failures, and the
container and Kubernetes recipes."""

from __future__ import annotations

import hashlib
import json
import re
import shutil
import signal
import subprocess
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from service.batch import parse_shard, shard_of
from service.render import STAGES
from tests.conftest import EXAMPLES, ROOT, TOONLIT

VARIATIONS = 14


def make_source(root: Path) -> Path:
    """The examples and generated variations of a small toon scene: 22 scenes."""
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
    """Every output file of a run, by relative path (records and manifests hold timings)."""
    return {
        p.relative_to(out).as_posix(): p.read_bytes()
        for p in sorted(out.rglob("*"))
        if p.is_file() and p.name != "record.json" and not p.name.startswith("manifest")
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


def test_batch_over_22_scenes_writes_a_manifest_whose_hashes_match(reference_run: Path) -> None:
    manifest = json.loads((reference_run / "manifest.json").read_text())
    assert manifest["summary"] == {"scenes": 22, "done": 22, "failed": 0}
    for scene in manifest["scenes"]:
        assert scene["status"] == "done" and "final.png" in {o["file"] for o in scene["outputs"]}
        assert set(scene["timings_ms"]) >= {*STAGES, "total"}
        for item in scene["outputs"]:
            data = (reference_run / scene["id"] / item["file"]).read_bytes()
            assert hashlib.sha256(data).hexdigest() == item["sha256"]


def test_progress_bar_reports_done_failed_rate_and_eta(source: Path, tmp_path: Path) -> None:
    r = batch(str(source / "variations"), "--out", str(tmp_path / "o"))
    assert r.returncode == 0
    last = r.stderr.strip().splitlines()[-1]
    assert re.search(
        r"\[#+\] 14/14 done 14, failed 0, skipped 0, [\d.]+ scenes/s, ETA \d+s", last
    ), last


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
    while len(list(out.glob("*/record.json"))) < 3 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert proc.poll() is None, "the batch finished before it could be killed"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = [
        p for p in out.glob("*/record.json") if json.loads(p.read_text())["status"] == "done"
    ]
    assert 3 <= len(finished) < 22
    assert not (out / "manifest.json").exists()
    r = batch(str(source), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert f"rendered {22 - len(finished)}, skipped {len(finished)}" in r.stdout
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
    assert "rendered 1, skipped 13" in r.stdout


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
    assert len(ids) == len(set(ids)) == 22
    assert all(part["scenes"] for part in parts)  # every shard got work
    r = batch("--merge", str(out))
    assert r.returncode == 0 and "merged 22 scenes: 22 done, 0 failed" in r.stdout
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


def test_kubernetes_manifests_match_the_image() -> None:
    d = dockerfile()
    image = "toonlit:0.1.0"
    assert image in d["text"]
    deployment, service = list(
        yaml.safe_load_all((ROOT / "docker" / "k8s" / "service.yaml").read_text())
    )
    assert deployment["kind"] == "Deployment" and service["kind"] == "Service"
    (c,) = deployment["spec"]["template"]["spec"]["containers"]
    assert c["image"] == image and c["command"] == d["entrypoint"] and c["args"][0] == "serve"
    assert c["readinessProbe"]["httpGet"]["path"] == "/readyz"
    assert c["livenessProbe"]["httpGet"]["path"] == "/healthz"
    assert c["resources"]["requests"]["cpu"] and c["resources"]["requests"]["memory"]
    compose = yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())
    assert compose["services"]["toonlit"]["image"] == image
    # Mesa's shader cache: both mount a volume on the directory the image makes for its user
    cache = "/home/toonlit/.cache"
    assert re.search(rf"mkdir -p [^\n]*{cache}[^\n]*&& chown toonlit [^\n]*{cache}", d["text"])
    assert f"mesa-shader-cache:{cache}" in compose["services"]["toonlit"]["volumes"]
    assert "mesa-shader-cache" in compose["volumes"]
    (mount,) = c["volumeMounts"]
    (volume,) = deployment["spec"]["template"]["spec"]["volumes"]
    assert mount["mountPath"] == cache and mount["name"] == volume["name"] and "emptyDir" in volume


def test_the_indexed_job_passes_its_shards_to_batch() -> None:
    d = dockerfile()
    job = yaml.safe_load((ROOT / "docker" / "k8s" / "batch-job.yaml").read_text())
    spec = job["spec"]
    assert job["kind"] == "Job" and spec["completionMode"] == "Indexed"
    assert 1 <= spec["parallelism"] <= spec["completions"]
    (c,) = spec["template"]["spec"]["containers"]
    assert (
        c["image"] == "toonlit:0.1.0"
        and c["command"] == d["entrypoint"]
        and c["args"][0] == "batch"
    )
    env = {e["name"]: e["value"] for e in c["env"]}
    assert env["JOB_COMPLETIONS"] == str(spec["completions"])
    mounts = {m["mountPath"] for m in c["volumeMounts"]}
    assert any(
        a.startswith(m) for a in c["args"][1:] for m in mounts
    )  # in and out on the shared volume
    # what each pod's batch command sees: Kubernetes sets JOB_COMPLETION_INDEX per pod
    shards = {
        parse_shard(None, {**env, "JOB_COMPLETION_INDEX": str(i)})
        for i in range(spec["completions"])
    }
    assert shards == {(i, spec["completions"]) for i in range(spec["completions"])}
