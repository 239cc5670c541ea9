"""The Kubernetes manifests, validated offline against the Kubernetes OpenAPI schema
(kubernetes-validate bundles it) and checked for what an operator needs: the restricted Pod
Security Standard, probe timeouts, claims that exist with the access modes their pods need, a
merge that waits for the shards and mounts their volume, an autoscaler, a GPU variant."""

from __future__ import annotations

import json
import re
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from service.batch import parse_shard
from tests.conftest import ROOT, TOONLIT

K8S = ROOT / "docker" / "k8s"
KUBERNETES = "1.30.0"  # the oldest version still supported upstream when this was written
IMAGE = "toonlit:0.1.0"


def _docs() -> list[tuple[str, dict[str, Any]]]:
    return [
        (path.name, doc)
        for path in sorted(K8S.glob("*.yaml"))
        for doc in yaml.safe_load_all(path.read_text())
        if doc
    ]


def _pod_specs() -> list[tuple[str, dict[str, Any]]]:
    out = []
    for name, doc in _docs():
        if doc["kind"] in ("Deployment", "Job"):
            out.append((f"{name}:{doc['metadata']['name']}", doc["spec"]["template"]["spec"]))
    return out


def _dockerfile() -> dict[str, Any]:
    text = (ROOT / "docker" / "Dockerfile").read_text()
    entry = json.loads(re.search(r"^ENTRYPOINT (.+)$", text, re.M).group(1))  # type: ignore[union-attr]
    return {"text": text, "entrypoint": entry}


@pytest.mark.parametrize(("name", "doc"), _docs(), ids=lambda x: x if isinstance(x, str) else "")
def test_every_manifest_is_valid_kubernetes(name: str, doc: dict[str, Any]) -> None:
    import kubernetes_validate

    try:
        kubernetes_validate.validate(doc, KUBERNETES, strict=True)
    except kubernetes_validate.ValidationError as e:
        pytest.fail(f"{name} {doc['kind']}: {e.message} at {list(e.path)}")


def test_the_set_is_complete() -> None:
    kinds = {(doc["kind"], doc["metadata"]["name"]) for _, doc in _docs()}
    assert {
        ("Deployment", "toonlit"),
        ("Service", "toonlit"),
        ("HorizontalPodAutoscaler", "toonlit"),
        ("PersistentVolumeClaim", "toonlit-scenes"),
        ("Job", "toonlit-batch"),
        ("Job", "toonlit-batch-merge"),
    } <= kinds


@pytest.mark.parametrize(
    ("where", "pod"), _pod_specs(), ids=lambda x: x if isinstance(x, str) else ""
)
def test_pods_meet_the_restricted_pod_security_standard(where: str, pod: dict[str, Any]) -> None:
    ctx = pod["securityContext"]
    assert ctx["runAsNonRoot"] is True and ctx["runAsUser"] != 0, where
    assert ctx["seccompProfile"]["type"] in ("RuntimeDefault", "Localhost"), where
    writable = {v["name"] for v in pod.get("volumes", [])}
    for c in pod["containers"]:
        sc = c["securityContext"]
        assert sc["allowPrivilegeEscalation"] is False, where
        assert sc["capabilities"]["drop"] == ["ALL"] and "add" not in sc["capabilities"], where
        assert sc["readOnlyRootFilesystem"] is True, where
        mounts = {m["mountPath"]: m["name"] for m in c.get("volumeMounts", [])}
        assert set(mounts.values()) <= writable, where
        if c["args"][0] != "batch" or "--merge" not in c["args"]:
            # temporary files (texture decoding) on a volume: the root is read-only
            assert "/tmp" in mounts, where
        assert c["image"] == IMAGE and c["command"] == _dockerfile()["entrypoint"], where
        assert c["resources"]["requests"] and c["resources"]["limits"], where
    assert not pod.get("hostNetwork") and not pod.get("hostPID"), where


def test_probes_have_timeouts_for_a_busy_pod() -> None:
    for where, pod in _pod_specs():
        for c in pod["containers"]:
            for probe in ("readinessProbe", "livenessProbe"):
                if probe in c:
                    assert c[probe]["timeoutSeconds"] >= 3, (where, probe)
    deployments = [d for _, d in _docs() if d["kind"] == "Deployment"]
    assert len(deployments) == 2  # CPU and GPU
    for d in deployments:
        (c,) = d["spec"]["template"]["spec"]["containers"]
        assert c["readinessProbe"]["httpGet"]["path"] == "/readyz"
        assert c["livenessProbe"]["httpGet"]["path"] == "/healthz"


