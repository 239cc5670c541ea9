"""The preview page in Debian's Chromium (Playwright) against a real `toonlit serve`."""

from __future__ import annotations

import base64
import json
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from renderer.images import decode_image
from tests.conftest import ROOT, post_scene

CHROMIUM = "/usr/bin/chromium"
ARTIFACTS = ROOT / "tests" / "artifacts"


def _missing() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright Python package (pip install playwright)"
    if not Path(CHROMIUM).exists() and not shutil.which("chromium"):
        return f"Debian's Chromium at {CHROMIUM} (apt-get install chromium; `make test` does it as root)"
    return None


MISSING = _missing()
pytestmark = pytest.mark.skipif(MISSING is not None, reason=f"browser tests need {MISSING}")


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(
            executable_path=CHROMIUM,
            args=["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"],
        )
        yield b
        b.close()


@pytest.fixture
def page(browser: Any, live_server: str) -> Iterator[Any]:
    # the tests' own predicates are evaluated in the page, which its Content-Security-Policy
    # forbids (no eval): they bypass it; test_the_page_works_under_its_own_csp does not
    pg = browser.new_page(viewport={"width": 1400, "height": 1000}, bypass_csp=True)
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(live_server + "/?demo=registers")  # the GX-register demo the tests drive
    wait_rendered(pg, 0)
    yield pg
    pg.close()
    assert errors == [], errors


def wait_rendered(pg: Any, after: int) -> int:
    """Wait until a render newer than `after` has been shown; return its sequence number."""
    pg.wait_for_function(
        f"Number(document.body.dataset.rendered || 0) > {after} && !document.body.dataset.rendering",
        timeout=60_000,
    )
    seq: int = pg.evaluate("Number(document.body.dataset.rendered)")
    return seq


def final_pixels(pg: Any) -> np.ndarray:
    b64 = pg.evaluate("window.toonlit.state.lastImages.final")
    return decode_image(base64.b64decode(b64), ("final",), max_size=4096)


def test_the_page_works_under_its_own_csp(browser: Any, live_server: str) -> None:
    pg = browser.new_page(viewport={"width": 1400, "height": 1000})
    blocked: list[str] = []
    pg.on(
        "console",
        lambda m: blocked.append(m.text) if "Content Security Policy" in m.text else None,
    )
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    response = pg.goto(live_server + "/")
    assert response is not None
    assert "frame-ancestors 'none'" in response.headers["content-security-policy"]
    pg.wait_for_selector("body[data-rendered]:not([data-rendering])", timeout=60_000)
    pg.wait_for_selector("#timings .fill", state="attached", timeout=60_000)  # sized via CSSOM
    assert pg.get_attribute("#final", "src").startswith("data:image/png;base64,")
    pg.close()
    assert blocked == [] and errors == [], (blocked, errors)


def test_page_loads_with_the_demo_scene_rendered(page: Any, live_server: str) -> None:
    img = page.locator("#final")
    assert page.evaluate("document.getElementById('final').naturalWidth") == 512
    assert img.get_attribute("src").startswith("data:image/png;base64,")
    assert len(page.locator("#debug-images img").all()) == 6
    assert "rendered" in page.inner_text("#status")
    assert '"lighting_rate"' in (page.text_content("#shader-key") or "")
    assert page.locator("#timings .bar").count() == 5
    pixels = final_pixels(page)
    assert len(np.unique(pixels.reshape(-1, 4), axis=0)) > 4  # bands, not a blank image
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "preview.png"))


def test_every_control_has_a_label(page: Any) -> None:
    unlabelled = page.evaluate("""() => [...document.querySelectorAll('#controls input, #controls select, #controls textarea')]
        .filter(e => !e.getAttribute('aria-label') && !(e.id && document.querySelector(`label[for="${e.id}"]`))
                     && !e.closest('label') && !(e.parentElement.id && document.querySelector(`label[for="${e.parentElement.id}"]`)))
        .map(e => e.outerHTML.slice(0, 80))""")
    assert unlabelled == []


def test_changing_a_light_colour_changes_the_pixels(page: Any) -> None:
    before = final_pixels(page)
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    picker = page.get_by_label("Colour colour").first  # light 0's colour picker
    picker.evaluate(
        "(e) => { e.value = '#00ff40'; e.dispatchEvent(new Event('input', {bubbles: true})); }"
    )
    wait_rendered(page, seq)
    after = final_pixels(page)
    assert page.evaluate("window.toonlit.state.scene.lights[0].color") == [0, 255, 64, 255]
    assert np.any(before != after, axis=2).mean() > 0.01


def test_uploading_the_duck_renders_the_duck(page: Any, assets: Path) -> None:
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.set_input_files("input[type=file]", str(assets / "Duck.glb"))
    seq = wait_rendered(page, seq)
    vertices = page.evaluate("window.toonlit.state.lastVertices.count")
    assert vertices == 2399
    pixels = final_pixels(page)
    background = pixels[0, 0]
    assert np.any(pixels != background, axis=2).mean() > 0.05  # the duck covers the frame
    # the model travels as a multipart part, not as base64 inside the scene
    assert page.evaluate("window.toonlit.state.scene.mesh") is None
    assert page.evaluate("window.toonlit.state.meshFile.name") == "Duck.glb"
    curl = page.evaluate("window.toonlit.curlCommand()")
    assert "-F 'mesh=@Duck.glb;type=model/gltf-binary'" in curl and len(curl) < 10_000
    assert "--form-string 'scene={" in curl
    assert page.locator("#mesh-panel select").first.input_value() == "uploaded Duck.glb"


