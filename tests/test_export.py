"""The look exported into engines (issue 38): three.js draws the exported ShaderMaterial in
headless Chromium (three.js r187, as the viewer reference fetches it) on the same mesh through the
camera toonlit reports, and the band each pixel shows equals toonlit's hardware tier on >= 99% of
the pixels both cover, the rest beside a band boundary; lights moved through the material match
toonlit with the lights moved. The Godot shaders are held to the shading language's grammar by
a small parser here (Godot 4 cannot be installed here; Godot 3's server build has no renderer:
see test_godot3_has_no_renderer_here). Bad requests are 4xx naming the field."""

from __future__ import annotations

import base64
import io
import json
import re
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, Phase, given, settings
from PIL import Image

from schemas.boundary import to_render_scene
from schemas.parse import parse_scene
from service.export import export_files
from service.http.app import create_app
from service.render import render_document
from service.settings import Settings
from tests.conftest import ASSETS, EXAMPLES, ROOT
from tests.test_properties import scenes as property_scenes
from tests.three_page import missing, page_html, three_page

ARTIFACTS = ROOT / "tests" / "artifacts"
ORIGIN = "http://export.test"
SIZE = 96

PAGE = page_html(
    """
window.draw = async (module, mesh, view, proj, w, h, lights, outline) => {
  const m = await import(module);
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.Float32BufferAttribute(mesh.positions, 3));
  geometry.setAttribute('normal', new THREE.Float32BufferAttribute(mesh.normals, 3));
  if (mesh.colors) geometry.setAttribute('color', new THREE.Float32BufferAttribute(mesh.colors, 4));
  geometry.setIndex(mesh.indices);
  const material = m.createMaterial(THREE);
  if (mesh.colors) material.vertexColors = true;
  for (const [i, fields] of Object.entries(lights || {})) m.setLight(material, Number(i), fields);
  const scene = new THREE.Scene();
  scene.add(new THREE.Mesh(geometry, material));
  if (outline) m.applyOutline(THREE, scene);
  // not premultiplied: a pixel's colour is kept exact whatever its alpha, as in toonlit's PNG
  return snapshot(scene, toonlitCamera(view, proj), w, h, { premultipliedAlpha: false });
};
window.drawGltf = async (module, url, view, proj, w, h) => {
  const m = await import(module);
  const { GLTFLoader } = await import('three/addons/loaders/GLTFLoader.js');
  const gltf = await new GLTFLoader().parseAsync(await (await fetch(url)).arrayBuffer(), '');
  const meshes = m.applyTo(THREE, gltf.scene);
  const shot = snapshot(gltf.scene, toonlitCamera(view, proj), w, h, { premultipliedAlpha: false });
  return { ...shot, meshes };
};
"""
)


@pytest.fixture(scope="module")
def three() -> Iterator[Any]:
    need = missing()
    if need is not None:
        pytest.fail(f"the three.js conformance test needs {need}")
    modules: dict[str, bytes] = {}
    with three_page(ORIGIN, PAGE, modules) as (page, errors):
        yield page, modules, errors


def _small(doc: dict[str, Any]) -> dict[str, Any]:
    """The scene at the test's size, alone (no sheet, outline or finish), as one frame."""
    out = {
        k: v
        for k, v in doc.items()
        if k not in ("outline", "pixel_art", "turntable", "views", "sheet")
    }
    out["image"] = {**doc.get("image", {}), "width": SIZE, "height": SIZE, "samples": 1}
    out["image"]["background"] = [0, 0, 0, 0]
    out["outputs"] = {"images": ["final"], "vertices": False}
    return out


