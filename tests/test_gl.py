"""The GPU renderer on a real EGL context (Mesa llvmpipe here) against the CPU reference."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from renderer import gx, shadergen
from renderer.gl import GLRenderer
from renderer.gx.evaluate import dump
from renderer.images import encode_png
from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from service.bench import hooks as bench_hooks
from tests.conftest import EXAMPLES
from tests.scenes import HARD_CASES, examples
from tests.test_properties import scenes as random_scenes

CHANNEL_NAMES = ("color0", "alpha0", "color1", "alpha1")
SCENES = {**HARD_CASES, **{f"example_{k}": v for k, v in examples().items()}}


def build(doc: dict[str, Any], **override: Any) -> Any:
    return to_render_scene(parse_scene({**doc, **override}, allow_file=True), base_dir=EXAMPLES)


def gpu_and_cpu(gl: GLRenderer, name: str, accuracy: str) -> tuple[Any, Any]:
    """The GPU's captured per-vertex values and the CPU reference's, for one test scene."""
    scene = build(SCENES[name], accuracy=accuracy, lighting_rate="vertex")
    frame = gl.render(scene, images=())
    assert frame.vertices is not None
    return frame.vertices, gx.evaluate(scene)


@pytest.mark.parametrize("name", sorted(SCENES))
def test_hardware_gpu_equals_reference(gl: GLRenderer, name: str) -> None:
    gpu, cpu = gpu_and_cpu(gl, name, "hardware")
    scene = build(SCENES[name], accuracy="hardware", lighting_rate="vertex")
    total = off = 0
    for ch in CHANNEL_NAMES:
        # semantics.md section 10: one step of S8 on at most 0.1% of components
        differs = _within_one_step(scene, ch, gpu.channels[ch].out.astype(np.int64), cpu)
        total += differs.size
        off += int(differs.sum())
    assert off <= 0.001 * total
    for a, b in zip(gpu.texcoords, cpu.texcoords, strict=True):
        assert np.abs(a - b).max() <= 1.0 / 255.0 + 1e-6
    np.testing.assert_allclose(gpu.position_eye, cpu.position_eye, rtol=1e-5, atol=1e-3)


@pytest.mark.parametrize("name", sorted(SCENES))
def test_fast_gpu_within_2_of_255(gl: GLRenderer, name: str) -> None:
    gpu, cpu = gpu_and_cpu(gl, name, "fast")
    for ch in CHANNEL_NAMES:
        diff = np.abs(gpu.channels[ch].out - cpu.channels[ch].out)
        assert diff.max() <= 2.0 / 255.0, ch


# the ubershader covers the vertex rate; the pixel rate always specialises
VERTEX_RATE = sorted(k for k, v in SCENES.items() if v.get("lighting_rate", "vertex") == "vertex")


@pytest.mark.parametrize("name", VERTEX_RATE)
@pytest.mark.parametrize("accuracy", ["hardware", "fast"])
def test_ubershader_equals_specialised(gl: GLRenderer, name: str, accuracy: str) -> None:
    scene = build(
        SCENES[name], accuracy=accuracy, outputs={"images": ["final", "color0", "alpha1"]}
    )
    spec = gl.render(scene)
    uber = gl.render(scene, ubershader=True)
    assert uber.key != spec.key and uber.key.uber
    assert spec.vertices is not None and uber.vertices is not None
    for ch in CHANNEL_NAMES:
        np.testing.assert_array_equal(
            uber.vertices.channels[ch].out, spec.vertices.channels[ch].out
        )
    for img in spec.images:
        np.testing.assert_array_equal(uber.images[img], spec.images[img])


def test_same_scene_same_bytes(gl: GLRenderer) -> None:
    scene = build(SCENES["example_eight_lights_knot"])
    a = gl.render(scene)
    b = gl.render(scene)
    for name in a.images:
        assert encode_png(a.images[name]) == encode_png(b.images[name])


def test_program_cache_counts_hits_and_misses(gl: GLRenderer) -> None:
    doc = {
        "mesh": {"builtin": "sphere", "detail": 1},
        "lights": [{"kind": "point", "position": [1, 2, 3]}],
        "image": {"width": 16, "height": 16},
        "channels": {"alpha1": {"lighting": True, "diffuse": "signed"}},
    }
    before_m, before_h = gl.cache.stats.misses, gl.cache.stats.hits
    gl.render(build(doc))
    assert gl.cache.stats.misses > before_m
    misses = gl.cache.stats.misses
    moved = {**doc, "lights": [{"kind": "point", "position": [-3, 0, 1], "color": [9, 8, 7, 6]}]}
    gl.render(build(moved))  # moving and recolouring a light never recompiles
    assert gl.cache.stats.misses == misses
    assert gl.cache.stats.hits > before_h


def test_per_render_objects_are_released(gl: GLRenderer) -> None:
    scene = build(SCENES["example_textured_duck"])
    gl.render(scene)
    count = len(gl.ctx.objects)
    for _ in range(3):
        gl.render(scene)
    assert len(gl.ctx.objects) == count == 0  # nothing waits for collection after a render


def test_two_renderers_in_one_thread_each_draw_in_their_own_context(gl: GLRenderer) -> None:
    """Creating, using and releasing a second context in the thread changes which context is
    current; each renderer must still draw with its own programs and objects."""
    duck = build(SCENES["example_textured_duck"])
    knot = build(SCENES["example_eight_lights_knot"])
    duck_alone = gl.render(duck).images["final"].copy()
    other = GLRenderer()
    try:
        knot_alone = other.render(knot).images["final"].copy()
        assert not np.array_equal(duck_alone, knot_alone)
        for _ in range(2):  # interleaved: every call enters its own context
            assert np.array_equal(gl.render(duck).images["final"], duck_alone)
            assert np.array_equal(other.render(knot).images["final"], knot_alone)
        assert np.array_equal(bench_hooks.draw_floor(gl, duck), bench_hooks.draw_floor(gl, duck))
    finally:
        other.release()
    # the released context was the current one: the session's renderer still draws
    assert np.array_equal(gl.render(duck).images["final"], duck_alone)


def test_render_targets_are_kept_cleared_and_bounded(
    gl: GLRenderer, monkeypatch: pytest.MonkeyPatch
) -> None:
    import renderer.gl.targets as targets

    doc = SCENES["example_textured_duck"]

    def render(w: int, h: int, background: list[int]) -> Any:
        scene = build(doc, image={"width": w, "height": h, "background": background})
        return gl.render(scene, images=("final",), capture=False).images["final"]

    gl._targets.clear()
    red = render(64, 48, [255, 0, 0, 255])
    kept = gl._targets[(64, 48, 1, "f1")][0]
    clear = render(64, 48, [0, 0, 0, 0])
    assert gl._targets[(64, 48, 1, "f1")][0] is kept  # the same targets, reused
    covered = np.any(clear != 0, axis=2)
    assert 0.05 < covered.mean() < 0.95
    assert np.array_equal(red[covered], clear[covered])  # the model, drawn alike
    assert (red[~covered] == (255, 0, 0, 255)).all()  # each render clears to its own colour
    assert len(gl.ctx.objects) == 0

    one_set = 64 * 48 * (4 + 4)
    monkeypatch.setattr(targets, "TARGET_CACHE_BYTES", one_set)
    render(48, 64, [0, 0, 0, 0])  # fits alone: the older set goes
    assert list(gl._targets) == [(48, 64, 1, "f1")]
    render(128, 96, [0, 0, 0, 0])  # larger than the budget: released with the render
    assert list(gl._targets) == [(48, 64, 1, "f1")]
    assert len(gl.ctx.objects) == 0


def test_floor_timing_and_probe_release_their_objects(gl: GLRenderer) -> None:
    from renderer.gl.draw import probe_frame

    scene = build(SCENES["example_textured_duck"])
    bench_hooks.draw_floor(gl, scene)
    assert len(gl.ctx.objects) == 0
    bench_hooks.time_vertex_stage(gl, scene, ubershader=False, repeat=1)
    assert len(gl.ctx.objects) == 0
    probe_frame(gl)
    assert len(gl.ctx.objects) == 0


def test_images_have_requested_names_and_size(gl: GLRenderer) -> None:
    images = ("final", "color0", "alpha0", "color1", "alpha1", "texcoord0", "texel0")
    for accuracy in ("hardware", "fast", "reference"):
        scene = build(
            SCENES["example_ramp_row_by_register"],
            accuracy=accuracy,
            outputs={"images": list(images)},
            image={"width": 64, "height": 48},
        )
        frame = gl.render(scene)
        assert tuple(frame.images) == images
        for img in frame.images.values():
            assert img.shape == (48, 64, 4) and img.dtype == np.uint8


def test_debug_images_show_the_channels(gl: GLRenderer) -> None:
    doc = {
        "mesh": {"builtin": "cube"},
        "camera": {"eye": [0, 0, 3]},
        "image": {"width": 32, "height": 32},
        "channels": {"color0": {"lighting": False}, "alpha0": {"lighting": False}},
        "registers": {"material0": [10, 200, 30, 99]},
        "outputs": {"images": ["final", "color0", "alpha0"]},
    }
    frame = gl.render(build(doc))
    assert frame.images["color0"][16, 16].tolist() == [10, 200, 30, 255]
    assert frame.images["alpha0"][16, 16].tolist() == [99, 99, 99, 255]
    assert frame.images["final"][16, 16].tolist() == [10, 200, 30, 99]  # passclr of pair 0
    assert frame.images["final"][0, 0].tolist() == [0, 0, 0, 0]  # the background


def test_texel_rule_on_the_gpu_matches_the_seed_table(gl: GLRenderer) -> None:
    # a flat-lit quad with colour c feeding s selects texel floor(c*256/255 + 0.5) of a 256 ramp
    ramp = [[[i, 0, 0, 255] for i in range(256)]]
    for c, texel in ((64, 64), (127, 127), (128, 129), (192, 193), (254, 255), (255, 255)):
        doc = {
            "mesh": {"builtin": "cube"},
            "camera": {"eye": [0, 0, 3]},
            "image": {"width": 8, "height": 8},
            "channels": {"color0": {"lighting": False}},
            "registers": {"material0": [c, 0, 0, 255]},
            "texgens": [{"source": "color0"}],
            "textures": [{"rows": ramp}],
            "stages": [{"preset": "replace"}],
        }
        frame = gl.render(build(doc), capture=False)
        assert frame.images["final"][4, 4, 0] == texel, c
        fast = gl.render(build(doc, accuracy="fast"), capture=False)
        assert fast.images["final"][4, 4, 0] == min(c * 256 // 255, 255), c  # the gl rule


def test_reference_pixel_rate_is_close_to_hardware_pixel_rate(gl: GLRenderer) -> None:
    doc = SCENES["example_pixel_rate_cube"]
    ref = gl.render(build(doc, accuracy="reference"), capture=False).images["final"]
    hw = gl.render(build(doc, accuracy="hardware"), capture=False).images["final"]
    differ = np.any(ref != hw, axis=2)
    assert differ.mean() < 0.01  # float32 against float64 at band edges only


# g-buffer layouts: uvs; uvs and colours; neither (position and normal only)
@pytest.mark.parametrize(
    "name", ["example_pixel_rate_cube", "example_vertex_colours_png_ramp", "example_spot_presets"]
)
def test_reference_pixel_rate_bands_are_invisible(
    gl: GLRenderer, name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The reference pixel path reads back and evaluates bands of rows to bound its memory;
    the images must not depend on the band height (uneven last band included)."""
    import renderer.gl.reference_pass as reference_pass

    images = ("final", "color0", "alpha1", "texcoord0", "texel0")
    doc = {**SCENES[name], "image": {"width": 96, "height": 80, "background": [9, 8, 7, 6]}}
    scene = build(doc, accuracy="reference", lighting_rate="pixel")
    whole = gl.render(scene, images=images, capture=False).images
    # a real image: several colours, over rows that many bands share
    assert len(np.unique(whole["final"].reshape(-1, 4), axis=0)) >= 4
    assert np.any(whole["final"] != (9, 8, 7, 6), axis=2).any(axis=1).sum() > 3 * 7
    monkeypatch.setattr(reference_pass, "REFERENCE_BAND_PIXELS", 96 * 7)  # 7-row bands, 3 rows last
    banded = gl.render(scene, images=images, capture=False).images
    for img in images:
        assert np.array_equal(banded[img], whole[img]), img
    # and the chunks of covered pixels that the pool's threads evaluate at once: one thread
    # or many, any chunk size, the same images
    monkeypatch.setattr(reference_pass, "REFERENCE_CHUNK_PIXELS", 97)
    chunked = gl.render(scene, images=images, capture=False).images
    monkeypatch.setattr(reference_pass.workpool, "WORKERS", 1)
    single = gl.render(scene, images=images, capture=False).images
    for img in images:
        assert np.array_equal(chunked[img], whole[img]), img
        assert np.array_equal(single[img], whole[img]), img