def test_the_copied_multipart_curl_command_renders_the_same_duck(
    page: Any, assets: Path, tmp_path: Path
) -> None:
    """Run the page's own curl command beside the .glb: it answers the image the page shows."""

    import subprocess

    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.set_input_files("input[type=file]", str(assets / "Duck.glb"))
    wait_rendered(page, seq)
    shutil.copy(assets / "Duck.glb", tmp_path / "Duck.glb")
    curl = page.evaluate("window.toonlit.curlCommand()")
    subprocess.run(["bash", "-c", curl], cwd=tmp_path, check=True, timeout=120)
    png = (tmp_path / "final.png").read_bytes()
    assert np.array_equal(decode_image(png, ("curl",), max_size=4096), final_pixels(page))
    # the downloaded scene stands on its own: the model is embedded in it
    with page.expect_download() as info:
        page.click("#download-json")
    path = tmp_path / "scene.json"
    info.value.save_as(path)
    assert len(json.loads(path.read_text())["mesh"]["glb"]) > 1000


def test_an_invalid_value_shows_the_api_message_at_its_field(page: Any) -> None:
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    kind = page.locator("#lights-panel fieldset").first.get_by_label("Kind")
    kind.select_option("spot")
    wait_rendered(page, seq)
    cutoff = page.get_by_label("Spot cutoff (°)").first
    cutoff.fill("120")
    page.wait_for_function(
        "document.querySelector('[data-error-for=\"lights.0.spot.cutoff\"]').textContent.length > 0",
        timeout=60_000,
    )
    message = page.locator('[data-error-for="lights.0.spot.cutoff"]').inner_text()
    assert "less than or equal to 90" in message
    assert cutoff.get_attribute("aria-invalid") == "true"
    assert "Invalid scene" in page.inner_text("#errors")
    cutoff.fill("40")  # fixing it clears the message
    page.wait_for_function(
        "document.querySelector('[data-error-for=\"lights.0.spot.cutoff\"]').textContent === ''",
        timeout=60_000,
    )


def test_a_pasted_scene_reproduces_the_direct_api_image(page: Any, live_server: str) -> None:
    scene = {
        "mesh": {"builtin": "torus", "detail": 3},
        "camera": {"eye": [0.0, -2.0, 1.8], "up": [0.0, 0.0, 1.0]},
        "image": {"width": 256, "height": 256, "background": [250, 250, 250, 255]},
        "lights": [{"kind": "point", "position": [1.0, -1.0, 2.0], "color": [255, 0, 255, 255]}],
        "channels": {
            "color0": {"lighting": False},
            "color1": {"lighting": True, "diffuse": "clamp", "attenuation": "none"},
        },
        "registers": {"material1": [255, 192, 255, 255], "ambient1": [30, 255, 0, 255]},
        "texgens": [{"source": "color1"}],
        "textures": [{"rows": [[[10, 20, 60, 255], [40, 90, 170, 255], [200, 220, 250, 255]]] * 4}],
        "stages": [{"preset": "replace"}],
    }
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.locator("details", has_text="Scene JSON").locator("summary").click()
    page.fill("#scene-json", json.dumps(scene))
    page.click("#apply-json")
    wait_rendered(page, seq)
    # the controls now show the pasted scene
    assert page.locator("#mesh-panel select").first.input_value() == "torus"
    assert page.evaluate("window.toonlit.state.scene.lights.length") == 1
    direct = decode_image(post_scene(live_server, scene)[0], ("direct",), max_size=4096)
    assert np.array_equal(final_pixels(page), direct)


def test_copy_as_curl_and_download(page: Any, live_server: str, tmp_path: Path) -> None:
    page.click("#copy-curl")
    curl = page.evaluate("document.body.dataset.curl")
    assert curl.startswith(f"curl --fail -s -X POST {live_server}/v1/render") and "-d '" in curl
    with page.expect_download() as info:
        page.click("#download-json")
    path = tmp_path / "scene.json"
    info.value.save_as(path)
    downloaded = json.loads(path.read_text())
    assert downloaded == page.evaluate("window.toonlit.state.scene")
    assert downloaded["mesh"] == {"builtin": "knot", "detail": 3}


def test_orbit_by_dragging_moves_the_camera(page: Any) -> None:
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    before = page.evaluate("window.toonlit.state.scene.camera.eye")
    box = page.locator("#final").bounding_box()
    page.mouse.move(box["x"] + 100, box["y"] + 100)
    page.mouse.down()
    page.mouse.move(box["x"] + 180, box["y"] + 130, steps=5)
    page.mouse.up()
    wait_rendered(page, seq)
    after = page.evaluate("window.toonlit.state.scene.camera.eye")
    assert after != before
    # keyboard: the image is focusable and arrow keys orbit too
    page.focus("#final")
    page.keyboard.press("ArrowLeft")
    page.wait_for_function(
        f"JSON.stringify(window.toonlit.state.scene.camera.eye) !== '{json.dumps(after, separators=(',', ':'))}'"
    )