def test_claims_exist_with_the_access_modes_their_pods_need() -> None:
    claims = {d["metadata"]["name"]: d for _, d in _docs() if d["kind"] == "PersistentVolumeClaim"}
    used = 0
    for _, doc in _docs():
        if doc["kind"] != "Job":
            continue
        for volume in doc["spec"]["template"]["spec"].get("volumes", []):
            if "persistentVolumeClaim" in volume:
                name = volume["persistentVolumeClaim"]["claimName"]
                assert name in claims, name
                # parallel pods on any node: every one of them mounts it
                assert "ReadWriteMany" in claims[name]["spec"]["accessModes"]
                used += 1
    assert used == 2  # the renders and the merge


def test_the_indexed_job_and_its_merge() -> None:
    docs = {(d["kind"], d["metadata"]["name"]): d for _, d in _docs()}
    job = docs[("Job", "toonlit-batch")]["spec"]
    assert job["completionMode"] == "Indexed" and 1 <= job["parallelism"] <= job["completions"]
    (c,) = job["template"]["spec"]["containers"]
    env = {e["name"]: e["value"] for e in c["env"]}
    assert env["JOB_COMPLETIONS"] == str(job["completions"])
    shards = {
        parse_shard(None, {**env, "JOB_COMPLETION_INDEX": str(i)})
        for i in range(job["completions"])
    }
    assert shards == {(i, job["completions"]) for i in range(job["completions"])}
    out = c["args"][c["args"].index("--out") + 1]
    merge = docs[("Job", "toonlit-batch-merge")]["spec"]["template"]["spec"]
    (m,) = merge["containers"]
    assert m["args"][:3] == ["batch", "--merge", out]
    assert int(m["args"][m["args"].index("--shards") + 1]) == job["completions"]
    assert float(m["args"][m["args"].index("--wait") + 1]) >= 3600
    assert any(out.startswith(v["mountPath"]) for v in m["volumeMounts"])


def test_the_autoscaler_scales_the_deployment_by_cpu() -> None:
    docs = {(d["kind"], d["metadata"]["name"]): d for _, d in _docs()}
    hpa = docs[("HorizontalPodAutoscaler", "toonlit")]["spec"]
    assert hpa["scaleTargetRef"] == {
        "apiVersion": "apps/v1",
        "kind": "Deployment",
        "name": "toonlit",
    }
    assert 1 <= hpa["minReplicas"] < hpa["maxReplicas"]
    (metric,) = hpa["metrics"]
    assert metric["resource"]["name"] == "cpu"
    assert "toonlit_queue_depth" in (K8S / "service.yaml").read_text()  # the queue-depth note


def test_the_gpu_variant_asks_for_a_gpu() -> None:
    docs = {d["kind"]: d for d in yaml.safe_load_all((K8S / "service-gpu.yaml").read_text())}
    gpu = docs["Deployment"]
    spec = gpu["spec"]["template"]["spec"]
    assert spec["runtimeClassName"] == "nvidia"
    (c,) = spec["containers"]
    assert c["resources"]["limits"]["nvidia.com/gpu"] == 1
    env = {e["name"]: e["value"] for e in c["env"]}
    assert "graphics" in env["NVIDIA_DRIVER_CAPABILITIES"]
    assert env["NVIDIA_DRIVER_CAPABILITIES"] in _dockerfile()["text"]
    # its own autoscaler and disruption budget, which fit its one replica: the CPU set's
    # select none of its pods (a pod under two budgets cannot be evicted)
    assert (
        docs["HorizontalPodAutoscaler"]["spec"]["scaleTargetRef"]["name"] == gpu["metadata"]["name"]
    )
    assert docs["HorizontalPodAutoscaler"]["spec"]["minReplicas"] == gpu["spec"]["replicas"]
    assert "minAvailable" not in docs["PodDisruptionBudget"]["spec"]
    labels = gpu["spec"]["template"]["metadata"]["labels"]
    cpu_docs = {d["kind"]: d for d in yaml.safe_load_all((K8S / "service.yaml").read_text())}
    cpu_pdb = cpu_docs["PodDisruptionBudget"]["spec"]["selector"]["matchLabels"]
    assert not all(labels.get(k) == v for k, v in cpu_pdb.items())
    assert all(labels.get(k) == v for k, v in cpu_docs["Service"]["spec"]["selector"].items())


