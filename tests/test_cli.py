"""`toonlit render` through the real console script on real files."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from schemas.parse import parse_scene
from tests.conftest import EXAMPLES, ROOT
from tests.helpers import toonlit

EXAMPLE_FILES = sorted(EXAMPLES.glob("*.json"))


def test_there_are_at_least_six_examples() -> None:
    assert len(EXAMPLE_FILES) >= 6
    readme = (EXAMPLES / "README.md").read_text()
    for f in EXAMPLE_FILES:
        assert f.name in readme, f"examples/README.md has no note for {f.name}"


@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=lambda p: p.stem)
def test_every_example_renders_its_dump(path: Path, tmp_path: Path) -> None:
    r = toonlit("render", str(path), "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    dump = json.loads((tmp_path / "vertices.json").read_text())
    scene = json.loads(path.read_text())
    n = dump["count"]
    assert n > 0
    for key in ("position_eye", "normal_eye", "color0", "alpha0", "color1", "alpha1"):
        assert len(dump[key]) == n, key
    # a look's texgens are in its expansion
    assert len(dump["texcoords"]) == len(parse_scene(path.read_text(), allow_file=True).texgens)
    if scene.get("outputs", {}).get("vertex_detail"):
        assert dump["detail"], "vertex_detail asked for but no detail written"
    if scene.get("accuracy", "hardware") != "fast":
        assert all(isinstance(v, int) and 0 <= v <= 255 for v in dump["alpha0"])
    from renderer.images import decode_image

    image = scene.get("image", {})
    for name in scene.get("outputs", {}).get("images", ["final"]):
        png = (tmp_path / f"{name}.png").read_bytes()
        pixels = decode_image(png, (name,), max_size=4096)
        assert pixels.shape == (image.get("height", 512), image.get("width", 512), 4)
        assert len(np.unique(pixels.reshape(-1, 4), axis=0)) > 1, f"{name}.png is a single colour"


def test_examples_cover_the_document() -> None:
    text = "\n".join(p.read_text() for p in EXAMPLE_FILES)
    docs = [json.loads(p.read_text()) for p in EXAMPLE_FILES]
    spot_fns = {light.get("spot", {}).get("fn") for d in docs for light in d.get("lights", [])}
    dist_fns = {light.get("distance", {}).get("fn") for d in docs for light in d.get("lights", [])}
    assert {"off", "flat", "cos", "cos2", "sharp", "ring1", "ring2"} <= spot_fns
    assert {"off", "gentle", "medium", "steep"} <= dist_fns
    assert any(len(d.get("lights", [])) == 8 for d in docs)
    assert (
        '"signed"' in text and '"specular"' in text and '"mesh_image"' in text and '"pixel"' in text
    )
    assert any(
        d.get("channels", {}).get("alpha0", {}).get("attenuation") == "specular" for d in docs
    )


def test_invalid_scene_exits_non_zero_naming_the_field(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(
        json.dumps(
            {
                "mesh": {"builtin": "cube"},
                "lights": [
                    {
                        "kind": "spot",
                        "position": [0, 0, 1],
                        "direction": [0, 0, -1],
                        "spot": {"cutoff": 120},
                    }
                ],
            }
        )
    )
    r = toonlit("render", str(bad), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    assert "lights.0.spot.cutoff" in r.stderr
    assert not (tmp_path / "out" / "vertices.json").exists()


def test_unloadable_mesh_exits_non_zero(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"mesh": {"file": "missing.glb"}}))
    r = toonlit("render", str(bad), "--out", str(tmp_path))
    assert r.returncode == 2
    assert "mesh.file" in r.stderr and "missing.glb" in r.stderr


def test_file_form_reads_the_models_own_bin(tmp_path: Path, assets: Path) -> None:
    scene = tmp_path / "s.json"
    scene.write_text(
        json.dumps(
            {"mesh": {"file": str(assets / "TestScene.gltf")}, "outputs": {"vertex_detail": True}}
        )
    )
    r = toonlit("render", str(scene), "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert json.loads((tmp_path / "vertices.json").read_text())["count"] == 836


@pytest.mark.parametrize("which", ["render", "specialise", "compile"])
def test_gl_benchmarks_print_numbers(which: str) -> None:
    r = toonlit("bench", which, "--repeat", "1")
    assert r.returncode == 0, r.stderr
    assert "llvmpipe" in r.stdout or "NVIDIA" in r.stdout  # the GL renderer is named
    assert "ms" in r.stdout and "goal" in r.stdout
    assert "JIT nopt" in r.stdout  # the JIT mode is named beside the figures
    if which == "render":  # where the time over the floor goes, against what the goal allows
        assert "over the floor (ms): raster " in r.stdout and "the goal allows +" in r.stdout
    if which == "compile":  # the optimising JIT's figure sits beside the default's
        assert "optimising JIT (TOONLIT_JIT_OPTIMISE=1): median" in r.stdout


def test_bench_reference_prints_numbers() -> None:
    from service import bench

    report = bench.run("reference", repeat=1)
    assert report["vertices"] == 163842
    assert report["vertex_light_evaluations"] == 163842 * 8 * 4
    assert report["evaluations_per_s"] > 0
    assert "M evaluations/s" in bench.format_report(report)


def test_bench_http_measures_a_real_server() -> None:
    """A shortened `bench http`: a `toonlit serve` process, the standard scene and the
    preview request, every request answered."""
    from service import bench
    from service.bench import http as bench_http

    report = bench_http.run(repeat=2, requests=16, clients=2)
    assert report["requests"] == 16 and report["errors"] == 0
    assert report["preview_requests"] == 30 and report["preview_errors"] == 0
    assert report["single_http_median_ms"] > 0 and report["preview_single_median_ms"] > 0
    assert report["throughput_rps"] > 0 and report["preview_throughput_rps"] > 0
    text = bench.format_report(report)
    assert "llvmpipe" in text or "NVIDIA" in text
    assert "preview request (demo knot, all 7 images and the dump, JSON)" in text
    # throughput for one client and for all of them, each GL worker count, and their ratio
    from service.bench.http import gl_worker_counts

    assert gl_worker_counts(2) == [1, 2, 3] and gl_worker_counts(16) == [1, 2, 8, 16]
    assert set(report["throughput_by_gl_workers"]) >= {"1 worker", "2 workers"}
    for rates in report["throughput_by_gl_workers"].values():
        assert set(rates) == {"1 client", "2 clients"} and min(rates.values()) > 0
    assert report["clients_vs_one_ratio"] > 0 and "2 clients vs 1" in text
    assert 0 < report["python_before_draw_back_to_back_ms"] < 1e3
    assert 0 < report["python_before_draw_after_draw_ms"] < 1e3


def test_dump_names_the_texgen_of_each_texel_list(tmp_path: Path) -> None:
    scene = {
        "mesh": {"builtin": "cube"},
        "image": {"width": 16, "height": 16},
        "texgens": [{"source": "color0"}, {"source": "color1"}],
        "textures": [{"rows": [[[0, 0, 0, 255], [255, 255, 255, 255]]]}],
        "stages": [{"texgen": 1, "texture": 0, "preset": "replace"}],
    }
    path = tmp_path / "s.json"
    path.write_text(json.dumps(scene))
    assert toonlit("render", str(path), "--out", str(tmp_path)).returncode == 0
    dump = json.loads((tmp_path / "vertices.json").read_text())
    assert dump["texel_texgens"] == [1] and len(dump["texels"]) == 1
    assert len(dump["texcoords"]) == 2


@pytest.mark.parametrize("accuracy", ["hardware", "fast"])
def test_the_jit_mode_changes_speed_not_output(tmp_path: Path, accuracy: str) -> None:
    """llvmpipe's two JIT modes (a process-wide switch) give the same bytes: images and dump."""
    doc = json.loads((EXAMPLES / "eight_lights_knot.json").read_text())
    doc["accuracy"] = accuracy
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(doc))
    exe = Path(sys.executable).parent / "toonlit"
    from renderer.gl.context import jit_environ

    outs = {}
    for mode, optimise in (("nopt", False), ("optimising", True)):
        out = tmp_path / mode
        r = subprocess.run(
            [str(exe), "render", str(scene), "--out", str(out)],
            capture_output=True,
            text=True,
            cwd=ROOT,
            timeout=300,
            env=jit_environ(optimise),
        )
        assert r.returncode == 0, r.stderr
        outs[mode] = {p.name: p.read_bytes() for p in sorted(out.iterdir())}
    assert "final.png" in outs["nopt"] and "vertices.json" in outs["nopt"]
    assert outs["nopt"] == outs["optimising"]


