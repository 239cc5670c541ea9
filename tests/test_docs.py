"""The documentation in the repository: generated pages agree with the code, the site builds
offline with every link checked, and every curl in the README and the guides runs against a
live service with `--fail`, on the models shipped in examples/models."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(r"^```(\w*)\n(.*?)^```", re.M | re.S)


def blocks(path: Path, lang: str) -> list[str]:
    return [m.group(2) for m in FENCE.finditer(path.read_text()) if m.group(1) == lang]


def curls() -> list[tuple[str, str]]:
    out = []
    for page in PAGES:
        for k, block in enumerate(blocks(page, "sh")):
            if "curl" in block:
                out.append((f"{page.name}#{k}", block))
    return out


def test_the_readme_is_a_front_page() -> None:
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 150
    assert readme.startswith("# toonlit\n\n```sh\nmake run")
    # every guide is linked from it, and every link in it points at a file that exists
    for page in sorted((ROOT / "docs").glob("*.md")):
        if page.name != "index.md":
            assert f"(docs/{page.name})" in readme, page.name
    for target in re.findall(r"\]\((docs/[^)#]+)\)", readme):
        assert (ROOT / target).is_file(), target


def test_the_scene_reference_is_generated_from_the_schema() -> None:
    from schemas.reference import reference

    page = (ROOT / "docs" / "reference.md").read_text()
    assert page == reference(), "docs/reference.md is stale: run make reference"
    # every field of every model says what it is
    rows = [line for line in page.splitlines() if line.startswith("| `")]
    assert len(rows) > 100
    empty = [row.split("|")[1] for row in rows if row.rstrip().endswith("|  |")]
    assert not empty, f"fields without a description: {empty}"
    for field in ("look", "ramp", "stops", "pixels_per_unit", "in_place", "pivot"):
        assert f"| `{field}` |" in page


def test_the_site_front_page_is_the_readme() -> None:
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        from docs_index import index_of
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    index = (ROOT / "docs" / "index.md").read_text()
    assert index == index_of((ROOT / "README.md").read_text()), "run make reference"


def test_the_site_builds_offline_with_every_link_checked(tmp_path: Path) -> None:
    mkdocs = Path(sys.executable).parent / "mkdocs"
    site = tmp_path / "site"
    r = subprocess.run(
        [str(mkdocs), "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        env={**os.environ, "NO_MKDOCS_2_WARNING": "1"},
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    for name in ("index.html", "look.html", "sprites.html", "reference.html"):
        assert (site / name).is_file(), name
    # nothing is fetched from the network when the pages are read
    fetched = [
        (p.name, m)
        for p in site.rglob("*.html")
        for m in re.findall(r'(?:src|@import url)\s*=?\s*"?(https?://[^"\s)]+)', p.read_text())
    ]
    assert not fetched, fetched
    stylesheets = re.findall(r'<link[^>]+rel="stylesheet"[^>]+href="(https?://[^"]+)"', "".join(
        p.read_text() for p in site.rglob("*.html")
    ))  # fmt: skip
    assert not stylesheets


def test_every_curl_in_the_docs_fails_loudly() -> None:
    found = curls()
    assert len(found) >= 5
    for name, block in found:
        for command in re.split(r"\n(?=curl )", block.strip()):
            assert "--fail" in command, f"{name}: curl without --fail"
            assert "../shared" not in command, f"{name}: names a path outside the repository"


@pytest.mark.parametrize(("name", "block"), curls(), ids=[n for n, _ in curls()])
def test_every_curl_in_the_docs_runs(
    name: str, block: str, live_server: str, tmp_path: Path
) -> None:
    """From a folder holding the repository's docs/ and examples/, as a fresh clone has them."""
    if shutil.which("curl") is None:
        pytest.fail("curl is not installed")
    for part in ("docs", "examples"):
        (tmp_path / part).symlink_to(ROOT / part)
    script = re.sub(r"(https?://)?localhost:8000", live_server, block)
    before = set(os.listdir(tmp_path))
    r = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", script],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert r.returncode == 0, f"{name}: exit {r.returncode}\n{r.stderr}"
    made = set(os.listdir(tmp_path)) - before
    assert made, f"{name}: wrote nothing"
    for f in made:
        data = (tmp_path / f).read_bytes()
        assert len(data) > 100, f
        if f.endswith(".png"):
            assert data.startswith(b"\x89PNG"), f
        elif f.endswith(".zip"):
            assert data.startswith(b"PK"), f
        elif f.endswith(".json"):
            assert data.lstrip().startswith(b"{"), f


def _bench_scene_vertices() -> dict[str, int]:
    """The vertex count of each benchmark's scene, from the benchmark's own scene builder."""
    import base64

    from schemas.boundary import to_render_scene
    from schemas.parse import parse_scene
    from service.bench import reference
    from service.bench.frames import walker_glb
    from service.bench.scenes import standard_scene_doc

    walker = {"mesh": {"glb": base64.b64encode(walker_glb()).decode()}}
    return {
        "render": to_render_scene(parse_scene(standard_scene_doc())).mesh.vertex_count,
        "reference": to_render_scene(reference.document()).mesh.vertex_count,
        "frames": to_render_scene(parse_scene(walker)).mesh.vertex_count,
    }


def test_every_figure_the_readme_quotes_names_its_benchmark_and_scene() -> None:
    """Each row of the README's performance table cites `toonlit bench NAME` and the vertex
    count of that benchmark's own scene; the render row names the standard scene's mesh."""
    from service import bench

    text = (ROOT / "README.md").read_text()
    section = text[
        text.index("## Performance") : text.index("\n## ", text.index("## Performance") + 1)
    ]
    rows = [
        line for line in section.splitlines() if line.startswith("| ") and "`toonlit bench" in line
    ]
    assert len(rows) >= 3, section
    vertices = _bench_scene_vertices()
    cited = set()
    for row in rows:
        names = re.findall(r"`toonlit bench (\w+)`", row)
        assert len(names) == 1, row
        name = names[0]
        assert name in bench.NAMES, row
        counts = [int(n.replace(",", "")) for n in re.findall(r"([\d,]+) vertices", row)]
        assert counts == [vertices[name]], (row, vertices[name])
        cited.add(name)
    assert {"render", "reference", "frames"} <= cited
    render_row = next(r for r in rows if "`toonlit bench render`" in r)
    assert "icosphere of detail 5" in render_row and "512 x 512" in render_row
    from service.bench.scenes import standard_scene_doc

    doc = standard_scene_doc()
    assert doc["mesh"] == {"builtin": "sphere", "detail": 5}
    assert doc["image"] == {"width": 512, "height": 512}
    # every benchmark the command line offers has its module, and the other way round
    from service.cli import BENCH_REPEAT

    assert set(BENCH_REPEAT) == {*bench.NAMES, "accuracy"}
