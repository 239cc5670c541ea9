"""An artist's toon look: ramps by stops and `look`, through validation, the renderer and the
HTTP app. The ramp's switch points are checked with a sampler written here from semantics.md
section 7, not the renderer's."""

from __future__ import annotations

import base64
import io
import json
import math
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from renderer.images import decode_image
from schemas.parse import SceneInvalid, parse_scene
from service.http.app import create_app
from service.render import render_document
from service.settings import Settings

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


# ----------------------------------------------------------------------------- ramps by stops


def spec_lookup(row: list[list[int]], s: float, rule: str, filter: str) -> list[int]:
    """semantics.md section 7, one row, clamp wrap: the texel value at s."""
    w = len(row)

    def texel(i: int) -> list[int]:
        return row[min(max(i, 0), w - 1)]

    u = s * w
    if filter == "nearest":
        return texel(math.floor(u + 0.5) if rule == "seed" else math.floor(u))
    u -= 0.5
    i0 = math.floor(u)
    f = u - i0
    a, b = texel(i0), texel(i0 + 1)
    return [math.floor(x + (y - x) * f + 0.5) for x, y in zip(a, b, strict=True)]


def greys(n: int) -> list[int]:
    """The band colours of an n-stop test ramp, dark to light."""
    return [round(255 * k / n) for k in range(n)]


def rows_of(ramp: dict[str, Any], **texture: Any) -> list[list[list[int]]]:
    """The rows the validated scene makes of a ramp texture."""
    doc = {"mesh": {"builtin": "cube"}, "texgens": [{}], "textures": [{"ramp": ramp, **texture}]}
    rows = parse_scene(doc).textures[0].rows
    assert rows is not None
    return rows


def ramp_rows(stops: list[float], size: int, rule: str, filter: str) -> list[list[list[int]]]:
    ramp = {
        "stops": [
            {"at": at, "color": [g, g, g, 255]}
            for at, g in zip(stops, greys(len(stops)), strict=True)
        ],
        "size": size,
    }
    return rows_of(ramp, texel_rule=rule, filter=filter)


@pytest.mark.parametrize("rule", ["seed", "gl"])
@pytest.mark.parametrize("filter", ["nearest", "linear"])
@pytest.mark.parametrize(
    "stops",
    [[0.0, 0.5], [0.0, 0.3, 0.7], [0.0, 0.13, 0.4, 0.61, 0.95]],
    ids=["2 stops", "3 stops", "5 stops"],
)
@pytest.mark.parametrize("size", [256, 64, 16])
def test_a_constant_ramp_switches_within_one_texel_of_each_stop(
    rule: str, filter: str, stops: list[float], size: int
) -> None:
    """(Under seed nearest the last texel serves 1.5 texels of s, so a stop closer than that to
    the end of a small ramp cannot be met within one: 0.95 needs W >= 16.)"""
    row = ramp_rows(stops, size, rule, filter)[0]
    assert len(row) == size
    grey = greys(len(stops))
    samples = np.linspace(0.0, 1.0, 40_001)
    values = np.array([spec_lookup(row, float(s), rule, filter)[0] for s in samples])
    for k in range(1, len(stops)):
        # where the lookup first reaches halfway between band k-1 and band k
        halfway = (grey[k - 1] + grey[k]) / 2
        switch = float(samples[np.argmax(values >= halfway)])
        assert abs(switch - stops[k]) <= 1 / size, (k, switch)
        # and the bands hold away from the stops
        inside = (samples > stops[k - 1] + 1 / size) & (samples < stops[k] - 1 / size)
        assert (values[inside] == grey[k - 1]).all()


def test_a_two_stop_ramp_splits_the_8_bit_lit_value_at_half_under_both_rules() -> None:
    """The lit value is 8-bit: s = L/255. L 127 is the first band and 128 the second."""
    for rule in ("seed", "gl"):
        row = ramp_rows([0.0, 0.5], 256, rule, "nearest")[0]
        assert spec_lookup(row, 127 / 255, rule, "nearest")[0] == 0
        assert spec_lookup(row, 128 / 255, rule, "nearest")[0] == 128


