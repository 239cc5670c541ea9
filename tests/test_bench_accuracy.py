"""`toonlit bench accuracy` in a tiny configuration: its error columns are right."""

from __future__ import annotations

import json
import math
from pathlib import Path

from service.bench import accuracy as bench_accuracy
from service.render import STAGES


def test_tiny_accuracy_bench(tmp_path: Path) -> None:
    report = bench_accuracy.run(repeat=1, tiny=True, out=tmp_path)
    rows = {(r["accuracy"], r["lighting_rate"]): r for r in report["rows"]}
    assert set(rows) == set(bench_accuracy.TIERS)
    ref = rows[("reference", "vertex")]
    assert ref["vertex_error"] == {"max": 0.0, "mean": 0.0, "share": 0.0}  # zero against itself
    assert math.isinf(ref["image_error"]["psnr"]) and ref["image_error"]["share"] == 0.0
    hw = rows[("hardware", "vertex")]["vertex_error"]
    assert hw["max"] <= 1.0 and hw["share"] <= 0.001  # semantics.md section 10
    fast = rows[("fast", "vertex")]["vertex_error"]
    assert 0 < fast["max"] < 2.0  # float maths, within the quantisation
    for r in report["rows"]:
        assert set(r["median_ms"]) == {*STAGES, "total"}
        assert r["median_ms"]["total"] > 0
    assert report["gl_renderer"] and report["versions"]["numpy"]
    table = (tmp_path / "accuracy.md").read_text()
    assert "| scene | accuracy | rate |" in table and table.count("| tiny sphere |") == 6
    assert (tmp_path / "accuracy.png").read_bytes().startswith(b"\x89PNG")
    assert json.loads((tmp_path / "accuracy.json").read_text())["benchmark"] == "accuracy"
    assert set(report["goals"]) >= {
        "hardware_over_fast",
        "reference_over_hardware",
        "pixel_over_vertex_hardware",
    }


def test_the_full_suite_reads_its_scenes() -> None:
    """The whole suite's scenes load from the repository's examples (a move of the module once
    pointed it at service/examples, and only --tiny was run)."""
    from schemas.boundary import to_render_scene
    from schemas.parse import parse_scene
    from service.bench.accuracy import suite

    scenes = suite()
    assert len(scenes) == 6
    for s in scenes:
        doc = {**s.doc, "outputs": {"images": ["final"], "vertices": False}}
        scene = to_render_scene(parse_scene(doc, allow_file=True), base_dir=s.base_dir)
        assert scene.mesh.vertex_count > 0, s.name