@pytest.mark.parametrize("which", ["finish", "encode", "batch", "frames", "placement", "page"])
def test_the_newer_benchmarks_print_numbers(which: str) -> None:
    r = toonlit("bench", which, "--repeat", "1")
    assert r.returncode == 0, r.stderr
    assert "goal" in r.stdout and re.search(r"\d+\.\d+ (ms|s)", r.stdout), r.stdout
    if which == "finish":
        assert "outline screen" in r.stdout and "turntable of 8 frames" in r.stdout
        assert "outline lines" in r.stdout and "cel look + highlight + rim" in r.stdout
    if which == "encode":
        assert "OpenImageIO" in r.stdout and "fast" in r.stdout
    if which == "batch":
        assert "jobs 1" in r.stdout and "jobs 2" in r.stdout
    if which == "placement":
        assert "15000-node glTF file" in r.stdout
    if which == "page":
        assert "stored once" in r.stdout and "walker" in r.stdout
    if which == "frames":
        assert "8 directions x 8 times" in r.stdout and "64 single requests" in r.stdout
        assert "stored model" in r.stdout and "decode" in r.stdout


def test_bench_stability_prints_the_table_and_the_reference_is_exact() -> None:
    r = toonlit("bench", "stability", "--repeat", "3", "--json")
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    rows = {row["class"]: row for row in report["rows"]}
    assert set(rows) == {
        "ties", "near-degenerate vectors", "lights at vertices", "thresholds",
        "ill-conditioned coefficients", "extreme coordinates",
    }  # fmt: skip
    for row in rows.values():
        assert row["scenes"] == 3 and row["components"] > 0
        # the reference equals the 60-digit evaluation on every class
        assert row["max_diff"]["reference"] == 0, row
    for name in ("ties", "near-degenerate vectors", "thresholds"):  # none of them exempt
        assert rows[name]["beyond_bound"]["hardware"] == 0.0, rows[name]
    text = toonlit("bench", "stability", "--repeat", "1").stdout
    assert "| ties | 1 |" in text and "GL renderer" in text