def test_a_linear_ramp_blends_between_stops_and_holds_the_ends() -> None:
    ramp = {
        "stops": [
            {"at": 0.75, "color": [200, 100, 0, 255]},
            {"at": 0.25, "color": [0, 0, 0, 255]},  # any order
        ],
        "interpolation": "linear",
        "size": 8,
    }
    row = rows_of(ramp, texel_rule="gl")[0]
    # texel i takes the colour at (i + 0.5) / 8 under gl
    for i, texel in enumerate(row):
        s = (i + 0.5) / 8
        f = min(max((s - 0.25) / 0.5, 0.0), 1.0)
        assert texel == [math.floor(200 * f + 0.5), math.floor(100 * f + 0.5), 0, 255], i


@pytest.mark.parametrize(
    ("ramp", "loc"),
    [
        ({"stops": []}, ["textures", 0, "ramp", "stops"]),
        ({"stops": [{"at": 1.5, "color": [0, 0, 0, 255]}]}, ["textures", 0, "ramp", "stops", 0, "at"]),
        ({"stops": [{"at": 0, "color": [0, 0, 0, 255]}], "size": 4096}, ["textures", 0, "ramp", "size"]),
        ({"stops": [{"at": 0, "color": [0, 0, 0]}]}, ["textures", 0, "ramp", "stops", 0, "color"]),
        ({"stops": [{"at": 0, "color": [0, 0, 0, 255]}], "interpolation": "cubic"},
         ["textures", 0, "ramp", "interpolation"]),
    ],
)  # fmt: skip
def test_a_bad_ramp_is_refused_naming_the_field(ramp: dict[str, Any], loc: list[Any]) -> None:
    with pytest.raises(SceneInvalid) as exc:
        parse_scene({"mesh": {"builtin": "cube"}, "texgens": [{}], "textures": [{"ramp": ramp}]})
    assert exc.value.errors[0]["loc"][: len(loc)] == loc


# -------------------------------------------------------------------------------------- looks


def look_scene(model: str, **look: Any) -> dict[str, Any]:
    return {
        "mesh": {"file": f"models/{model}"},
        "image": {"width": 160, "height": 160, "background": [0, 0, 0, 0], "cull": "material"},
        "camera": {"view": "three_quarter"},
        "look": {"kind": "cel", **look},
    }


def render(doc: dict[str, Any]) -> tuple[np.ndarray, Any]:
    document = parse_scene(json.dumps(doc), allow_file=True)
    r = render_document(document, base_dir=EXAMPLES)
    return np.asarray(Image.open(io.BytesIO(r.images["final"]))), (document, r)


@pytest.mark.parametrize("model", ["Duck.glb", "CesiumMilkTruck.glb"])
def test_a_cel_look_renders_a_model_opaque_in_its_own_colours_with_two_bands(model: str) -> None:
    img, (document, result) = render(look_scene(model))
    alpha = img[..., 3]
    body = alpha > 0
    # opaque on a transparent background: the body's alpha is the OPAQUE material's, 255
    assert set(np.unique(alpha).tolist()) == {0, 255}
    assert 0.1 < body.mean() < 0.9
    # its own colours: with white bands the look is the model's base colour x texture
    plain, _ = render(
        look_scene(model, bands={"stops": [{"at": 0.0, "color": [255, 255, 255, 255]}]})
    )
    lit = (img[..., :3] == plain[..., :3]).all(axis=2) & body
    shadow = body & ~lit
    # at least two bands: the lit one and the shadow, each a real share of the body
    assert lit.sum() > 0.15 * body.sum()
    assert shadow.sum() > 0.15 * body.sum()
    # in shadow, the colour is the plain one times the shadow colour (170, 150, 200 default)
    sh = np.array([170, 150, 200])
    want = np.floor(plain[shadow][:, :3].astype(np.float64) * sh / 255 + 0.5)
    assert np.abs(img[shadow][:, :3] - want).max() <= 2
    if model == "Duck.glb":  # a yellow duck
        r, g, b = plain[body][:, :3].mean(axis=0)
        assert r > 180 and g > 140 and b < 60
    # the expansion is an ordinary scene that renders the same bytes
    expanded = document.as_given()
    assert "look" not in expanded
    again = render_document(parse_scene(json.dumps(expanded), allow_file=True), base_dir=EXAMPLES)
    assert again.images["final"] == result.images["final"]


