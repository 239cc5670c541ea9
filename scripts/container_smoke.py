#!/usr/bin/env python3
"""Prove docker/Dockerfile's recipe without a Docker engine (`make container-smoke`, as root).

0. find debootstrap (install it with apt-get when it is missing, or say how);
1. debootstrap a Debian root file system of the Dockerfile's base (bookworm, minbase) into a
   fresh temporary folder (TOONLIT_SMOKE_BASE=DIR keeps the base there for later runs);
2. replay the Dockerfile in a chroot: ENV, WORKDIR and COPY as Docker would, every RUN in order,
   USER for what follows;
3. start the image's ENTRYPOINT + CMD there (the port moved to a free one) as the image's user,
   wait for /readyz and render the demo scene through POST /v1/render;
4. unmount and delete the temporary folder, whatever happened.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from service.readiness import free_port, wait_ready  # noqa: E402 - stdlib only, beside this script

DOCKERFILE = ROOT / "docker" / "Dockerfile"
MIRROR = os.environ.get("DEBIAN_MIRROR", "http://deb.debian.org/debian")
ROOTFS = Path("/nonexistent")  # the run's root file system, set by main()


def ensure_debootstrap(which: object = shutil.which, can_install: bool | None = None) -> str | None:
    """None when debootstrap is there (installed with apt-get first, as root, if missing);
    else what to do about it."""
    find = which if callable(which) else shutil.which
    if find("debootstrap"):
        return None
    if can_install is None:
        can_install = os.geteuid() == 0 and bool(find("apt-get"))
    if not can_install:
        return "needs debootstrap: apt-get install debootstrap (Debian, Ubuntu), then run again"
    say("installing debootstrap with apt-get")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    subprocess.run(["apt-get", "update", "-qq"], check=False, env=env)
    done = subprocess.run(
        ["apt-get", "install", "-y", "-qq", "--no-install-recommends", "debootstrap"],
        check=False,
        env=env,
    )
    if done.returncode != 0 or not find("debootstrap"):
        return "needs debootstrap, and apt-get could not install it"
    return None


def workspace() -> Path:
    """A fresh folder of this run's own (no fixed shared paths), on a disk with room."""
    parent = os.environ.get("TMPDIR", "/var/tmp")
    return Path(tempfile.mkdtemp(prefix="toonlit-smoke-", dir=parent))


def clean_up(work: Path) -> None:
    """Unmount what the chroot had, then delete the run's folder (never through a mount)."""
    mounts(False)
    if busy := mounted_under(work):
        say(f"leaving {work}: still mounted there: {', '.join(busy)}")
        return
    shutil.rmtree(work, ignore_errors=True)


def say(msg: str) -> None:
    print(f"container-smoke: {msg}", flush=True)