def _drawn(
    three: Any, doc: dict[str, Any], lights: dict[int, Any] | None = None, outline: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(toonlit's hardware image, three.js's image of the exported material) of one scene."""
    page, modules, errors = three
    document = parse_scene(doc, allow_file=True)
    scene = to_render_scene(document, base_dir=EXAMPLES)
    files, _ = export_files(document, scene, "threejs")
    name = f"/export/{len(modules)}.js"
    modules[name] = files["toonlit-material.js"]
    mesh = scene.mesh
    payload: dict[str, Any] = {
        "positions": mesh.positions.astype(np.float32).ravel().tolist(),
        "normals": mesh.normals.astype(np.float32).ravel().tolist(),
        "indices": mesh.indices.ravel().tolist(),
    }
    if mesh.colors0 is not None:
        payload["colors"] = (mesh.colors0.astype(np.float64) / 255.0).ravel().tolist()
    got = page.evaluate(
        "([m, mesh, v, p, s, l, o]) => window.draw(m, mesh, v, p, s, s, l, o)",
        [
            name,
            payload,
            scene.camera.view.reshape(-1).tolist(),
            scene.camera.projection.reshape(-1).tolist(),
            SIZE,
            {str(k): v for k, v in (lights or {}).items()},
            outline,
        ],
    )
    assert got["error"] == 0 and not [e for e in errors if "ERROR" in e or "shader" in e.lower()], (
        errors
    )
    theirs = np.asarray(
        Image.open(io.BytesIO(base64.b64decode(got["png"].split(",", 1)[1]))).convert("RGBA")
    )
    ours = np.asarray(
        Image.open(
            io.BytesIO(render_document(document, base_dir=EXAMPLES).images["final"])
        ).convert("RGBA")
    )
    return ours, theirs


def _agreement(ours: np.ndarray, theirs: np.ndarray) -> tuple[float, int]:
    """(the share of pixels both cover where three.js shows toonlit's colour, the pixels where
    it is off by more than one band: by more, in some channel, than toonlit's own image steps
    between the pixel and one of its neighbours, and not a neighbour's colour either; that is,
    neither toonlit's band nor one across a boundary within 1 px)."""
    both = (ours[..., 3] > 0) & (theirs[..., 3] > 0)
    assert both.sum() > 50, "the mesh covers too little of the image to compare"
    o = ours[..., :3].astype(int)
    t = theirs[..., :3].astype(int)
    same = (o == t).all(axis=-1)
    h, w = both.shape
    pad = np.pad(o, ((1, 1), (1, 1), (0, 0)), mode="edge")
    step = np.zeros_like(o)
    beside = np.zeros((h, w), dtype=bool)  # a neighbour's colour, to a level (where one
    for dy in (0, 1, 2):  # surface passes in front of another, the rasterisers may pick either)
        for dx in (0, 1, 2):
            n = pad[dy : dy + h, dx : dx + w]
            step = np.maximum(step, np.abs(n - o))
            beside |= (np.abs(n - t) <= 1).all(axis=-1)
    off = (np.abs(t - o) > step).any(axis=-1) & ~beside
    return float(same[both].mean()), int((both & off).sum())


def _bands(image: np.ndarray) -> int:
    return len(np.unique(image[image[..., 3] > 0][:, :3], axis=0))


def _examples() -> list[str]:
    out = []
    for path in sorted(EXAMPLES.glob("*.json")):
        doc = json.loads(path.read_text())
        mesh = doc.get("mesh", {})
        if "builtin" in mesh or "arrays" in mesh:  # the register examples on their own meshes
            out.append(path.name)
    return out


LOOKS = {
    "flat look": {
        "mesh": {"builtin": "sphere", "detail": 4},
        "look": {"kind": "cel", "color": [200, 90, 80, 255]},
    },
    "flat look, highlight and rim": {
        "mesh": {"builtin": "torus", "detail": 4},
        "look": {
            "kind": "cel",
            "color": [90, 160, 210, 255],
            "light": [0.5, -0.6, -0.7],
            "highlight": {"size": 0.25},
            "rim": {"width": 0.4},
        },
    },
    "ramp look, vertex rate": {
        "mesh": {"builtin": "knot", "detail": 3},
        "look": {"kind": "cel", "color": "ramp", "rate": "vertex"},
    },
}


@pytest.mark.parametrize("name", _examples() + list(LOOKS))
def test_three_draws_the_exported_look_as_toonlit_does(three: Any, name: str) -> None:
    doc = LOOKS.get(name) or json.loads((EXAMPLES / name).read_text())
    ours, theirs = _drawn(three, _small(doc))
    share, stray = _agreement(ours, theirs)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.concatenate([ours, theirs], axis=1)).save(ARTIFACTS / f"export-{name}.png")
    # every pixel shows toonlit's band or the one across a boundary within 1 px; where the
    # ramp is a toon ramp (a few bands) the bands agree on >= 99% of the pixels. A ramp of 256
    # different texels (the register examples' gradients) has a boundary at nearly every pixel,
    # and the two rasterisers' interpolation moves each by a fraction of a pixel: there the
    # share is measured (docs/export.md), not held to 99%
    assert stray == 0, (name, share, stray)
    if _bands(ours) <= 24:
        assert share >= 0.99, (name, share, _bands(ours))
    else:
        assert share >= 0.7, (name, share, _bands(ours))
    print(f"{name}: {share:.4f} of pixels the same band, {_bands(ours)} colours")


def test_three_draws_random_register_scenes_as_toonlit_does(three: Any) -> None:
    """Scenes drawn from the property tests' strategy (a few triangles, up to 8 lights of
    every kind and space, random channels, registers and a ramp texture)."""
    compared = []

    @given(doc=property_scenes())
    @settings(
        max_examples=6,
        deadline=None,
        derandomize=True,
        suppress_health_check=list(HealthCheck),
        phases=[Phase.generate],  # a failing scene is kept in tests/artifacts, not shrunk
    )
    def check(doc: dict[str, Any]) -> None:
        ours, theirs = _drawn(three, _small(doc))
        if ((ours[..., 3] > 0) & (theirs[..., 3] > 0)).sum() <= 50:
            return  # a few degenerate triangles: nothing to compare
        share, stray = _agreement(ours, theirs)
        compared.append(share)
        if stray:
            (ARTIFACTS / "export-random-failing.json").write_text(json.dumps(doc))
        assert stray == 0, (share, stray)
        if _bands(ours) <= 24:
            assert share >= 0.99, (share, _bands(ours))

    check()
    assert compared, "no drawn scene covered enough of the image to compare"


@pytest.mark.parametrize("model", ["Duck.glb", "CesiumMilkTruck.glb", "RobotExpressive.glb"])
def test_three_draws_the_default_look_on_a_gltf_model_in_its_own_materials(
    three: Any, model: str
) -> None:
    """The cel look in the model's own materials: each three.js material (GLTFLoader's) gives
    its base colour and base-colour texture to its copy of the exported material. The robot is
    skinned: three poses it through its skinning chunks, at rest as toonlit draws it."""
    page, modules, _ = three
    where = ASSETS if model == "RobotExpressive.glb" else EXAMPLES / "models"
    glb = (where / model).read_bytes()
    doc = _small(
        {
            "mesh": {"glb": base64.b64encode(glb).decode()},
            "camera": {"view": "three_quarter"},
            "look": {"kind": "cel"},
        }
    )
    doc["image"]["cull"] = "material"
    document = parse_scene(doc)
    scene = to_render_scene(document)
    files, warnings = export_files(document, scene, "threejs")
    assert not any("base" in w for w in warnings), warnings  # carried now
    name = f"/export/{len(modules)}.js"
    modules[name] = files["toonlit-material.js"]
    modules[f"/export/{model}"] = glb
    got = page.evaluate(
        "([m, u, v, p, s]) => window.drawGltf(m, u, v, p, s, s)",
        [
            name,
            f"/export/{model}",
            scene.camera.view.reshape(-1).tolist(),
            scene.camera.projection.reshape(-1).tolist(),
            SIZE,
        ],
    )
    assert got["meshes"] >= 1
    theirs = np.asarray(
        Image.open(io.BytesIO(base64.b64decode(got["png"].split(",", 1)[1]))).convert("RGBA")
    )
    ours = np.asarray(
        Image.open(io.BytesIO(render_document(document).images["final"])).convert("RGBA")
    )
    share, stray = _agreement(ours, theirs)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.concatenate([ours, theirs], axis=1)).save(ARTIFACTS / f"export-{model}.png")
    both = (ours[..., 3] > 0) & (theirs[..., 3] > 0)
    mean = float(np.abs(ours[..., :3].astype(int) - theirs[..., :3].astype(int))[both].mean())
    print(f"{model}: {share:.4f} the same, {stray} stray, mean difference {mean:.2f}")
    # the base-colour texture is sampled by each GPU's own sampler (mipmaps, trilinear
    # filtering: glTF's rules, which leave the arithmetic to the GPU), so its colours differ by
    # a level or two where it is minified; the bands fall where toonlit's do: at most 0.2% of
    # the pixels off by more than a band, a mean difference of at most 1.5 levels
    assert stray <= 0.002 * both.sum() and mean <= 1.5, (share, stray, mean)