def test_a_flat_colour_look_and_the_demo_ramp_look() -> None:
    flat, _ = render(look_scene("Duck.glb", color=[40, 200, 90, 255]))
    body = flat[..., 3] > 0
    colours = {tuple(c) for c in flat[body][:, :3].tolist()}
    # the colour and the colour in shadow, nothing else (nearest bands, one flat colour)
    # hardware accuracy: the modulate stage's 8-bit product, rounded (170, 150, 200 shadow)
    assert colours == {(40, 200, 90), (27, 118, 71)}
    ramp, _ = render(look_scene("Duck.glb", color="ramp"))
    demo = {(38, 28, 70), (98, 62, 140), (214, 120, 150), (255, 214, 170)}
    got = {tuple(c) for c in ramp[ramp[..., 3] > 0][:, :3].tolist()}
    assert got <= demo and len(got) >= 3


def test_a_look_beside_a_field_it_sets_is_refused_naming_both() -> None:
    for field, value in (("stages", []), ("textures", []), ("channels", {})):
        with pytest.raises(SceneInvalid) as exc:
            parse_scene({"mesh": {"builtin": "cube"}, "look": {"kind": "cel"}, field: value})
        assert [e["loc"] for e in exc.value.errors] == [["look"], [field]]
    # lights: only when the look names its own light
    doc = {
        "mesh": {"builtin": "cube"},
        "lights": [{"kind": "directional", "direction": [0, 0, -1]}],
    }
    assert len(parse_scene({**doc, "look": {}}).lights) == 1
    with pytest.raises(SceneInvalid) as exc:
        parse_scene({**doc, "look": {"light": [1, 0, 0]}})
    assert [e["loc"] for e in exc.value.errors] == [["look"], ["lights"]]
    with pytest.raises(SceneInvalid) as exc:
        parse_scene({"mesh": {"builtin": "cube"}, "look": {"kind": "toon", "ambient": 300}})
    assert [e["loc"] for e in exc.value.errors] == [["look", "kind"], ["look", "ambient"]]


@pytest.fixture(scope="module")
def client() -> Iterator[TestClient]:
    with TestClient(create_app(Settings()), base_url="http://localhost") as c:
        yield c


def _glb_scene(**look: Any) -> dict[str, Any]:
    glb = base64.b64encode((EXAMPLES / "models" / "Duck.glb").read_bytes()).decode()
    return {
        "mesh": {"glb": glb},
        "image": {"width": 64, "height": 64, "background": [0, 0, 0, 0]},
        "look": {"kind": "cel", **look},
    }


def test_the_http_answers_return_the_expansion(client: TestClient) -> None:
    doc = _glb_scene()
    js = client.post("/v1/render", json=doc, headers={"Accept": "application/json"})
    assert js.status_code == 200, js.text
    scene = js.json()["scene"]
    assert "look" not in scene and scene["stages"][1]["color"]["c"] == "texture"
    assert len(scene["textures"][0]["rows"][0]) == 256  # the ramp's rows, not the ramp
    z = client.post("/v1/render", json=doc, headers={"Accept": "application/zip"})
    assert z.status_code == 200
    with zipfile.ZipFile(io.BytesIO(z.content)) as f:
        assert json.loads(f.read("scene.json")) == scene
    # an ordinary scene is answered without it
    plain = client.post(
        "/v1/render", json={"mesh": {"builtin": "cube"}}, headers={"Accept": "application/json"}
    )
    assert "scene" not in plain.json()
    bad = client.post("/v1/render", json={**doc, "stages": []})
    assert bad.status_code == 422
    assert bad.headers["content-type"].startswith("application/problem+json")
    locs = [e["loc"] for e in bad.json()["errors"]]
    assert ["look"] in locs and ["stages"] in locs