def test_pixel_rate_differs_from_vertex_rate_on_a_coarse_mesh(gl: GLRenderer) -> None:
    doc = SCENES["example_pixel_rate_cube"]
    pixel = gl.render(build(doc), capture=False).images["final"]
    vertex = gl.render(build(doc, lighting_rate="vertex"), capture=False).images["final"]
    assert np.any(pixel != vertex, axis=2).mean() > 0.005


def test_dump_holds_the_gpu_values(gl: GLRenderer, tmp_path: Path) -> None:
    scene = build(SCENES["sphere_spot_signed"], outputs={"vertex_detail": True})
    frame = gl.render(scene)
    assert frame.vertices is not None
    d = dump(frame.vertices, detail=True)
    assert d["count"] == scene.mesh.vertex_count and d["detail"]["color0"]["lights"]
    assert d["color0"] == frame.vertices.channels["color0"].out.astype(int).tolist()


def test_key_is_what_the_renderer_used(gl: GLRenderer) -> None:
    scene = build(SCENES["example_specular_alpha0"])
    assert gl.render(scene).key == shadergen.make_key(scene)


def test_pixel_rate_with_vertex_colours_matches_the_reference(gl: GLRenderer) -> None:
    # interpolated vertex colours are rounded to 8 bits before the integer rules, on the GPU as
    # in the reference's per-pixel path
    doc = {
        "mesh": {
            "arrays": {
                "positions": [[-1, -1, 0], [1, -1, 0], [0, 1, 0]],
                "normals": [[0, 0, 1]] * 3,
                "colors": [[255, 10, 0, 255], [0, 255, 40, 128], [30, 0, 255, 7]],
            }
        },
        "camera": {"eye": [0, 0, 2.5]},
        "image": {"width": 128, "height": 128},
        "lights": [{"kind": "point", "position": [0.3, 0.2, 1.0], "color": [180, 200, 220, 150]}],
        "channels": {
            "color0": {"material_source": "vertex", "ambient_source": "vertex", "diffuse": "clamp"},
            "alpha0": {"lighting": True, "material_source": "vertex"},
        },
        "lighting_rate": "pixel",
    }
    hw = gl.render(build(doc, accuracy="hardware"), capture=False).images["final"]
    ref = gl.render(build(doc, accuracy="reference"), capture=False).images["final"]
    assert np.any(hw != ref, axis=2).mean() < 0.01