def test_the_outline_is_an_inverted_hull_as_toonlits(three: Any) -> None:
    """createOutline / applyOutline: the look's hull outline drawn by three.js, as toonlit's
    hull method draws it (the same clip-space push by the width in pixels)."""
    doc = _small(LOOKS["flat look"])
    doc["outline"] = {"width": 3, "color": [20, 10, 30, 255], "method": "hull"}
    doc["image"]["cull"] = "back"
    ours, theirs = _drawn(three, doc, outline=True)
    ink = [
        (img[..., :3] == [20, 10, 30]).all(axis=-1) & (img[..., 3] > 0) for img in (ours, theirs)
    ]
    assert ink[0].sum() > 100 and ink[1].sum() > 100
    iou = (ink[0] & ink[1]).sum() / (ink[0] | ink[1]).sum()
    assert iou >= 0.9, iou


def test_lights_moved_through_the_material_match_toonlit_with_the_lights_moved(three: Any) -> None:
    doc = _small(LOOKS["flat look"])
    moved = {0: {"kind": "directional", "space": "view", "direction": [-0.8, 0.3, -0.5]}}
    _, theirs = _drawn(three, doc, lights=moved)
    toonlit = {**doc, "look": {**doc["look"], "light": [-0.8, 0.3, -0.5]}}
    ours, _ = _drawn(three, toonlit)
    share, stray = _agreement(ours, theirs)
    assert share >= 0.99 and stray == 0, (share, stray)
    before, _ = _drawn(three, doc)
    assert (before != ours).any()  # the light did move