def _embedded(doc: dict[str, Any]) -> dict[str, Any]:
    """An example as a client posts it: a mesh.file becomes the embedded GLB."""
    mesh = dict(doc["mesh"])
    if "file" in mesh:
        mesh["glb"] = base64.b64encode((EXAMPLES / mesh.pop("file")).read_bytes()).decode()
    return {**doc, "mesh": mesh}


@pytest.mark.parametrize("name", sorted(p.stem for p in EXAMPLES.glob("*.json")))
def test_every_examples_filled_scene_validates_again_to_the_same_scene(name: str) -> None:
    """scene.json (defaults filled in) of every example, look or not, is an ordinary scene
    that validates to the same document; defaults that do not apply (mesh.detail for a file,
    camera.view beside an eye) are the only fields left out."""
    document = parse_scene((EXAMPLES / f"{name}.json").read_text(), allow_file=True)
    filled = document.as_given() if document.look is not None else document.filled()
    again = parse_scene(json.dumps(filled), allow_file=True)
    if document.look is None:
        assert again.model_dump(mode="json") == document.model_dump(mode="json")
        full = document.model_dump(mode="json", exclude_none=True)
        assert set(full) == set(filled)  # every top-level field is there, defaults included


def test_a_zip_answers_scene_json_posts_again_to_the_same_image(client: TestClient) -> None:
    """Through the service: a glTF scene with a file camera's defaults about it."""
    doc = _embedded(json.loads((EXAMPLES / "textured_duck.json").read_text()))
    first = client.post("/v1/render", json=doc, headers={"Accept": "application/zip"})
    assert first.status_code == 200, first.text
    with zipfile.ZipFile(io.BytesIO(first.content)) as f:
        scene, final = json.loads(f.read("scene.json")), f.read("final.png")
    assert "detail" not in scene["mesh"] and scene["image"]["width"] > 0  # defaults are there
    again = client.post("/v1/render", json=scene, headers={"Accept": "image/png"})
    assert again.status_code == 200, again.text
    assert again.content == final


def test_a_look_lights_per_pixel_unless_it_says_vertex() -> None:
    """Issue 36: a look's band edges follow the surface, not its triangles (lighting_rate
    pixel); look.rate vertex keeps the console's rate, a scene's own lighting_rate wins, and
    both at once are refused naming both."""
    base = {"mesh": {"builtin": "sphere"}}
    assert parse_scene({**base, "look": {"kind": "cel"}}).lighting_rate == "pixel"
    vertex = parse_scene({**base, "look": {"kind": "cel", "rate": "vertex"}})
    assert vertex.lighting_rate == "vertex"
    own = parse_scene({**base, "look": {"kind": "cel"}, "lighting_rate": "vertex"})
    assert own.lighting_rate == "vertex"
    assert parse_scene(base).lighting_rate == "vertex"  # registers keep the seed's rate
    with pytest.raises(SceneInvalid) as e:
        parse_scene({**base, "look": {"kind": "cel", "rate": "pixel"}, "lighting_rate": "vertex"})
    locs = {tuple(err["loc"]) for err in e.value.errors}
    assert ("look", "rate") in locs and ("lighting_rate",) in locs