def test_configure_driver_defaults_to_nopt_and_yields_to_the_user() -> None:
    from renderer.gl.context import configure_driver

    env: dict[str, str] = {}
    configure_driver(env)
    assert env == {"GALLIVM_PERF": "nopt"}
    env = {"GALLIVM_PERF": "no_filter_hacks"}
    configure_driver(env)
    assert env == {"GALLIVM_PERF": "no_filter_hacks"}  # an explicit choice wins
    for value in ("1", "true"):
        env = {"TOONLIT_JIT_OPTIMISE": value}
        configure_driver(env)
        assert "GALLIVM_PERF" not in env  # the driver's optimising default
    for value in ("0", "off", ""):
        env = {"TOONLIT_JIT_OPTIMISE": value}
        configure_driver(env)
        assert env["GALLIVM_PERF"] == "nopt"
    from renderer.envflags import EnvError

    for env in (
        {"TOONLIT_JIT_OPTIMISE": "fast"},
        {"TOONLIT_JIT_OPTIMISE": "fast", "GALLIVM_PERF": "nopt"},
    ):
        with pytest.raises(EnvError, match="TOONLIT_JIT_OPTIMISE='fast' is not a yes/no value"):
            configure_driver(env)


@pytest.mark.parametrize(("optimise", "expected"), [(False, "nopt"), (True, "driver default")])
def test_a_fresh_process_renders_in_the_configured_jit_mode(optimise: bool, expected: str) -> None:
    """The switch reaches the driver: a new process sets it before its first context, renders,
    and reports the mode the benchmarks print."""
    import subprocess
    import sys

    code = (
        "from renderer.gl.draw import GLRenderer, probe_frame\n"
        "from renderer.gl.context import jit_mode\n"
        "r = GLRenderer(); probe_frame(r); print(jit_mode(r.renderer)); r.release()\n"
    )
    from renderer.gl.context import jit_environ

    out = subprocess.run(
        [sys.executable, "-c", code],
        env=jit_environ(optimise),
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(__file__).resolve().parents[1],
    )
    assert out.stdout.strip() == expected