def instructions() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) with continuation lines joined and comments dropped."""
    out: list[tuple[str, str]] = []
    pending = ""
    for raw in DOCKERFILE.read_text().splitlines():
        line = raw.strip()
        if not pending and (not line or line.startswith("#")):
            continue
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        full = (pending + line).strip()
        pending = ""
        word, _, rest = full.partition(" ")
        out.append((word.upper(), rest.strip()))
    return out


def parse_env(args: str, current: dict[str, str]) -> dict[str, str]:
    """ENV k=v ...: values may name earlier variables ($PATH), as in Docker."""
    env: dict[str, str] = {}
    for token in shlex.split(args):
        key, _, value = token.partition("=")
        for name, old in {**current, **env}.items():
            value = value.replace(f"${{{name}}}", old).replace(f"${name}", old)
        env[key] = value
    return env


def run(cmd: list[str], **kw: object) -> None:
    subprocess.run(cmd, check=True, **kw)  # type: ignore[call-overload]


def mounts(on: bool) -> None:
    for sub in ("proc", "dev", "sys"):
        target = ROOTFS / sub
        if on:
            target.mkdir(exist_ok=True)
            kind = ["-t", "proc", "proc"] if sub == "proc" else ["--rbind", f"/{sub}"]
            run(["mount", *kind, str(target)])
        else:
            subprocess.run(["umount", "-R", "-l", str(target)], check=False)


def mounted_under(path: Path) -> list[str]:
    """Mount points at or below `path` (none may remain before it is deleted: /dev is bound)."""
    prefix = str(path)
    points = [line.split()[1] for line in Path("/proc/mounts").read_text().splitlines()]
    return [m for m in points if m == prefix or m.startswith(prefix + "/")]


def in_chroot(user: str, env: dict[str, str], script: str) -> list[str]:
    """A command running `script` in the root file system as `user`, with exactly `env`."""
    return [
        "chroot",
        f"--userspec={user}",
        str(ROOTFS),
        "/usr/bin/env",
        "-i",
        *[f"{k}={v}" for k, v in env.items()],
        "/bin/bash",
        "-c",
        script,
    ]


def main() -> int:
    global ROOTFS
    if os.geteuid() != 0:
        say("needs root (debootstrap, mount, chroot)")
        return 1
    if (problem := ensure_debootstrap()) is not None:
        say(problem)
        return 2
    steps = instructions()
    base_image = next(a for w, a in steps if w == "FROM")
    suite = base_image.split(":")[1].split("-")[0]
    t0 = time.monotonic()
    work = workspace()
    ROOTFS = work / "rootfs"
    kept = os.environ.get("TOONLIT_SMOKE_BASE")
    base = Path(kept) if kept else work / "base"
    try:
        return _smoke(steps, base, base_image, suite, t0)
    finally:
        clean_up(work)
        say(f"removed {work}" if not work.exists() else f"could not remove {work}")


def _smoke(steps: list[tuple[str, str]], base: Path, base_image: str, suite: str, t0: float) -> int:
    # Like `docker build`, every run starts from the untouched base image: debootstrap into
    # the base, then copy it afresh (replaying the RUN steps onto an earlier run's result
    # fails, useradd first).
    if not (base / "usr" / "bin").is_dir():
        say(f"debootstrap {suite} ({base_image}) into {base}")
        run(
            ["debootstrap", "--variant=minbase", suite, str(base), MIRROR],
            stdout=subprocess.DEVNULL,
        )
    else:
        say(f"reusing the debootstrapped base in {base}")
    run(["cp", "-a", str(base), str(ROOTFS)])
    # the host's CA bundle lets pip reach the registry through this workplace's TLS proxy
    extra_env: dict[str, str] = {}
    host_ca = os.environ.get("PIP_CERT") or os.environ.get("SSL_CERT_FILE")
    if host_ca and Path(host_ca).is_file():
        shutil.copy(host_ca, ROOTFS / "opt" / "host-ca.crt")
        extra_env = {"PIP_CERT": "/opt/host-ca.crt", "SSL_CERT_FILE": "/opt/host-ca.crt"}
    for key in (
        "PIP_INDEX_URL",
        "PIP_DEFAULT_TIMEOUT",
        "http_proxy",
        "https_proxy",
        "HTTP_PROXY",
        "HTTPS_PROXY",
    ):
        if key in os.environ:
            extra_env[key] = os.environ[key]
    env: dict[str, str] = {
        "PATH": "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin",
        "HOME": "/root",
    }
    workdir = "/"
    user = "root"
    entrypoint: list[str] = []
    cmd: list[str] = []
    mounts(True)
    proc = None
    try:
        for word, args in steps:
            if word == "ENV":
                env.update(parse_env(args, env))
            elif word == "WORKDIR":
                workdir = args
                (ROOTFS / workdir.lstrip("/")).mkdir(parents=True, exist_ok=True)
            elif word == "COPY":
                # Docker's rules: a directory's contents go into dest; files go into dest when
                # it ends with / (or several are copied), else become dest
                *sources, dest = shlex.split(args)
                target = ROOTFS / (dest if dest.startswith("/") else f"{workdir}/{dest}").lstrip(
                    "/"
                )
                into = dest.endswith("/") or len(sources) > 1
                for src in sources:
                    path = ROOT / src
                    if path.is_dir():
                        shutil.copytree(
                            path,
                            target,
                            dirs_exist_ok=True,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"),
                        )
                    else:
                        (target if into else target.parent).mkdir(parents=True, exist_ok=True)
                        shutil.copy(path, target / path.name if into else target)
                say(f"COPY {args}")
            elif word == "RUN":
                say(f"RUN {args[:90]}{'...' if len(args) > 90 else ''}")
                full_env = {**env, **extra_env}
                run(in_chroot(user, full_env, f"cd {shlex.quote(workdir)} && {args}"))
            elif word == "USER":
                user = args
            elif word == "ENTRYPOINT":
                entrypoint = json.loads(args)
            elif word == "CMD":
                cmd = json.loads(args)
        port = free_port()
        argv = [*entrypoint, *[str(port) if a == "8000" else a for a in cmd]]
        argv = [("127.0.0.1" if a == "0.0.0.0" else a) for a in argv]
        say(f"start, as {user}: {' '.join(argv)}")
        proc = subprocess.Popen(
            in_chroot(user, env, f"cd {shlex.quote(workdir)} && exec {shlex.join(argv)}")
        )
        url = f"http://127.0.0.1:{port}"
        ready = wait_ready(url, proc, timeout=90, interval=0.5)
        if ready is None:
            say("the service did not become ready")
            return 1
        say(f"ready: {ready}")
        scene = json.loads((ROOT / "service" / "demo" / "demo_scene.json").read_text())
        req = urllib.request.Request(
            url + "/v1/render",
            data=json.dumps(scene).encode(),
            headers={"Content-Type": "application/json"},
            method="POST",
        )
        with urllib.request.urlopen(req, timeout=120) as r:
            png = r.read()
            timing = r.headers.get("Server-Timing")
        ok = png.startswith(b"\x89PNG\r\n\x1a\n")
        out = ROOT / "tests" / "artifacts" / "container-smoke.png"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(png)
        say(
            f"render: {len(png)} bytes of {'PNG' if ok else 'something else'}, Server-Timing: {timing}"
        )
        say(f"wrote {out.relative_to(ROOT)}; {time.monotonic() - t0:.0f} s in all")
        return 0 if ok else 1
    finally:
        if proc is not None:
            proc.terminate()
            try:
                proc.wait(20)
            except subprocess.TimeoutExpired:
                proc.kill()
        mounts(False)


if __name__ == "__main__":
    sys.exit(main())