def _highlight_mask(size: float, w: int, half: float) -> Any:
    """Where the highlight should be on a unit sphere seen head-on through an orthographic
    lens of half-height `half`: the specular lobe of semantics.md (a specular light along the
    look's default light, in the view; shininess 16: A = (0, 0, 1), K = (8, 0, -7)) times the
    clamped diffuse term, as 8 bits, past the band's first row of the 32-row texture."""
    import math

    from schemas.looks import DEFAULT_LIGHT, HIGHLIGHT_ROWS

    ys, xs = np.mgrid[0:w, 0:w]
    ex = ((xs + 0.5) / w * 2 - 1) * half
    ey = (1 - (ys + 0.5) / w * 2) * half
    q = ex**2 + ey**2
    n = np.stack([ex, ey, np.sqrt(np.clip(1 - q, 0, 1))], -1)
    d = np.array(DEFAULT_LIGHT, float)
    light = -d / np.linalg.norm(d)
    half_vec = light + np.array([0.0, 0.0, 1.0])
    half_vec /= np.linalg.norm(half_vec)
    nl = n @ light
    x = np.where(nl > 0, np.maximum(0.0, n @ half_vec), 0.0)
    lobe = np.clip(nl, 0, 1) * np.clip(x**2 / (8 - 7 * x**2), 0, 1)
    g = np.floor(lobe * 255 + 0.5)
    first = math.ceil((1 - size) * HIGHLIGHT_ROWS + 0.5)
    return (q < 1) & (np.floor(g / 255 * HIGHLIGHT_ROWS + 0.5) >= first)


@pytest.mark.parametrize("accuracy", ["reference", "hardware"])
@pytest.mark.parametrize("size", [0.15, 0.3, 0.6])
def test_the_highlight_band_sits_where_the_specular_attenuation_says(
    client: TestClient, accuracy: str, size: float
) -> None:
    """Issue 36: look.highlight on a sphere: the pixels it brightens are those where the
    specular lobe (computed here on the CPU from the sphere's own normals) passes 1 - size;
    exactly at the reference tier, within the band's edge at the hardware tier; a larger
    size, a larger band."""
    w = 160
    doc = {
        "mesh": {"builtin": "sphere", "detail": 5},
        "image": {"width": w, "height": w},
        "camera": {"eye": [0, 0, 5], "projection": "orthographic", "ortho_height": 2.4},
        "look": {"kind": "cel", "color": [200, 80, 80, 255], "highlight": {"size": size}},
        "accuracy": accuracy,
    }
    r = client.post("/v1/render", json=doc, headers={"Accept": "application/json"})
    assert r.status_code == 200, r.text[:300]
    img = decode_image(base64.b64decode(r.json()["images"]["final"]), ("x",)).astype(int)
    got = img[..., 1] > 200  # the band's green 80, white added in the highlight
    want = _highlight_mask(size, w, 1.2)
    assert want.sum() > 40
    wrong = (got ^ want).sum()
    # at the band's edge the 8-bit lobe and this float model may round apart
    assert wrong <= (0.03 if accuracy == "reference" else 0.1) * want.sum(), wrong


def test_the_highlight_expands_into_registers_that_render_the_same_bytes(
    client: TestClient,
) -> None:
    doc = {
        "mesh": {"builtin": "knot", "detail": 2},
        "image": {"width": 96, "height": 96},
        "look": {
            "kind": "cel",
            "color": [200, 80, 80, 255],  # on white the highlight would add nothing visible
            "highlight": {"size": 0.4, "color": [90, 90, 60, 255]},
        },
    }
    r = client.post("/v1/render", json=doc, headers={"Accept": "application/json"})
    assert r.status_code == 200, r.text[:300]
    expansion = r.json()["scene"]
    kinds = [light["kind"] for light in expansion["lights"]]
    assert kinds == ["directional", "specular"]
    assert expansion["channels"]["color1"]["attenuation"] == "specular"
    again = client.post("/v1/render", json=expansion, headers={"Accept": "application/json"})
    assert again.json()["images"]["final"] == r.json()["images"]["final"]
    plain = client.post(
        "/v1/render", json={**doc, "look": {"kind": "cel", "color": [200, 80, 80, 255]}}
    )
    assert plain.content != client.post("/v1/render", json=doc).content