def test_uv_texgen_matrix_is_editable(page: Any) -> None:
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    source = page.locator("#textures-panel fieldset").first.get_by_label("Source")
    source.select_option("uv0")
    seq = wait_rendered(page, seq)
    scale = page.get_by_label("Matrix row s x")
    scale.fill("4")
    wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene.texgens[0].matrix") == [[4, 0, 0], [0, 1, 0]]
    assert page.inner_text("#errors") == ""


def test_rapid_changes_are_debounced_into_one_render(page: Any) -> None:
    seen: list[str] = []
    page.on("request", lambda r: seen.append(r.url) if r.url.endswith("/v1/render") else None)
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.evaluate("""() => {
        const pick = document.querySelector('#lights-panel input[type=color]');
        for (let i = 0; i < 10; i++) {
            pick.value = '#' + (i * 20).toString(16).padStart(2, '0') + '8040';
            pick.dispatchEvent(new Event('input', {bubbles: true}));
        }
    }""")
    wait_rendered(page, seq)
    assert len(seen) == 1  # ten edits within the debounce window: one request
    assert page.evaluate("window.toonlit.state.scene.lights[0].color.slice(0, 3)") == [180, 128, 64]


def test_explicit_stage_ops_are_edited_field_by_field(page: Any, live_server: str) -> None:
    """The demo's stage 1 has explicit colour and alpha ops: each field can be changed or handed
    back to the preset, and the page's image is what the API renders for the edited scene."""
    page.click("summary:has-text('Stages')")
    stage1 = page.locator("#stages-panel fieldset").nth(1)
    colour_c = stage1.get_by_label("Colour c")
    assert colour_c.input_value() == "raster_alpha"  # shown as given
    before = final_pixels(page)
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    colour_c.select_option("zero")  # no highlight: out = a = the ramp colour
    seq = wait_rendered(page, seq)
    scene = page.evaluate("window.toonlit.state.scene")
    assert scene["stages"][1]["color"] == {"a": "prev", "b": "konst", "c": "zero", "d": "zero"}
    after = final_pixels(page)
    assert np.any(before != after, axis=2).mean() > 0.001
    direct = decode_image(post_scene(live_server, scene)[0], ("direct",), max_size=4096)
    assert np.array_equal(after, direct)
    # back to the preset: the field is dropped, the rest of the op kept
    page.locator("#stages-panel fieldset").nth(1).get_by_label("Colour c").select_option("(preset)")
    seq = wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene.stages[1].color") == {
        "a": "prev",
        "b": "konst",
        "d": "zero",
    }
    # stage 0 has no explicit op: one field makes one, and handing it back removes the op
    stage0 = page.locator("#stages-panel fieldset").nth(0)
    stage0.locator("summary:has-text('Alpha op')").click()
    alpha_d = stage0.get_by_label("Alpha d")
    options = alpha_d.locator("option").all_inner_texts()
    assert "one" in options and "prev_alpha" not in options  # colour-op inputs are not offered
    assert options[0] == "(preset: texture)"  # stage 0 is `replace`: d = texture
    assert stage0.get_by_label("Alpha scale").locator("option").first.inner_text() == (
        "(preset: 1)"
    )
    alpha_d.select_option("one")
    seq = wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene.stages[0].alpha") == {"d": "one"}
    stage0 = page.locator("#stages-panel fieldset").nth(0)
    stage0.get_by_label("Alpha d").select_option("(preset)")
    wait_rendered(page, seq)
    assert page.evaluate("'alpha' in window.toonlit.state.scene.stages[0]") is False


def test_a_mesh_too_large_for_the_dump_still_previews_without_it(page: Any) -> None:
    """A sphere of detail 8 (655,362 vertices) passes the mesh limits but its dump is over the
    service's TOONLIT_MAX_DUMP_VALUES: the page shows the images and says why there is no dump."""
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.locator("#mesh-panel select").first.select_option("sphere")
    seq = wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.lastVertices.count") == 642  # detail 3
    page.get_by_label("Detail").fill("8")
    wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.lastVertices") is None
    notice = page.locator("#errors p.notice").inner_text()
    assert notice.startswith("Shown without the per-vertex dump: the per-vertex dump would hold")
    assert "TOONLIT_MAX_DUMP_VALUES" in notice
    pixels = final_pixels(page)
    assert np.any(pixels != pixels[0, 0], axis=2).mean() > 0.05  # the sphere is drawn
    assert page.locator("#debug-images img").count() == 6


def test_samples_and_outline_controls_reach_the_image(page: Any) -> None:
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.get_by_label("Samples (anti-aliasing)").select_option("4")
    seq = wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene.image.samples") == 4
    page.get_by_label("Outline", exact=True).check()
    seq = wait_rendered(page, seq)
    picker = page.get_by_label("Outline colour")
    picker.evaluate(
        "(e) => { e.value = '#ff0000'; e.dispatchEvent(new Event('input', {bubbles: true})); }"
    )
    seq = wait_rendered(page, seq)
    red = (final_pixels(page) == [255, 0, 0, 255]).all(axis=2).sum()
    assert red > 500, red  # the ring around the knot
    page.get_by_label("Outline method").select_option("screen")
    seq = wait_rendered(page, seq)
    page.get_by_label("Crease angle (°, empty: silhouette only)").fill("30")
    seq = wait_rendered(page, seq)
    outline = page.evaluate("window.toonlit.state.scene.outline")
    assert outline == {
        "color": [255, 0, 0, 255],
        "width": 2.0,
        "method": "screen",
        "crease_angle": 30,
    }
    assert (final_pixels(page) == [255, 0, 0, 255]).all(axis=2).sum() > 500
    page.get_by_label("Outline", exact=True).uncheck()
    wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene.outline") is None