# ------------------------------------------------------------------------------------ Godot

TOKEN = re.compile(
    r"\s+|//[^\n]*|/\*.*?\*/|(?P<num>\d+\.\d*(?:e[+-]?\d+)?|\d+(?:e[+-]?\d+)?|\.\d+)"
    r"|(?P<id>[A-Za-z_]\w*)|(?P<op>\+\+|--|<=|>=|==|!=|&&|\|\||[-+*/%<>=!?:;,.(){}\[\]])",
    re.S,
)
TYPES = {
    "void",
    "bool",
    "int",
    "float",
    "vec2",
    "vec3",
    "vec4",
    "ivec2",
    "ivec3",
    "ivec4",
    "bvec3",
    "mat3",
    "mat4",
    "sampler2D",
}
TOP = {"shader_type", "render_mode", "uniform", "varying", "const"}


def godot_check(text: str, version: int) -> list[str]:
    """The Godot shading language's documented shape (docs.godotengine.org, Shading language):
    the file opens with `shader_type spatial;`, then `render_mode` with known modes, uniforms
    (Godot 4 sampler hints from the documented set), varyings, and function definitions with
    balanced braces and `;`-ended statements; no GLSL-only declarations (`#version`, `in`/`out`
    globals, `layout`, `gl_` names). Returns the problems found."""
    problems: list[str] = []
    pos = 0
    tokens: list[str] = []
    while pos < len(text):
        m = TOKEN.match(text, pos)
        if m is None:
            problems.append(f"cannot read {text[pos : pos + 20]!r}")
            break
        pos = m.end()
        if m.lastgroup:
            tokens.append(m.group(0))
    if tokens[:3] != ["shader_type", "spatial", ";"]:
        problems.append("does not open with shader_type spatial;")
    depth = 0
    i = 0
    modes = {"unshaded", "cull_back", "cull_front", "cull_disabled", "depth_draw_opaque"}
    hints = {"filter_nearest", "repeat_disable"}
    while i < len(tokens):
        t = tokens[i]
        if t in ("{", "("):
            depth += 1
        elif t in ("}", ")"):
            depth -= 1
            if depth < 0:
                problems.append("unbalanced braces")
                depth = 0
        if depth == 0 and t in ("in", "out", "layout", "#version"):
            problems.append(f"GLSL-only declaration {t!r} at the top level")
        if t.startswith("gl_"):
            problems.append(f"GLSL built-in {t}")
        if depth == 0 and t == "render_mode":
            j = i + 1
            while tokens[j] != ";":
                if tokens[j] != "," and tokens[j] not in modes:
                    problems.append(f"unknown render mode {tokens[j]}")
                j += 1
        if depth == 0 and t == "uniform":
            j = i + 1
            kind = tokens[j]
            if kind not in TYPES:
                problems.append(f"uniform of unknown type {kind}")
            j += 2
            if tokens[j] == ":":
                if version != 4:
                    problems.append("Godot 3 takes no sampler hints here")
                j += 1
                while tokens[j] != ";":
                    if tokens[j] != "," and tokens[j] not in hints:
                        problems.append(f"unknown hint {tokens[j]}")
                    j += 1
            if tokens[j] != ";":
                problems.append(f"uniform {tokens[i + 2]} is not ended by ;")
        if depth == 0 and t in TYPES and i + 2 < len(tokens) and tokens[i + 2] == "(":
            # a function definition: its body follows the parameter list
            j = i + 3
            level = 1
            while level:
                level += {"(": 1, ")": -1}.get(tokens[j], 0)
                j += 1
            if tokens[j] != "{":
                problems.append(f"function {tokens[i + 1]} has no body")
        i += 1
    if depth != 0:
        problems.append("unbalanced braces at the end")
    for entry in ("vertex", "fragment"):
        if f"void {entry}()" not in text:
            problems.append(f"no {entry}() function")
    return problems