def test_the_service_pods_drain_within_their_grace_and_fit_their_budget() -> None:
    """preStop keeps a stopping pod serving while its endpoint goes; its pause and the
    shutdown grace fit the termination grace; the memory limit holds one request's budget
    beside the largest render (docs/service.md, Hostile input and memory); the allowed hosts name the Service."""
    for name in ("service.yaml", "service-gpu.yaml"):
        deploy = next(
            d for d in yaml.safe_load_all((K8S / name).read_text()) if d["kind"] == "Deployment"
        )
        spec = deploy["spec"]["template"]["spec"]
        (c,) = spec["containers"]
        env = {e["name"]: e["value"] for e in c["env"]}
        pause = c["lifecycle"]["preStop"]["sleep"]["seconds"]
        assert pause + int(env["TOONLIT_SHUTDOWN_GRACE"]) < spec["terminationGracePeriodSeconds"]
        limit = c["resources"]["limits"]["memory"]
        assert limit.endswith("Gi")
        budget = int(env["TOONLIT_REQUEST_MEMORY_BYTES"])
        assert budget + int(1.6 * 2**30) + (256 << 20) <= int(limit[:-2]) * 2**30, name
        # the process budget, the memory-backed /tmp and a margin fit the pod's limit
        tmp = next(v for v in spec["volumes"] if v["name"] == "tmp")["emptyDir"]
        assert tmp.get("medium") == "Memory" and tmp["sizeLimit"].endswith("Mi")
        process = int(env["TOONLIT_MEMORY_BYTES"])
        assert budget <= process
        assert process + (int(tmp["sizeLimit"][:-2]) << 20) + (1 << 30) <= int(limit[:-2]) << 30
        assert "toonlit" in env["TOONLIT_ALLOWED_HOSTS"].split(",")
        assert env["TOONLIT_TMPDIR"] == "/tmp"
        assert {"mountPath": "/tmp", "name": "tmp"} in c["volumeMounts"]


def test_compose_matches_the_image() -> None:
    d = _dockerfile()
    assert IMAGE in d["text"]
    compose = yaml.safe_load((ROOT / "docker" / "compose.yaml").read_text())
    assert compose["services"]["toonlit"]["image"] == IMAGE
    cache = "/home/toonlit/.cache"
    assert re.search(rf"mkdir -p [^\n]*{cache}[^\n]*&& chown toonlit [^\n]*{cache}", d["text"])
    assert f"mesa-shader-cache:{cache}" in compose["services"]["toonlit"]["volumes"]


def test_merge_waits_for_the_missing_parts(tmp_path: Path) -> None:
    """The merge Job starts beside the renders: it waits for every shard's part."""
    src = tmp_path / "src"
    src.mkdir()
    for k in range(4):
        (src / f"s{k}.json").write_text(
            json.dumps({"mesh": {"builtin": "cube"}, "image": {"width": 8, "height": 8}})
        )
    out = tmp_path / "out"

    def shard(i: int) -> None:
        subprocess.run(
            [TOONLIT, "batch", str(src), "--out", str(out), "--shard", f"{i}/2"],
            check=True,
            capture_output=True,
            timeout=120,
        )

    shard(0)
    quick = subprocess.run(
        [TOONLIT, "batch", "--merge", str(out), "--shards", "2"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert quick.returncode == 2 and "shards [1] of 2" in quick.stderr
    waiting = subprocess.Popen(
        [TOONLIT, "batch", "--merge", str(out), "--shards", "2", "--wait", "120"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(1.0)
    assert waiting.poll() is None  # still waiting for shard 1
    threading.Thread(target=shard, args=(1,)).start()
    stdout, stderr = waiting.communicate(timeout=120)
    assert waiting.returncode == 0, stderr
    assert "waiting" in stderr and "merged 4 scenes" in stdout
    assert (out / "manifest.json").is_file()


def test_the_build_context_leaves_out_the_environment() -> None:
    ignored = {
        line.strip()
        for line in (ROOT / ".dockerignore").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    }
    assert {".git", ".venv", "out", "tests"} <= ignored
    copied = re.findall(r"^COPY (.+) \S+$", _dockerfile()["text"], re.M)
    sources = {p for line in copied for p in line.split()}
    assert not sources & ignored  # everything the Dockerfile copies is sent
    assert {"requirements.lock", "requirements-build.lock"} <= sources


def _smoke_module() -> Any:
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "container_smoke", ROOT / "scripts" / "container_smoke.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_container_smoke_names_a_missing_debootstrap_and_cleans_up(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    smoke = _smoke_module()
    message = smoke.ensure_debootstrap(which=lambda _: None, can_install=False)
    assert "apt-get install debootstrap" in message  # a message, not a FileNotFoundError
    assert smoke.ensure_debootstrap(which=lambda name: f"/usr/sbin/{name}") is None
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    a, b = smoke.workspace(), smoke.workspace()
    assert a != b and a.parent == tmp_path and b.parent == tmp_path  # no fixed shared paths
    (a / "rootfs" / "usr").mkdir(parents=True)
    (a / "rootfs" / "usr" / "big").write_bytes(b"x" * 1000)
    monkeypatch.setattr(smoke, "ROOTFS", a / "rootfs")
    smoke.clean_up(a)
    smoke.clean_up(b)
    assert not a.exists() and not b.exists()