@pytest.mark.parametrize(
    ("extra", "loc"),
    [
        ({"lights": [{"kind": "directional", "direction": [0, -1, 0]}]}, ["look", "highlight"]),
        ({"look": {"kind": "cel", "highlight": {"size": 0}}}, ["look", "highlight", "size"]),
        ({"look": {"kind": "cel", "highlight": {"size": 1.5}}}, ["look", "highlight", "size"]),
    ],
)
def test_bad_highlights_are_422s(client: TestClient, extra: dict[str, Any], loc: list[Any]) -> None:
    doc = {"mesh": {"builtin": "sphere"}, "look": {"kind": "cel", "highlight": {}}, **extra}
    r = client.post("/v1/render", json=doc)
    assert r.status_code == 422, r.text[:300]
    assert any(e["loc"][: len(loc)] == loc for e in r.json()["errors"]), r.json()["errors"]


@pytest.mark.parametrize("accuracy", ["reference", "hardware"])
@pytest.mark.parametrize("width", [0.2, 0.5])
def test_the_rim_band_follows_the_normal_texgen(
    client: TestClient, accuracy: str, width: float
) -> None:
    """Issue 36: look.rim on a sphere seen orthographically: the pixels it colours are those
    whose eye-space normal's z (the sphere's own, computed here) selects a rim texel; exact at
    the reference tier, within the band's edge at the hardware tier."""
    from schemas.looks import RIM_TEXELS

    w = 160
    doc = {
        "mesh": {"builtin": "sphere", "detail": 5},
        "image": {"width": w, "height": w},
        "camera": {"eye": [0, 0, 5], "projection": "orthographic", "ortho_height": 2.4},
        "look": {
            "kind": "cel",
            "color": [200, 80, 80, 255],
            "rim": {"width": width, "color": [0, 0, 100, 255]},
        },
        "accuracy": accuracy,
    }
    r = client.post("/v1/render", json=doc, headers={"Accept": "application/json"})
    assert r.status_code == 200, r.text[:300]
    img = decode_image(base64.b64decode(r.json()["images"]["final"]), ("x",)).astype(int)
    got = img[..., 2] > 140  # the bands' blue is at most 80; the rim adds 100
    ys, xs = np.mgrid[0:w, 0:w]
    ex = ((xs + 0.5) / w * 2 - 1) * 1.2
    ey = (1 - (ys + 0.5) / w * 2) * 1.2
    q = ex**2 + ey**2
    texel = np.floor(np.sqrt(np.clip(1 - q, 0, 1)) * RIM_TEXELS + 0.5)
    want = (q < 1) & ((texel + 0.5) / RIM_TEXELS <= width)
    assert want.sum() > 100
    wrong = (got ^ want).sum()
    assert wrong <= (0.03 if accuracy == "reference" else 0.1) * want.sum(), wrong
    expansion = r.json()["scene"]
    assert expansion["texgens"][-1]["source"] == "normal"
    again = client.post("/v1/render", json=expansion, headers={"Accept": "application/json"})
    assert again.json()["images"]["final"] == r.json()["images"]["final"]


def test_a_normal_texgen_is_the_eye_space_normal_through_its_matrix(client: TestClient) -> None:
    """The texgen source `normal` (the console's normal texgen): the dump's coordinates are
    the matrix times each vertex's eye-space normal, and the GPU's (hardware tier) agree with
    the CPU reference's."""
    doc = {
        "mesh": {"builtin": "sphere", "detail": 2},
        "image": {"width": 32, "height": 32},
        "texgens": [{"source": "normal", "matrix": [[1, 0, 0], [0, 0.5, 0.5]]}],
        "textures": [{"rows": [[[255, 0, 0, 255], [0, 255, 0, 255]]]}],
        "stages": [{"preset": "replace"}],
        "outputs": {"images": ["final"], "vertices": True},
    }
    dumps = {}
    for accuracy in ("hardware", "reference"):
        r = client.post(
            "/v1/render", json={**doc, "accuracy": accuracy}, headers={"Accept": "application/json"}
        )
        assert r.status_code == 200, r.text[:300]
        dumps[accuracy] = r.json()["vertices"]
    n = np.array(dumps["reference"]["normal_eye"])
    tc = np.array(dumps["reference"]["texcoords"][0])
    assert np.allclose(tc[:, 0], n[:, 0], atol=1e-6)
    assert np.allclose(tc[:, 1], 0.5 * n[:, 1] + 0.5 * n[:, 2], atol=1e-6)
    assert np.allclose(np.array(dumps["hardware"]["texcoords"][0]), tc, atol=1e-5)