def test_the_turntable_preview_plays_its_frames(page: Any) -> None:
    page.get_by_label("Turntable frames").fill("4")
    page.click("#play-turntable")
    page.wait_for_selector("#turntable:not([hidden])", timeout=60_000)
    seen: set[str] = set()
    for _ in range(40):
        seen.add(page.get_attribute("#turntable-frame", "src") or "")
        if len(seen) == 4:
            break
        page.wait_for_timeout(60)
    assert len(seen) == 4  # four different sides, shown in turn
    assert page.evaluate("window.toonlit.state.turntable.frameCount") == 4
    assert page.evaluate("window.toonlit.state.scene.turntable") is None  # the scene is kept
    page.click("#stop-turntable")
    assert page.locator("#turntable").is_hidden()


def test_chromium_decodes_an_answer_to_the_pixels_pillow_and_oiio_see(
    page: Any, live_server: str
) -> None:
    """The PNG writer's answers, as the browser decodes them (an opaque image: a canvas
    premultiplies alpha)."""
    import io

    from PIL import Image

    scene = {
        "mesh": {"builtin": "knot", "detail": 2},
        "image": {"width": 97, "height": 61, "background": [20, 40, 60, 255]},
        "texgens": [{"source": "color0"}],
        "textures": [{"rows": [[[40, 30, 80, 255], [200, 90, 120, 255], [255, 230, 190, 255]]]}],
        "stages": [{"preset": "replace"}],
        "outline": {"color": [250, 0, 0, 255], "width": 1.5},
    }
    body, _ = post_scene(live_server, scene)
    pillow = np.asarray(Image.open(io.BytesIO(body)).convert("RGBA"))
    oiio = decode_image(body, ("answer",))
    assert (pillow == oiio).all()
    b64 = base64.b64encode(body).decode()
    seen = page.evaluate(
        """async (b64) => {
            const img = new Image();
            img.src = `data:image/png;base64,${b64}`;
            await img.decode();
            const c = document.createElement("canvas");
            c.width = img.naturalWidth; c.height = img.naturalHeight;
            const g = c.getContext("2d");
            g.drawImage(img, 0, 0);
            return Array.from(g.getImageData(0, 0, c.width, c.height).data);
        }""",
        b64,
    )
    chromium = np.array(seen, dtype=np.uint8).reshape(61, 97, 4)
    assert (chromium == pillow).all()


def test_a_repeat_is_answered_from_the_pages_copy(page: Any) -> None:
    """The page sends the ETag of an answer it holds: the service answers 304, and the page
    shows its copy, the same pixels."""
    first = final_pixels(page)
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.locator("details", has_text="Image, accuracy and rate").locator("summary").click()
    width = page.get_by_label("Width")
    width.fill("500")
    seq = wait_rendered(page, seq)
    assert final_pixels(page).shape[1] == 500
    width.fill("512")  # the demo scene again
    wait_rendered(page, seq)
    assert page.evaluate("document.body.dataset.answerOrigin") == "page-copy"
    assert (final_pixels(page) == first).all()
    assert page.locator("#timings .bar").count() == 5
    assert "not modified" in (page.text_content("#timings") or "")


# ------------------------------------------------------------------ issue 17: items 7-10


def test_orbiting_an_uploaded_model_keeps_the_services_framing(page: Any, assets: Path) -> None:
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.set_input_files("input[type=file]", str(assets / "Duck.glb"))
    seq = wait_rendered(page, seq)
    framed = page.evaluate("window.toonlit.state.lastCamera")
    assert framed and framed["eye"] and framed["target"]
    before = final_pixels(page)
    cover = np.any(before != before[0, 0], axis=2).mean()
    box = page.locator("#final").bounding_box()
    page.mouse.move(box["x"] + 200, box["y"] + 200)
    page.mouse.down()
    page.mouse.move(box["x"] + 203, box["y"] + 200)
    page.mouse.up()
    wait_rendered(page, seq)
    cam = page.evaluate("window.toonlit.state.scene.camera")
    target, eye = np.array(framed["target"]), np.array(framed["eye"])
    assert np.allclose(cam["target"], target)  # around the model's centre, not the origin
    dist = np.linalg.norm(np.array(cam["eye"]) - target)
    assert abs(dist - np.linalg.norm(eye - target)) < 1e-3 * dist  # at the framed distance
    after = final_pixels(page)
    assert abs(np.any(after != after[0, 0], axis=2).mean() - cover) < 0.3 * cover  # still framed


def test_a_refused_pasted_field_is_dropped_on_the_next_edit(page: Any) -> None:
    scene = page.evaluate("window.toonlit.state.scene")
    scene["lights"][0] = {
        "kind": "spot",
        "position": [1, 2, 3],
        "direction": [-1, -2, -3],
        "spot": {"cutoff": 120, "fn": "cos"},
    }
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.locator("details", has_text="Scene JSON").locator("summary").click()
    page.fill("#scene-json", json.dumps(scene))
    page.click("#apply-json")
    page.wait_for_function(
        "document.getElementById('status').textContent.startsWith('422')", timeout=60_000
    )
    # an edit elsewhere: the refused cutoff goes, the render succeeds
    picker = page.get_by_label("Background colour")
    page.locator("details", has_text="Image, accuracy and rate").locator("summary").click()
    picker.evaluate(
        "(e) => { e.value = '#102030'; e.dispatchEvent(new Event('input', {bubbles: true})); }"
    )
    wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene.lights[0].spot.cutoff") is None
    assert "lights.0.spot.cutoff" in page.inner_text("#errors")  # said, as a notice
    assert final_pixels(page)[0, 0].tolist() == [16, 32, 48, 255]