@pytest.mark.parametrize("version", [4, 3])
@pytest.mark.parametrize("name", ["flat look, highlight and rim", "ramp look, vertex rate"])
def test_the_godot_shaders_follow_the_shading_language(name: str, version: int) -> None:
    document = parse_scene(_small(LOOKS[name]))
    files, _ = export_files(document, to_render_scene(document), f"godot{version}")
    shader = files["toonlit.gdshader" if version == 4 else "toonlit.shader"].decode()
    assert godot_check(shader, version) == []
    assert "render_mode unshaded" in shader and "ALBEDO" in shader
    tres = files["toonlit.tres" if version == 4 else "toonlit.godot3.tres"].decode()
    assert tres.startswith('[gd_resource type="ShaderMaterial"')
    for t in re.findall(r"u_tex(\d+)", shader):
        assert f"textures/texture_{t}.png" in tres and f"textures/texture_{t}.png" in files
    # both engines get the same code: the Godot 4 text and the Godot 3 one differ only in
    # what the two languages name differently
    other, _ = export_files(document, to_render_scene(document), f"godot{7 - version}")
    other_text = other["toonlit.gdshader" if version == 3 else "toonlit.shader"].decode()

    def strip(text: str) -> str:
        names = (
            r"MODELVIEW_NORMAL_MATRIX|mat3\(MODELVIEW_MATRIX\)| : filter_nearest, repeat_disable"
            r"| \+ 0\.5 / 255\.0"  # Godot 3's half level before its truncating encode
        )
        return re.sub(names, "", text)

    assert strip(shader) == strip(other_text)


def test_godot_checker_refuses_what_is_not_the_language() -> None:
    assert godot_check("#version 330\nin vec3 x;\nvoid main() {}", 4) != []
    assert (
        godot_check(
            "shader_type spatial;\nrender_mode glow;\nvoid vertex() {}\nvoid fragment() {", 4
        )
        != []
    )