def test_the_answers_scene_posts_again_beside_the_same_mesh_part(client: TestClient) -> None:
    """docs/look.md: ask for JSON, post its `scene` back with the model as the mesh part, and
    the image is the same bytes; the zip's scene.json too."""
    glb = (EXAMPLES / "models" / "Duck.glb").read_bytes()
    part = {"mesh": ("Duck.glb", glb, "model/gltf-binary")}
    doc = {"image": {"width": 64, "height": 64}, "look": {"kind": "cel"}}
    first = client.post(
        "/v1/render",
        data={"scene": json.dumps(doc)},
        files=part,
        headers={"Accept": "application/json"},
    ).json()
    assert "mesh" not in first["scene"]  # the part's place is not written as "glb": ""
    again = client.post(
        "/v1/render",
        data={"scene": json.dumps(first["scene"])},
        files=part,
        headers={"Accept": "application/json"},
    )
    assert again.status_code == 200, again.text
    assert again.json()["images"]["final"] == first["images"]["final"]
    zipped = client.post(
        "/v1/render",
        data={"scene": json.dumps(doc)},
        files=part,
        headers={"Accept": "application/zip"},
    )
    scene_json = json.loads(zipfile.ZipFile(io.BytesIO(zipped.content)).read("scene.json"))
    png = client.post("/v1/render", data={"scene": json.dumps(scene_json)}, files=part)
    assert png.status_code == 200 and png.content == base64.b64decode(first["images"]["final"])


def test_a_soft_band_edge_blends_over_its_width_and_a_hard_one_stays_put() -> None:
    """bands.stops[].soft: the look expands a soft edge into the plain stops of a linear ramp;
    the hard edges switch exactly where the constant ramp does, and the soft one blends
    over its width, centred on its stop."""
    from schemas import ramps

    dark, mid, light = [40, 30, 60, 255], [120, 100, 160, 255], [255, 255, 255, 255]
    stops = [
        {"at": 0.0, "color": dark},
        {"at": 0.3, "color": mid},
        {"at": 0.7, "color": light, "soft": 0.2},
    ]
    hard = ramps.Ramp.model_validate(
        {"stops": [{k: v for k, v in st.items() if k != "soft"} for st in stops]}
    )
    soft = ramps.Ramp.model_validate({"stops": stops})
    plain = ramps.without_soft_edges(soft)
    assert plain.interpolation == "linear"
    for s in np.linspace(0, 1, 201):
        want = ramps.colour_at(hard, float(s))
        got = ramps.colour_at(plain, float(s))
        if abs(s - 0.7) >= 0.1 - 1e-9:
            assert got == want, s  # outside the soft edge: the constant ramp's colour
    at = ramps.colour_at(plain, 0.7)
    assert all(
        min(a, b) < c < max(a, b) for a, b, c in zip(mid[:3], light[:3], at[:3], strict=True)
    )
    assert ramps.colour_at(plain, 0.6) == mid and ramps.colour_at(plain, 0.8) == light
    # through the look: the expansion holds the plain stops, and the rows follow them
    from schemas.looks import Look, expand

    expanded = expand(Look.model_validate({"bands": {"stops": stops}}))["textures"][0]["ramp"]
    scene = parse_scene({"mesh": {"builtin": "cube"}, "look": {"bands": {"stops": stops}}})
    assert expanded["interpolation"] == "linear" and all(
        "soft" not in st for st in expanded["stops"]
    )
    rows = scene.textures[0].rows
    assert rows is not None and len({tuple(c) for c in rows[0]}) > 3  # blended texels