def test_an_added_light_joins_the_lit_channels_and_the_hint_says_what_drives_the_ramp(
    page: Any,
) -> None:
    hint = page.locator("#lights-panel .ramp-hint").inner_text()
    assert "COLOR1's red" in hint and "light 0" in hint
    before = final_pixels(page)
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.get_by_role("button", name="Add light").click()
    wait_rendered(page, seq)
    channels = page.evaluate("window.toonlit.state.scene.channels")
    assert 2 in channels["color1"]["lights"] and 2 in channels["alpha0"]["lights"]
    assert "lights 0, 2" in page.locator("#lights-panel .ramp-hint").inner_text()
    assert np.any(final_pixels(page) != before, axis=2).mean() > 0.01  # it visibly lights


def test_mesh_image_textures_and_gltf_uploads(page: Any, assets: Path, tmp_path: Path) -> None:
    from tests.gltf_builder import TRI, Builder

    assert page.locator("#add-mesh-image").is_disabled()  # a builtin has no images
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.set_input_files("input[type=file]", str(assets / "Duck.glb"))
    seq = wait_rendered(page, seq)
    # an upload is drawn through the cel look; its registers are one click away
    assert page.locator("#add-mesh-image").is_disabled()
    page.click("#look-to-registers")
    seq = wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene.look") is None
    page.click("#add-mesh-image")
    seq = wait_rendered(page, seq)
    scene = page.evaluate("window.toonlit.state.scene")
    assert scene["textures"][-1]["mesh_image"] == 0
    assert any(tg["source"] == "uv0" for tg in scene["texgens"])
    assert page.locator("#textures-panel").get_by_label("Mesh image").count() == 1
    assert "rendered" in page.inner_text("#status")
    # a reload restores the work saved in the browser: the registers and the Duck
    before = final_pixels(page)
    page.wait_for_function("!document.body.dataset.saving")
    page.evaluate("window.toonlit.flushed()")
    page.reload()
    seq = wait_rendered(page, 0)
    assert page.evaluate("document.body.dataset.restored") == "1"
    assert page.evaluate("window.toonlit.state.meshFile.name") == "Duck.glb"
    assert page.evaluate("window.toonlit.state.scene.textures.at(-1).mesh_image") == 0
    assert (final_pixels(page) == before).all()
    # a .gltf (its buffers as data: URIs) is stored by the service as a .glb is, and drawn
    # by its id, through the cel look (a scene of registers gets one with a new model)
    b = Builder()
    b.mesh([{"attributes": {"POSITION": b.accessor(TRI)}}])
    path = tmp_path / "tri.gltf"
    path.write_text(json.dumps(b.gltf()))
    page.set_input_files("input[type=file]", str(path))
    wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.meshFile.name") == "tri.gltf"
    assert page.evaluate("window.toonlit.state.lastVertices.count") == 3


@pytest.mark.parametrize("width", [360, 800, 1400])
def test_the_layout_fits_from_a_phone_up(browser: Any, live_server: str, width: int) -> None:
    pg = browser.new_page(viewport={"width": width, "height": 900}, bypass_csp=True)
    pg.goto(live_server + "/")
    wait_rendered(pg, 0)
    overflow = pg.evaluate("document.documentElement.scrollWidth - window.innerWidth")
    assert overflow <= 0, overflow
    outside = pg.evaluate(
        """() => [...document.querySelectorAll('input, select, button, img, canvas')]
            .filter(e => e.offsetParent !== null)
            .filter(e => { const r = e.getBoundingClientRect(); return r.right > window.innerWidth + 1 || r.left < -1; })
            .map(e => e.outerHTML.slice(0, 60))"""
    )
    assert outside == []
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    pg.screenshot(path=str(ARTIFACTS / f"preview-{width}.png"), full_page=True)
    # the artist's page: a model in its look, the Look panel first
    pg.set_input_files("input[type=file]", str(ROOT / "examples" / "models" / "Duck.glb"))
    wait_rendered(pg, 1)
    assert pg.evaluate("document.documentElement.scrollWidth - window.innerWidth") <= 0
    assert (
        pg.evaluate(
            """() => [...document.querySelectorAll('#look-panel input, #look-panel select, #look-panel button, #look-panel canvas')]
            .filter(e => e.offsetParent !== null)
            .filter(e => { const r = e.getBoundingClientRect(); return r.right > window.innerWidth + 1 || r.left < -1; })
            .length"""
        )
        == 0
    )
    pg.screenshot(path=str(ARTIFACTS / f"preview-look-{width}.png"), full_page=True)
    pg.close()


# ------------------------------------------------------------------------- the artist's page

EXAMPLE_MODELS = ROOT / "examples" / "models"


def _set_value(pg: Any, selector: str, value: str, event: str = "input") -> None:
    pg.locator(selector).evaluate(
        f"(e, v) => {{ e.value = v; e.dispatchEvent(new Event('{event}', {{bubbles: true}})); }}",
        value,
    )