def test_png_of_a_row_reversed_view_equals_the_png_of_its_copy() -> None:
    """The GL readback reaches the encoder as a bottom-up view: OpenImageIO must write it row
    for row as a contiguous copy would be, and views it cannot take are packed first."""
    from renderer.images import decode_image

    rng = np.random.default_rng(7)
    pixels = rng.integers(0, 256, size=(33, 17, 4), dtype=np.uint8)
    flipped = pixels[::-1]
    assert not flipped.flags.c_contiguous
    png = encode_png(flipped)
    assert png == encode_png(np.ascontiguousarray(flipped))
    np.testing.assert_array_equal(decode_image(png, ("t",)), flipped)
    every_other = pixels[:, ::2]  # pixels not packed within a row
    np.testing.assert_array_equal(decode_image(encode_png(every_other), ("t",)), every_other)


def test_parallel_encoding_gives_each_image_its_own_bytes() -> None:
    """encode_pngs spreads images over threads; every PNG must be encode_png's alone, in the
    caller's order, and a caller that is itself the only thread of a busy pool must finish."""
    from concurrent.futures import ThreadPoolExecutor

    from renderer.images import encode_pngs

    rng = np.random.default_rng(3)
    images = {
        f"img{k}": rng.integers(0, 256, size=(20 + k, 9 + 2 * k, 4), dtype=np.uint8)
        for k in range(7)
    }
    alone = {name: encode_png(pixels) for name, pixels in images.items()}
    with ThreadPoolExecutor(max_workers=1) as pool:
        together = pool.submit(encode_pngs, images).result(timeout=60)
    assert list(together) == list(images)
    assert together == alone
    with ThreadPoolExecutor(max_workers=4) as pool:  # callers contending for the helpers
        runs = [pool.submit(encode_pngs, images) for _ in range(6)]
        assert all(run.result(timeout=60) == alone for run in runs)
    assert encode_pngs({"one": images["img0"]}) == {"one": alone["img0"]}
    assert encode_pngs({}) == {}