def test_the_stability_oracle_rounds_a_tie_up() -> None:
    """The bench's decimal evaluation on the issue's smallest case: 0.75 x 22 = 16.5 -> 128."""
    import numpy as np

    from schemas.boundary import to_render_scene
    from schemas.parse import parse_scene
    from service.bench.stability import oracle_channel

    doc = {
        "mesh": {"arrays": {"positions": [[0, 0, -3], [1, 0, -3], [0, 1, -3]], "normals": [[0, 0, 1]] * 3}},
        "camera": {"eye": [0.0, 0.0, 0.0], "target": [0.0, 0.0, -1.0]},
        "lights": [{"kind": "point", "space": "view", "position": [0, 0, 2], "color": [22, 0, 0, 255], "a": [0.75, 0, 0], "k": [1, 0, 0]}],
        "channels": {"color0": {"lighting": True, "diffuse": "none", "attenuation": "spot"}},
        "registers": {"material0": [255, 255, 255, 255], "ambient0": [111, 0, 0, 255]},
    }  # fmt: skip
    scene = to_render_scene(parse_scene(doc))
    pos = np.array(doc["mesh"]["arrays"]["positions"], dtype=float)
    nor = np.array(doc["mesh"]["arrays"]["normals"], dtype=float)
    assert oracle_channel(scene, 0, pos, nor)[0][0] == 128


def test_a_single_render_writes_its_camera_and_bounds(tmp_path: Path) -> None:
    """camera.json beside final.png: the camera the render used, as the JSON answer reports
    it, and the box it framed."""
    from schemas.boundary import to_render_scene
    from schemas.parse import parse_scene

    doc = {"mesh": {"builtin": "torus", "detail": 2}, "image": {"width": 24, "height": 16}}
    scene = tmp_path / "s.json"
    scene.write_text(json.dumps(doc))
    r = toonlit("render", str(scene), "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    written = json.loads((tmp_path / "out" / "camera.json").read_text())
    want = to_render_scene(parse_scene(doc))
    np.testing.assert_allclose(written["camera"]["view"], want.camera.view, rtol=0, atol=0)
    np.testing.assert_allclose(written["camera"]["projection"], want.camera.projection, atol=0)
    lo, hi = want.mesh.bounds()
    assert written["bounds"] == {"min": lo.tolist(), "max": hi.tolist()}
    assert str(tmp_path / "out" / "camera.json") in r.stdout