def _body(pixels: np.ndarray) -> np.ndarray:
    return np.any(pixels != pixels[0, 0], axis=2)


def test_the_artist_flow(page: Any) -> None:
    """Upload the Duck: its own colours; drag a band stop: the band moves; the view presets; an
    animation's time and its frames played in place; a 64 px sprite zoomed with hard pixels."""
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.set_input_files("input[type=file]", str(EXAMPLE_MODELS / "Duck.glb"))
    seq = wait_rendered(page, seq)
    scene = page.evaluate("window.toonlit.state.scene")
    assert scene["look"] == {"kind": "cel"} and "stages" not in scene
    duck = final_pixels(page)
    body = _body(duck)
    r, g, b = duck[body][:, :3].astype(float).mean(axis=0)
    assert r > 150 and g > 110 and b < 90, (r, g, b)  # a yellow duck, not the demo's ramp
    # the GX panels show what the look expands to, read-only
    assert page.locator("#advanced-fields").get_attribute("disabled") is not None
    assert page.locator("#stages-panel select").first.is_disabled()
    assert page.locator("#stages-panel fieldset").count() == 2

    def shadow_share() -> float:
        px = final_pixels(page)
        lum = px[..., :3].astype(float).sum(axis=2)
        inside = _body(px)
        return float((lum[inside] < 400).mean())

    before = shadow_share()
    handle = page.locator(".stop-handle[data-stop='1']")
    bar = page.locator(".ramp-bar").bounding_box()
    box = handle.bounding_box()
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.mouse.move(bar["x"] + 0.85 * bar["width"], box["y"] + box["height"] / 2, steps=6)
    page.mouse.up()
    seq = wait_rendered(page, seq)
    at = page.evaluate("window.toonlit.state.scene.look.bands.stops[1].at")
    assert 0.8 <= at <= 0.9, at
    after = shadow_share()
    assert after > before + 0.1, (before, after)  # the shadow band grew towards the light

    page.get_by_label("View", exact=True).select_option("right")
    seq = wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene.camera") == {"view": "right"}
    assert np.any(final_pixels(page) != duck, axis=2).mean() > 0.05

    # an animated model: its animation picked, a time scrubbed, its frames played in place
    page.set_input_files("input[type=file]", str(EXAMPLE_MODELS / "walker.glb"))
    seq = wait_rendered(page, seq)
    page.get_by_label("Animation", exact=True).select_option("0")
    seq = wait_rendered(page, seq)
    rest = final_pixels(page)
    _set_value(page, "input[type=range][data-loc='animation.time']", "0.5")
    seq = wait_rendered(page, seq)
    assert page.evaluate("window.toonlit.state.scene.animation") == {"index": 0, "time": 0.5}
    assert np.any(final_pixels(page) != rest, axis=2).mean() > 0.001
    page.click("#play-animation")
    page.wait_for_selector("#turntable:not([hidden])", timeout=60_000)
    assert page.evaluate("window.toonlit.state.turntable.frameCount") == 8
    assert page.locator("figure.main").is_hidden()  # played in place of the image
    assert "t = " in page.inner_text("#turntable-caption")
    page.click("#stop-turntable")

    # a 64 px sprite: shown at a whole multiple, its pixels hard
    page.locator("details", has_text="Image, accuracy and rate").locator("summary").click()
    page.get_by_label("Width", exact=True).fill("64")
    page.get_by_label("Height", exact=True).fill("64")
    seq = wait_rendered(page, seq)
    final = page.locator("#final")
    zoom = int(final.get_attribute("data-zoom") or "0")
    assert zoom >= 2
    assert final.evaluate("(e) => getComputedStyle(e).imageRendering") == "pixelated"
    # a whole multiple exactly: the content box, inside the 1 px border
    assert final.evaluate("(e) => [e.clientWidth, e.clientHeight]") == [64 * zoom, 64 * zoom]
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    page.screenshot(path=str(ARTIFACTS / "preview-artist.png"))