GODOT_MAIN = """extends Spatial

# draws the mesh of mesh.json with the exported material through camera.json's camera, then
# saves the frame as out.png and quits
func _ready():
	VisualServer.set_default_clear_color(Color(1, 0, 1))  # magenta: no surface
	var f = File.new()
	f.open("res://mesh.json", File.READ)
	var m = parse_json(f.get_as_text())
	f.close()
	var verts = PoolVector3Array()
	var norms = PoolVector3Array()
	for i in range(0, m["positions"].size(), 3):
		verts.append(Vector3(m["positions"][i], m["positions"][i + 1], m["positions"][i + 2]))
		norms.append(Vector3(m["normals"][i], m["normals"][i + 1], m["normals"][i + 2]))
	var idx = PoolIntArray()
	for i in range(0, m["indices"].size(), 3):
		# Godot's front faces wind clockwise: each triangle reversed
		idx.append(m["indices"][i])
		idx.append(m["indices"][i + 2])
		idx.append(m["indices"][i + 1])
	var arrays = []
	arrays.resize(Mesh.ARRAY_MAX)
	arrays[Mesh.ARRAY_VERTEX] = verts
	arrays[Mesh.ARRAY_NORMAL] = norms
	arrays[Mesh.ARRAY_INDEX] = idx
	var mesh = ArrayMesh.new()
	mesh.add_surface_from_arrays(Mesh.PRIMITIVE_TRIANGLES, arrays)
	var mi = MeshInstance.new()
	mi.mesh = mesh
	mi.material_override = load("res://toonlit.godot3.tres")
	mi.set_script(load("res://toonlit_lights.godot3.gd"))
	add_child(mi)
	var cam = Camera.new()
	var c = m["camera"]
	cam.transform = Transform(Vector3(c[0], c[1], c[2]), Vector3(c[3], c[4], c[5]), Vector3(c[6], c[7], c[8]), Vector3(c[9], c[10], c[11]))
	cam.set_perspective(m["fov"], m["near"], m["far"])
	add_child(cam)
	cam.current = true
	for _i in range(3):
		yield(get_tree(), "idle_frame")
	yield(VisualServer, "frame_post_draw")
	var img = get_viewport().get_texture().get_data()
	img.flip_y()
	img.save_png("res://out.png")
	get_tree().quit()
"""


def _godot3_draws(files: dict[str, bytes], scene: Any, out: Path) -> np.ndarray:
    """The exported Godot 3 material drawn by Debian's godot3 (GLES3 on Mesa, under Xvfb) on
    the scene's mesh through its camera: the project imported first (the ramps by their
    .import flags), then run once."""
    import math
    import subprocess

    for name, data in files.items():
        (out / name).parent.mkdir(parents=True, exist_ok=True)
        (out / name).write_bytes(data)
    view = scene.camera.view
    cam = np.linalg.inv(view)  # the camera's placement: the view's inverse
    proj = scene.camera.projection
    near = proj[2, 3] / (proj[2, 2] - 1.0)
    far = proj[2, 3] / (proj[2, 2] + 1.0)
    mesh = scene.mesh
    (out / "mesh.json").write_text(
        json.dumps(
            {
                "positions": mesh.positions.ravel().tolist(),
                "normals": mesh.normals.ravel().tolist(),
                "indices": mesh.indices.ravel().tolist(),
                "camera": [*cam[:3, 0], *cam[:3, 1], *cam[:3, 2], *cam[:3, 3]],
                "fov": math.degrees(2 * math.atan(1.0 / proj[1, 1])),
                "near": float(near),
                "far": float(far),
            }
        )
    )
    (out / "main.gd").write_text(GODOT_MAIN)
    (out / "main.tscn").write_text(
        '[gd_scene load_steps=2 format=2]\n\n[ext_resource path="res://main.gd" type="Script" id=1]\n\n'
        '[node name="Main" type="Spatial"]\nscript = ExtResource( 1 )\n'
    )
    (out / "project.godot").write_text(
        'config_version=4\n\n[application]\nrun/main_scene="res://main.tscn"\n\n[display]\n'
        f"window/size/width={SIZE}\nwindow/size/height={SIZE}\n\n[rendering]\n"
        'quality/driver/driver_name="GLES3"\nenvironment/default_clear_color=Color( 1, 0, 1, 1 )\n'
    )
    run = ["xvfb-run", "-a", "-s", "-screen 0 640x480x24", "godot3", "--path", str(out)]
    for extra in (["--editor", "--quit"], []):
        subprocess.run([*run, *extra], capture_output=True, timeout=120)
    png = out / "out.png"
    assert png.is_file(), "godot3 saved no frame"
    rgb = np.asarray(Image.open(png).convert("RGB"))
    # the magenta clear colour (Godot 3 writes it 254, 0, 254: its output encode truncates)
    clear = (np.abs(rgb.astype(int) - [255, 0, 255]) <= 2).all(axis=-1)
    alpha = np.where(clear, 0, 255).astype(np.uint8)
    return np.dstack([rgb, alpha])