def test_frame_images_are_top_down(gl: GLRenderer) -> None:
    doc = {
        "mesh": {"builtin": "cube"},
        "image": {"width": 16, "height": 16},
        "camera": {"eye": [0.0, 0.0, 3.0], "target": [0.0, -1.5, 0.0]},
        "outputs": {"images": ["final"], "vertices": False},
    }
    img = gl.render(build(doc)).images["final"]
    covered = img[:, :, 3] > 0
    # looking down past the cube, it sits in the upper part of the frame: row 0 is the top
    assert covered[:8].sum() > covered[8:].sum()
    assert not img.flags.writeable  # a view of the readback, not a copy


def test_fast_mirror_wrap_is_gls_mirrored_repeat(gl: GLRenderer) -> None:
    """Fast accuracy samples with GL's own mirrored repeat, linear filtering included: mirroring
    a ramp T over s is exactly repeating [T, reversed T] over s / 2 (the texel indices and the
    blend weights agree, and halving s is exact in binary)."""
    ramp = [[30, 60, 200, 255], [220, 40, 40, 255], [40, 200, 60, 255], [250, 250, 90, 255]]

    def scene(wrap: str, row: list[list[int]], scale: float) -> Any:
        return build(
            {
                "mesh": {"builtin": "torus", "detail": 4},
                "image": {"width": 96, "height": 96},
                "accuracy": "fast",
                "texgens": [{"source": "uv0", "matrix": [[3 * scale, 0, -scale], [0, 0, 0.5]]}],
                "textures": [{"rows": [row], "filter": "linear", "wrap": wrap}],
                "stages": [{"preset": "replace", "raster": "none"}],
                "outputs": {"images": ["final"], "vertices": False},
            }
        )

    mirrored = gl.render(scene("mirror", ramp, 1.0)).images["final"]
    doubled = gl.render(scene("repeat", ramp + ramp[::-1], 0.5)).images["final"]
    covered = mirrored[:, :, 3] > 0
    assert covered.mean() > 0.2
    np.testing.assert_array_equal(mirrored, doubled)


@pytest.mark.parametrize("accuracy", ["hardware", "fast", "reference"])
def test_the_array_dump_writes_the_bytes_of_the_list_dump(gl: GLRenderer, accuracy: str) -> None:
    """The service serialises dump_arrays with orjson's numpy support; it must give the bytes
    (and the npz) that the lists give, for the GPU's captured values and the CPU's."""
    import orjson

    from renderer.gx.evaluate import dump_arrays
    from service.http.answers import _npz
    from service.render import json_bytes

    doc = SCENES["example_specular_alpha0"]
    scene = build(doc, accuracy=accuracy, outputs={"vertex_detail": True})
    frame = gl.render(scene)
    assert frame.vertices is not None
    arrays = dump_arrays(frame.vertices, detail=True)
    lists = dump(frame.vertices, detail=True)
    assert isinstance(arrays["position_eye"], np.ndarray) and isinstance(lists["alpha0"], list)
    assert arrays["detail"] and arrays["texels"]
    assert json_bytes(arrays) == orjson.dumps(lists)
    assert json.loads(json_bytes(arrays)) == lists
    assert _npz(arrays) == _npz(lists)