# every field of the document set away from its default: a register scene, and a look with
# several frames (views x animation times), a sheet and a pixel-art finish
def _full_scenes() -> list[dict[str, Any]]:
    walker = base64.b64encode((EXAMPLE_MODELS / "walker.glb").read_bytes()).decode()
    registers = {
        "mesh": {"builtin": "torus", "detail": 4},
        "camera": {
            "eye": [1.0, 2.0, 3.0],
            "target": [0.0, 0.5, 0.0],
            "up": [0.0, 1.0, 0.0],
            "projection": "orthographic",
            "fov_y": 50.0,
            "ortho_height": 3.0,
            "near": 0.2,
            "far": 50.0,
        },
        "image": {
            "width": 96,
            "height": 80,
            "background": [10, 20, 30, 0],
            "cull": "back",
            "samples": 2,
        },
        "lights": [
            {
                "kind": "spot",
                "space": "view",
                "color": [200, 100, 50, 255],
                "position": [1.0, 2.0, 3.0],
                "direction": [-1.0, -2.0, -3.0],
                "spot": {"cutoff": 40.0, "fn": "cos2"},
                "distance": {"ref_distance": 2.0, "ref_brightness": 0.25, "fn": "medium"},
            },
            {
                "kind": "specular",
                "direction": [0.0, 0.0, -1.0],
                "shininess": 30.0,
                "color": [255, 255, 255, 128],
            },
            {
                "kind": "point",
                "position": [0.0, 3.0, 0.0],
                "a": [1.0, 0.0, 0.0],
                "k": [1.0, 0.1, 0.0],
            },
        ],
        "channels": {
            "color0": {
                "lighting": True,
                "material_source": "vertex",
                "ambient_source": "vertex",
                "lights": [0, 2],
                "diffuse": "signed",
                "attenuation": "spot",
            },
            "alpha0": {
                "lighting": True,
                "lights": [1],
                "diffuse": "none",
                "attenuation": "specular",
            },
            "color1": {"lighting": True, "lights": [0], "diffuse": "clamp", "attenuation": "none"},
            "alpha1": {"lighting": False, "material_source": "register"},
        },
        "registers": {
            "material0": [250, 240, 230, 255],
            "ambient0": [10, 20, 30, 255],
            "material1": [255, 0, 255, 255],
            "ambient1": [40, 255, 0, 255],
        },
        "texgens": [
            {"source": "color1"},
            {"source": "uv0", "matrix": [[2.0, 0.0, 0.5], [0.0, 2.0, 0.25]]},
        ],
        "textures": [
            {
                "rows": [[[10, 20, 30, 255], [200, 100, 50, 255]]],
                "filter": "linear",
                "wrap": "mirror",
                "texel_rule": "gl",
            },
            {
                "ramp": {
                    "stops": [
                        {"at": 0.0, "color": [0, 0, 0, 255]},
                        {"at": 0.4, "color": [255, 255, 255, 255]},
                    ],
                    "interpolation": "linear",
                    "size": 64,
                }
            },
        ],
        "stages": [
            {"texgen": 0, "texture": 0, "raster": "pair1", "preset": "replace"},
            {
                "texgen": 1,
                "texture": 1,
                "raster": "pair0",
                "preset": "modulate",
                "konst": [1, 2, 3, 4],
                "color": {
                    "a": "prev",
                    "b": "texture",
                    "c": "raster_alpha",
                    "d": "zero",
                    "bias": 0.5,
                    "scale": 2.0,
                },
                "alpha": {"d": "konst"},
            },
        ],
        "accuracy": "fast",
        "lighting_rate": "pixel",
        "outline": {
            "color": [5, 6, 7, 255],
            "width": 3.0,
            "method": "screen",
            "crease_angle": 40.0,
        },
        "framing": "each",
    }
    look = {
        "mesh": {"glb": walker, "morph_weights": {}},
        "image": {"width": 48, "height": 48, "background": [0, 0, 0, 0], "cull": "material"},
        "look": {"kind": "cel", "color": [200, 120, 90, 255], "shadow": [90, 60, 120, 255],
                 "ambient": 30, "light": [0.5, -0.5, -0.7], "filter": "linear"},
        "animation": {"index": 0, "times": [0.0, 0.5], "in_place": True},
        "views": [{"view": "front"}, {"azimuth": 90.0, "elevation": 10.0, "projection": "orthographic", "pixels_per_unit": 20.0}],
        "framing": "shared",
        "sheet": {"columns": 2, "padding": 2, "trim": True, "pivot": "bottom_center", "fps": 12.0},
        "pixel_art": {"downscale": 2, "alpha_threshold": 100, "palette": 16},
        "outline": {"color": [20, 10, 30, 255], "width": 1.0, "method": "silhouette"},
        "outputs": {"images": ["final"], "vertices": False},
    }  # fmt: skip
    return [registers, look]


def _controls_show(pg: Any, scene: dict[str, Any]) -> list[str]:
    """Every select and number, text or checkbox control naming a field (data-loc) that the
    scene sets: the ones whose shown value is not the scene's."""
    controls = pg.evaluate(
        """() => [...document.querySelectorAll('select[data-loc], input[data-loc]')]
            .filter(e => !['color', 'file', 'range'].includes(e.type))
            .filter(e => !e.closest('#advanced-fields[disabled]'))
            .map(e => [e.dataset.loc, e.type === 'checkbox' ? e.checked : e.value])"""
    )
    wrong = []
    for loc, shown in controls:
        value: Any = scene
        for part in loc.split("."):
            key: Any = int(part) if part.isdigit() and isinstance(value, list) else part
            try:
                value = value[key]
            except (KeyError, IndexError, TypeError):
                value = None
                break
        if value is None or isinstance(value, (dict, list)):
            continue
        if isinstance(value, bool):
            ok = shown is value
        elif isinstance(value, (int, float)):
            ok = shown != "" and float(shown) == float(value)
        else:
            ok = shown == value
        if not ok:
            wrong.append(f"{loc}: shows {shown!r}, the scene has {value!r}")
    return wrong


@pytest.mark.parametrize("which", [0, 1], ids=["registers", "look with frames"])
def test_every_field_round_trips_through_the_page(page: Any, which: int, tmp_path: Path) -> None:
    from schemas.parse import parse_scene

    scene = _full_scenes()[which]
    parse_scene(scene)  # a valid scene
    seq = page.evaluate("Number(document.body.dataset.rendered)")
    page.locator("details", has_text="Scene JSON").locator("summary").click()
    page.fill("#scene-json", json.dumps(scene))
    page.click("#apply-json")
    wait_rendered(page, seq)
    assert page.locator("#errors").inner_text() == ""
    wrong = _controls_show(page, scene)
    assert not wrong, wrong
    with page.expect_download() as info:
        page.click("#download-json")
    path = tmp_path / "scene.json"
    info.value.save_as(path)
    saved = json.loads(path.read_text())
    # the same document, defaults aside
    assert parse_scene(saved).model_dump() == parse_scene(scene).model_dump()
    assert parse_scene(saved).look == parse_scene(scene).look