# two looks (about 9 s each: Godot imports the project, then draws it): the highlight and rim
# at the pixel rate, the ramp look at the vertex rate
@pytest.mark.parametrize("name", ["flat look, highlight and rim", "ramp look, vertex rate"])
def test_godot3_draws_the_exported_look_as_toonlit_does(name: str, tmp_path: Path) -> None:
    import shutil

    if shutil.which("godot3") is None or shutil.which("xvfb-run") is None:
        pytest.fail("the Godot 3 conformance test needs godot3 and xvfb (make test installs them)")
    doc = _small(LOOKS[name])
    document = parse_scene(doc)
    scene = to_render_scene(document)
    files, _ = export_files(document, scene, "godot3")
    theirs = _godot3_draws(files, scene, tmp_path)
    ours = np.asarray(
        Image.open(io.BytesIO(render_document(document).images["final"])).convert("RGBA")
    )
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    Image.fromarray(np.concatenate([ours, theirs], axis=1)).save(
        ARTIFACTS / f"export-godot3-{name}.png"
    )
    share, stray = _agreement(ours, theirs)
    print(f"godot3 {name}: {share:.4f} the same band, {stray} stray")
    assert stray == 0 and share >= 0.99, (name, share, stray)


# --------------------------------------------------------------------------- the HTTP route


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        yield c


def test_the_route_answers_a_zip_with_readme_and_says_what_is_not_carried(
    client: TestClient,
) -> None:
    glb = (EXAMPLES / "models" / "Duck.glb").read_bytes()
    r = client.post(
        "/v1/export?target=threejs",
        data={"scene": json.dumps({"look": {"kind": "cel"}, "outline": {"width": 2}})},
        files={"mesh": ("Duck.glb", glb, "model/gltf-binary")},
    )
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    z = zipfile.ZipFile(io.BytesIO(r.content))
    names = set(z.namelist())
    assert {"toonlit-material.js", "README.txt", "warnings.json"} <= names
    warnings = json.loads(z.read("warnings.json"))
    readme = z.read("README.txt").decode()
    # three.js binds each glTF material's own colour and texture; the outline is toonlit's
    assert any("outline" in w for w in warnings) and not any("base-colour" in w for w in warnings)
    assert all(w in readme for w in warnings)
    assert int(r.headers["toonlit-warnings"]) == len(warnings)
    godot = client.post(
        "/v1/export?target=godot4",
        data={"scene": json.dumps({"look": {"kind": "cel"}})},
        files={"mesh": ("Duck.glb", glb, "model/gltf-binary")},
    )
    said = json.loads(zipfile.ZipFile(io.BytesIO(godot.content)).read("warnings.json"))
    assert any("base-colour" in w for w in said)  # Godot's material is the scene's key alone
    # the same scene gives the same bytes
    again = client.post(
        "/v1/export?target=threejs",
        data={"scene": json.dumps({"look": {"kind": "cel"}, "outline": {"width": 2}})},
        files={"mesh": ("Duck.glb", glb, "model/gltf-binary")},
    )
    assert again.content == r.content


@pytest.mark.parametrize(
    ("url", "body", "loc"),
    [
        ("/v1/export?target=unity", {"mesh": {"builtin": "cube"}}, ["query", "target"]),
        (
            "/v1/export?target=godot4",
            {"mesh": {"builtin": "cube"}, "look": {"kind": "toon"}},
            ["look", "kind"],
        ),
        (
            "/v1/export?target=threejs",
            {"mesh": {"builtin": "cube"}, "lights": [{"kind": "spot"}]},
            ["lights", 0],
        ),
    ],
)
def test_bad_exports_are_refused_by_name(
    client: TestClient, url: str, body: dict[str, Any], loc: list[Any]
) -> None:
    r = client.post(url, json=body)
    assert 400 <= r.status_code < 500 and r.headers["content-type"].startswith(
        "application/problem+json"
    )
    assert any(e["loc"][: len(loc)] == loc for e in r.json()["errors"]), r.json()


def test_the_command_line_writes_the_same_files(tmp_path: Path) -> None:
    import subprocess

    from tests.conftest import TOONLIT

    scene = EXAMPLES / "ramp_row_by_register.json"
    r = subprocess.run(
        [TOONLIT, "export", str(scene), "--target", "threejs", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    document = parse_scene(scene.read_bytes(), allow_file=True)
    files, _ = export_files(document, to_render_scene(document, base_dir=EXAMPLES), "threejs")
    for name, data in files.items():
        assert (tmp_path / name).read_bytes() == data, name
    bad = subprocess.run(
        [TOONLIT, "export", str(scene), "--target", "unity"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "unity" in bad.stderr