def test_the_array_dump_takes_any_dtype_and_layout() -> None:
    """orjson writes a float32 array in float32's shortest form (0.1, where the list of the
    same values has 0.10000000149011612) and refuses a view that is not C-contiguous:
    dump_arrays makes every array float64 or int64 and contiguous first."""
    import dataclasses

    import orjson

    from renderer.gx.evaluate import dump_arrays
    from service.render import json_bytes

    result = gx.evaluate(build(SCENES["example_specular_alpha0"]), detail=True)
    odd = dataclasses.replace(
        result,
        position_eye=result.position_eye.astype(np.float32),
        normal_eye=np.asfortranarray(result.normal_eye),
        texcoords=[np.asfortranarray(st.astype(np.float32)) for st in result.texcoords],
    )
    assert orjson.dumps(odd.position_eye[:1], option=orjson.OPT_SERIALIZE_NUMPY) != orjson.dumps(
        odd.position_eye[:1].tolist()
    )
    assert json_bytes(dump_arrays(odd, detail=True)) == orjson.dumps(dump(odd, detail=True))


def test_a_per_render_framebuffer_goes_with_its_render(
    gl: GLRenderer, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Targets over the keeping budget belong to their render. moderngl's ctx.fbo held the
    last framebuffer used, so they lived on (unqueued, which ctx.objects cannot show) until
    the next render."""
    import weakref

    import renderer.gl.targets as targets

    made: list[Any] = []
    for factory in ("framebuffer", "renderbuffer", "depth_renderbuffer"):
        original = getattr(gl.ctx, factory)

        def record(*args: Any, _original: Any = original, **kwargs: Any) -> Any:
            obj = _original(*args, **kwargs)
            made.append(weakref.ref(obj))
            return obj

        monkeypatch.setattr(gl.ctx, factory, record)
    monkeypatch.setattr(targets, "TARGET_CACHE_BYTES", 0)  # every target set is per-render
    scene = build(SCENES["example_textured_duck"], image={"width": 64, "height": 64})
    frame = gl.render(scene, images=("final", "color0"), capture=False)
    assert frame.images["final"].shape == (64, 64, 4)
    assert len(made) == 4  # 2 colour targets, depth, the framebuffer
    assert [ref() for ref in made] == [None] * 4
    assert len(gl.ctx.objects) == 0


def test_a_large_render_gives_its_memory_back(gl: GLRenderer) -> None:
    """A 4096x4096 render with all 7 images draws into 512 MiB of targets. Deleted, llvmpipe
    frees them only when a later scene is flushed; the renderer flushes one itself, so the
    memory goes with the render and not with the next request (it stayed 480 MiB up)."""
    small = build(SCENES["example_textured_duck"], image={"width": 64, "height": 64})
    import os

    from service.bench.timing import rss_kib as _rss_kib

    gl.render(small, capture=False)  # frees whatever an earlier test left to llvmpipe
    before = _rss_kib(os.getpid()) / 1024
    assert before > 0  # the RSS could be read
    big = build(
        SCENES["example_textured_duck"],
        image={"width": 4096, "height": 4096},
        outputs={"images": list(shadergen.IMAGES), "vertices": False},
    )
    frame = gl.render(big)
    assert len(frame.images) == 7
    del frame
    assert _rss_kib(os.getpid()) / 1024 - before < 150


def _channel_inputs(scene: Any, name: str) -> tuple[np.ndarray, np.ndarray]:
    """A channel's material M and ambient A per vertex, as 8-bit integers (N, c)."""
    c = ("color0", "alpha0", "color1", "alpha1").index(name)
    ch, pair = scene.channels[c], c // 2
    comps = slice(3, 4) if c % 2 else slice(0, 3)
    n = scene.mesh.vertex_count
    colours = scene.mesh.colors0 if pair == 0 or scene.mesh.colors1 is None else scene.mesh.colors1
    if colours is None:
        colours = np.full((n, 4), 255, np.uint8)

    def source(kind: str, register: tuple[int, ...]) -> np.ndarray:
        if kind == "vertex":
            return colours[:, comps].astype(np.int64)
        return np.tile(np.array(register, np.int64)[comps], (n, 1))

    return (
        source(ch.material_source, scene.material[pair]),
        source(ch.ambient_source, scene.ambient[pair]),
    )


def _within_one_step(scene: Any, name: str, gpu: np.ndarray, cpu: Any) -> np.ndarray:
    """semantics.md section 10, item 1: which components the hardware tier may show. The GPU's
    output must be the console multiply of M with the reference's Lq or with Lq one step of S8
    away (so 1 in the output, 2 at Lq 127 <-> 128 for odd M >= 129). Returns where it differs."""
    from renderer.gx.lighting import hardware_multiply

    ref = cpu.channels[name]
    differs = gpu != ref.out
    if not differs.any():
        return differs
    assert ref.sum is not None, f"{name}: an unlit channel passes M through, exactly"
    M, A = _channel_inputs(scene, name)
    T = ref.sum * 255.0
    Lq = np.clip(A + np.floor(np.clip(T, -255.0, 255.0) + 0.5).astype(np.int64), 0, 255)
    reachable = [hardware_multiply(M, np.clip(Lq + step, 0, 255)) for step in (-1, 0, 1)]
    ok = np.zeros_like(differs)
    for r in reachable:
        ok |= gpu == r
    assert ok.all(), f"{name}: beyond one step of S8 at {np.argwhere(~ok)[:3].tolist()}"
    return differs


# what section 10 exempts is left out by construction: a vertex within float32 rounding of a
# light, a specular direction whose half-vector is near the 1e-12 threshold
def _not_exempt(doc: dict[str, Any]) -> bool:
    positions = np.array(doc["mesh"]["arrays"]["positions"], dtype=np.float64)
    for light in doc["lights"]:
        if "position" in light:
            d = np.abs(positions - np.array(light["position"])).max(axis=1)
            if ((d > 0) & (d < 1e-5)).any():
                return False
        if light["kind"] == "specular":
            v = np.array(light["direction"], dtype=np.float64)
            h = -v / np.linalg.norm(v) + np.array([0.0, 0.0, 1.0])
            if 0 < np.linalg.norm(h) < 1e-3:
                return False
    return True


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(random_scenes().filter(_not_exempt))
def test_gpu_equals_cpu_on_random_scenes(gl: GLRenderer, doc: dict[str, Any]) -> None:
    """The property tests' random scenes (1-8 lights of every kind, every channel setting,
    zero normals, random registers and ramps), captured from the GPU against the CPU: hardware
    accuracy within section 10's bound (one step of S8, on at most 0.1% of components), fast
    within 2/255, and the same texture coordinates."""
    for accuracy in ("hardware", "fast"):
        scene = to_render_scene(
            parse_scene(
                {
                    **doc,
                    "accuracy": accuracy,
                    "image": {"width": 16, "height": 16},
                    "outputs": {"images": ["final"], "vertices": True},
                }
            )
        )
        frame = gl.render(scene)
        assert frame.vertices is not None
        cpu = gx.evaluate(scene)
        for name in ("color0", "alpha0", "color1", "alpha1"):
            gpu = frame.vertices.channels[name].out
            if accuracy == "hardware":
                differs = _within_one_step(scene, name, gpu.astype(np.int64), cpu)
                assert differs.mean() <= 0.001 or differs.sum() <= 1, name
            else:
                assert np.abs(gpu - cpu.channels[name].out).max() <= 2 / 255 + 1e-6, name
        for gpu_st, cpu_st in zip(frame.vertices.texcoords, cpu.texcoords, strict=True):
            assert np.abs(gpu_st - cpu_st).max() <= (1e-6 if accuracy == "hardware" else 2 / 255)


def _pixels_of_triangles(scene: Any, triangles: np.ndarray, size: int) -> np.ndarray:
    """A conservative mask of the pixels the given triangles may cover: each triangle's
    screen-space bounding box, one pixel wider."""
    pos = scene.mesh.positions
    clip = np.c_[pos, np.ones(len(pos))] @ (scene.camera.projection @ scene.camera.view).T
    w = np.where(np.abs(clip[:, 3]) < 1e-12, 1e-12, clip[:, 3])
    x = (clip[:, 0] / w + 1) / 2 * size
    y = (1 - clip[:, 1] / w) / 2 * size
    mask = np.zeros((size, size), bool)
    for t in triangles:
        if (clip[t, 3] <= 0).any():
            return np.ones((size, size), bool)  # behind the eye: no bound on where it lands
        x0, x1 = int(np.floor(x[t].min())) - 1, int(np.ceil(x[t].max())) + 1
        y0, y1 = int(np.floor(y[t].min())) - 1, int(np.ceil(y[t].max())) + 1
        mask[max(y0, 0) : max(y1, 0), max(x0, 0) : max(x1, 0)] = True
    return mask


@settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(random_scenes().filter(_not_exempt))
def test_hardware_images_equal_the_reference_images_on_random_scenes(
    gl: GLRenderer, doc: dict[str, Any]
) -> None:
    """The same random scenes as images, hardware against reference accuracy (section 10). At
    the vertex rate images follow the per-vertex values: every pixel outside the triangles of a
    vertex whose values differ is equal. At the pixel rate each pixel is lit like a vertex: within
    one step of S8 (2 in a value at most) on at most 0.1% of pixels of each channel image."""
    names = ["final", "color0", "alpha0", "color1", "alpha1"]
    size = 32
    for rate in ("vertex", "pixel"):
        images, scenes = {}, {}
        for accuracy in ("hardware", "reference"):
            scene = to_render_scene(
                parse_scene(
                    {
                        **doc,
                        "accuracy": accuracy,
                        "lighting_rate": rate,
                        "image": {"width": size, "height": size},
                        "outputs": {"images": names, "vertices": rate == "vertex"},
                    }
                )
            )
            frame = gl.render(scene)
            images[accuracy], scenes[accuracy] = frame, scene
        hw, ref = images["hardware"], images["reference"]
        if rate == "vertex":
            assert hw.vertices is not None and ref.vertices is not None
            bad = np.zeros(scenes["hardware"].mesh.vertex_count, bool)
            for name in ("color0", "alpha0", "color1", "alpha1"):
                gpu, cpu = hw.vertices.channels[name].out, ref.vertices.channels[name].out
                bad |= (gpu != cpu).any(axis=1)
            tris = scenes["hardware"].mesh.indices
            touched = _pixels_of_triangles(scenes["hardware"], tris[bad[tris].any(axis=1)], size)
            for name in names:
                a, b = hw.images[name].astype(int), ref.images[name].astype(int)
                same = (a == b).all(axis=2)
                assert same[~touched].all(), (rate, name)
            continue
        for name in names:
            diff = np.abs(hw.images[name].astype(int) - ref.images[name].astype(int))
            if name == "final":  # a texel boundary may fall either side of a one-step difference
                assert (diff.max(axis=2) > 0).mean() <= 0.01, (rate, name)
            else:
                assert diff.max() <= 2 and (diff.max(axis=2) > 0).mean() <= 0.001, (rate, name)


def test_a_frame_budget_reuses_targets_and_readbacks_and_frees_beyond_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """With a budget that holds the frame, the second render of a size allocates no target
    and no readback buffer and gives the same bytes; an image still held keeps its buffer from
    being reused; a frame over the budget is freed with its render."""
    import gc
    import weakref

    renderer = GLRenderer(frame_budget=8 << 20)
    scene = build(SCENES["example_textured_duck"], image={"width": 256, "height": 192})
    made: list[Any] = []
    for factory in ("renderbuffer", "depth_renderbuffer", "framebuffer"):
        original = getattr(renderer.ctx, factory)

        def record(*args: Any, _original: Any = original, **kwargs: Any) -> Any:
            obj = _original(*args, **kwargs)
            made.append(obj)
            return obj

        monkeypatch.setattr(renderer.ctx, factory, record)
    first = renderer.render(scene, images=("final",), capture=False).images["final"]
    first_bytes = first.tobytes()
    base = id(first.base)  # an id, not a reference: a reference would hold the buffer
    del first
    gc.collect()
    made.clear()
    second = renderer.render(scene, images=("final",), capture=False).images["final"]
    assert made == []  # no target made again
    assert id(second.base) == base  # the same readback buffer (kept, so its id is its own)
    assert second.tobytes() == first_bytes
    held = renderer.render(scene, images=("final",), capture=False).images["final"]
    assert held.base is not second.base  # `second` still views its buffer: not overwritten
    assert second.tobytes() == first_bytes
    # over the budget: per-render targets and buffers, gone with their render
    renderer.frame_budget = 1000
    renderer._targets.clear()
    renderer._readbacks.clear()
    big = renderer.render(scene, images=("final",), capture=False).images["final"]
    assert big.tobytes() == first_bytes and not renderer._readbacks and not renderer._targets
    ref = weakref.ref(big.base)
    del big
    gc.collect()
    assert ref() is None
    renderer.release()