def test_the_api_key_is_kept_for_the_tab_and_left_out_of_curl(browser: Any, tmp_path: Path) -> None:
    import os
    import subprocess

    from service.readiness import free_port, wait_ready
    from tests.conftest import TOONLIT

    port = free_port()
    key = "artist-key-0123456789"
    proc = subprocess.Popen(
        [TOONLIT, "serve", "--host", "127.0.0.1", "--port", str(port), "--log-level", "warning"],
        env={**os.environ, "TOONLIT_API_KEYS": key},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        assert wait_ready(url, proc, timeout=60) is not None
        pg = browser.new_page(viewport={"width": 1400, "height": 1000}, bypass_csp=True)
        pg.goto(url + "/")
        pg.wait_for_selector("body[data-needs-key]", timeout=30_000)
        assert "an API key is needed" in pg.inner_text("#status")
        pg.fill("#api-key", "not-the-key")
        pg.press("#api-key", "Enter")
        pg.wait_for_function(
            "document.getElementById('status').textContent.includes('not accepted')"
        )
        pg.fill("#api-key", key)
        pg.press("#api-key", "Enter")
        wait_rendered(pg, 0)
        assert "rendered" in pg.inner_text("#status")
        assert pg.evaluate("sessionStorage.getItem('toonlit-api-key')") == key
        assert key not in pg.evaluate("window.toonlit.curlCommand()")
        pg.check("#curl-key")
        curl = pg.evaluate("window.toonlit.curlCommand()")
        assert f"Authorization: Bearer {key}" in curl
        # the command works as given
        r = subprocess.run(["bash", "-c", curl], cwd=tmp_path, timeout=120)
        assert r.returncode == 0 and (tmp_path / "final.png").read_bytes().startswith(b"\x89PNG")
        # kept for the tab: a reload renders without asking again
        pg.reload()
        wait_rendered(pg, 0)
        assert pg.input_value("#api-key") == key
        pg.close()
        # another tab (a new context) has no key
        ctx = browser.new_context()
        other = ctx.new_page()
        other.goto(url + "/")
        other.wait_for_selector("body[data-needs-key]", timeout=30_000)
        ctx.close()
    finally:
        proc.terminate()
        proc.wait(20)


def test_the_look_panels_defaults_and_band_rule_are_the_schemas(page: Any) -> None:
    """The Look panel draws its gradient bar and light sphere in the browser, with no request
    a drag: its defaults come from the service (GET /v1/look-defaults, schemas/looks.py's own
    constants), and its band rule is held here to schemas/ramps.colour_at on random bands
    (constant and linear, ties, stops out of order) at random and boundary values of s."""
    from schemas import looks, ramps

    rng = np.random.default_rng(25)
    cases = []
    for k in range(60):
        n = int(rng.integers(1, 6))
        at = np.round(rng.uniform(0, 1, n), 2).tolist()
        if n > 1 and k % 3 == 0:
            at[1] = at[0]  # a tie: the later stop wins
        stops = [{"at": a, "color": rng.integers(0, 256, 4).tolist()} for a in at]
        bands = {"stops": stops, "interpolation": "linear" if k % 2 else "constant"}
        for s in [*rng.uniform(0, 1, 5).round(4).tolist(), *at, 0.0, 1.0]:
            cases.append((bands, s))
    # soft edges (the look's bands.stops[].soft): the page draws the linear ramp they stand for
    soft_cases = []
    for _ in range(30):
        n = int(rng.integers(2, 6))
        at = sorted(np.round(rng.uniform(0, 1, n), 2).tolist())
        stops = [
            {
                "at": a,
                "color": rng.integers(0, 256, 4).tolist(),
                "soft": float(np.round(rng.uniform(0, 0.4), 2)),
            }
            for a in at
        ]
        for s in rng.uniform(0, 1, 6).round(4).tolist():
            soft_cases.append(({"stops": stops, "interpolation": "constant"}, s))
    cases += soft_cases
    got = page.evaluate(
        """async (cases) => {
            const m = await import('/static/panel-look.js');
            const d = m.lookDefaults();
            return { shadow: d.shadow, light: d.light, plain: m.bandsOf({}),
                     ramp: m.bandsOf({ color: 'ramp' }),
                     shaded: m.bandsOf({ shadow: [1, 2, 3, 255] }),
                     at: cases.map(([bands, s]) => m.bandAt(bands, s)) };
        }""",
        cases,
    )
    assert got["shadow"] == looks.DEFAULT_SHADOW and got["light"] == looks.DEFAULT_LIGHT
    for js, look in (
        (got["plain"], looks.Look()),
        (got["ramp"], looks.Look(color="ramp")),
        (got["shaded"], looks.Look(shadow=[1, 2, 3, 255])),
    ):
        want = looks._bands(look)
        assert js["stops"] == want["stops"] and js["interpolation"] == want["interpolation"]
    want_at = [
        ramps.colour_at(ramps.without_soft_edges(ramps.Ramp.model_validate(b)), s) for b, s in cases
    ]
    assert got["at"] == want_at
