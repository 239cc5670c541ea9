"""The three hash-checked locks (`make lock`) against pyproject.toml and the installed venv: every
package a fresh clone installs is pinned, with hashes, within the range pyproject.toml gives it,
at one version across the locks; and scripts/setup.sh installs them so."""

from __future__ import annotations

import re
import tomllib
from importlib import metadata

import pytest
from packaging.requirements import Requirement

from tests.conftest import ROOT

LOCKS = ("requirements.lock", "requirements-build.lock", "requirements-dev.lock")
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _pins(lock: str) -> dict[str, str]:
    """name -> version of every `name==version` line of a lock, each followed by its hashes."""
    text = (ROOT / lock).read_text()
    pins: dict[str, str] = {}
    blocks = re.split(r"\n(?=\S)", text)
    for block in blocks:
        m = re.match(r"^([A-Za-z0-9_.-]+)==([^\s;\\]+)", block)
        if m:
            assert "--hash=sha256:" in block, f"{lock}: {m.group(1)} has no hash"
            pins[_norm(m.group(1))] = m.group(2)
    assert pins, lock
    return pins


def _requirements(names: list[str]) -> list[Requirement]:
    """The requirements of the project's dependencies and the named extras, self-references
    (toonlit[bench]) followed."""
    out: list[Requirement] = []
    todo = list(names)
    seen: set[str] = set()
    while todo:
        extra = todo.pop()
        if extra in seen:
            continue
        seen.add(extra)
        specs = PROJECT["dependencies"] if extra == "" else PROJECT["optional-dependencies"][extra]
        for spec in specs:
            req = Requirement(spec)
            if _norm(req.name) == "toonlit":
                todo += sorted(req.extras)
                continue
            if req.marker is None or req.marker.evaluate({"sys_platform": "linux"}):
                out.append(req)
    return out


@pytest.mark.parametrize(
    ("lock", "extras"),
    [("requirements.lock", [""]), ("requirements-build.lock", ["build"]),
     ("requirements-dev.lock", ["", "test"])],
)  # fmt: skip
def test_each_lock_pins_what_pyproject_asks_within_its_range(lock: str, extras: list[str]) -> None:
    pins = _pins(lock)
    for req in _requirements(extras):
        name = _norm(req.name)
        assert name in pins, f"{name} is not in {lock}: run make lock"
        assert req.specifier.contains(pins[name], prereleases=True), (lock, name, pins[name])


def test_a_package_has_one_version_in_every_lock() -> None:
    seen: dict[str, tuple[str, str]] = {}
    for lock in LOCKS:
        for name, version in _pins(lock).items():
            if name in seen:
                assert seen[name][1] == version, f"{name}: {seen[name]} vs {lock} {version}"
            seen[name] = (lock, version)
    # the image's lock holds the runtime alone
    assert "matplotlib" not in _pins("requirements.lock")
    assert "mypy" not in _pins("requirements.lock")


def test_setup_installs_every_lock_with_hashes_and_nothing_unpinned() -> None:
    setup = (ROOT / "scripts" / "setup.sh").read_text()
    assert "--require-hashes --no-build-isolation" in setup
    for lock in LOCKS:
        assert f"-r {lock}" in setup, lock
    # no package named on the command line, only the project itself, without its dependencies
    for line in setup.splitlines():
        if "pip install" in line and "pip=(" not in line:
            assert "--no-deps" in line, line
    makefile = (ROOT / "Makefile").read_text()
    stamp = next(line for line in makefile.splitlines() if line.startswith("$(STAMP):"))
    assert all(lock in stamp for lock in LOCKS), "a changed lock must set the venv up again"
    assert "requirements-build.lock" in (ROOT / "docker" / "Dockerfile").read_text()


def test_the_venv_runs_the_versions_the_locks_pin() -> None:
    """What make test runs is what the locks say: the venv was installed from them."""
    for lock in LOCKS:
        for name, version in _pins(lock).items():
            assert metadata.version(name) == version, (lock, name)


def test_the_gpu_machine_lock_holds_what_the_kit_leaves_to_that_machine() -> None:
    """tests/data/gpu-machine.lock builds the GPU machine's python3 for tests/test_gpu_kit.py:
    exactly the packages the kit counts on finding there, pinned with hashes."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("gpu_kit", ROOT / "scripts" / "gpu_kit.py")
    assert spec is not None and spec.loader is not None
    gpu_kit = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gpu_kit)
    wanted = {
        _norm(Requirement(line).name)
        for line in (ROOT / "tests" / "data" / "gpu-machine.in").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    }
    assert wanted == set(gpu_kit.ON_THE_MACHINE)
    pins = _pins("tests/data/gpu-machine.lock")
    assert wanted <= set(pins)
    assert pins["numpy"] == "2.5.2"  # what that machine was seen to have
