// Sprite sheets and exports: directions, the animation's frames and clips, the sheet's layout,
// pixel art, and one-click downloads of what the API answers for the scene (the sheet zip with
// its engine files, the animated PNG).

import { getAt, severalFrames, state } from "./state.js";
import { button, el, numberInput, row, selectInput, setField } from "./dom.js";
import { postFor } from "./client.js";
import { setStatus, showProblem } from "./preview.js";

const DIRECTIONS = [0, 4, 8, 16];

function directionsInput() {
  const n = state.scene.turntable ? state.scene.turntable.frames ?? 8 : 0;
  return el("select", { "data-loc": "turntable.frames", title: "how many directions the sheet is drawn from, one row each (the camera turns around the model)",
    on: { change: (e) => {
      const k = parseInt(e.target.value, 10);
      if (!k) setField(["turntable"], undefined, true);
      else setField(["turntable"], { ...(state.scene.turntable || {}), frames: k }, true);
    } } },
  ...DIRECTIONS.map((k) => el("option", { value: String(k), text: k ? `${k} directions` : "one view (no sheet)", selected: k === n || (!DIRECTIONS.includes(n) && k === 0 && !n) })));
}

/** The clips of the model a sheet draws (animation.clips), each with `frames` samples. */
function clipsControl() {
  const anims = state.model ? state.model.animations : [];
  if (!anims.length) return [];
  const anim = state.scene.animation || {};
  const chosen = new Set((anim.clips || []).map((c) => c.name));
  const frames = (anim.clips && anim.clips[0] && anim.clips[0].frames) || anim.frames || 8;
  const boxes = anims.map((a) => el("label", { class: "check", title: `${a.duration.toFixed(2)} s` },
    el("input", { type: "checkbox", "data-clip": a.name, checked: chosen.has(a.name), on: { change: () => writeClips() } }), ` ${a.name}`));
  const count = el("input", { type: "number", min: 1, max: 64, step: 1, value: frames, id: "clip-frames", "aria-label": "frames a clip",
    title: "samples over each clip, its loop's end left out", on: { change: () => writeClips() } });
  const writeClips = () => {
    const names = boxes.map((b) => b.querySelector("input")).filter((i) => i.checked).map((i) => i.dataset.clip);
    const n = Math.max(1, parseInt(count.value || "8", 10));
    if (!names.length) setField(["animation"], undefined, true);
    else setField(["animation"], { clips: names.map((name) => ({ name, frames: n })), in_place: true }, true);
  };
  const wrap = el("span", { class: "clips" }, ...boxes);
  wrap.id = "clips";
  return [row("Clips in the sheet", wrap, ["animation", "clips"]), row("Frames a clip", count, ["animation", "clips"])];
}

function pivotInput() {
  const v = getAt(state.scene, ["sheet", "pivot"]);
  const now = Array.isArray(v) ? "center" : v || "center";
  return selectInput(["sheet", "pivot"], ["center", "bottom_center", "ground"], now);
}

function pixelArt() {
  const on = !!state.scene.pixel_art;
  const toggle = el("input", { type: "checkbox", checked: on, "data-loc": "pixel_art", title: "render larger, keep each block's majority colour, binary alpha, fewer colours",
    on: { change: (e) => setField(["pixel_art"], e.target.checked ? { downscale: 4, palette: 16 } : undefined, true) } });
  const out = [row("Pixel art", toggle, ["pixel_art"])];
  if (on) {
    out.push(row("Downscale (1-8)", numberInput(["pixel_art", "downscale"], 1, { int: true, step: 1 }), ["pixel_art", "downscale"]));
    out.push(row("Palette colours (0: no limit)", numberInput(["pixel_art", "palette"], 0, { int: true, step: 1 }), ["pixel_art", "palette"]));
    out.push(row("Alpha threshold (0-255)", numberInput(["pixel_art", "alpha_threshold"], 128, { int: true, step: 1 }), ["pixel_art", "alpha_threshold"]));
  }
  return out;
}

/** Download what the API answers for the scene as `accept` (the sheet zip, the animated PNG). */
async function download(accept, name, url = "/v1/render") {
  setStatus(`rendering ${name}…`);
  const resp = await postFor(accept, url);
  if (!resp.ok) {
    const problem = await resp.json().catch(() => ({ title: String(resp.status), detail: "" }));
    showProblem(problem);
    setStatus(`${resp.status} ${problem.title}`);
    return;
  }
  const blob = await resp.blob();
  const a = el("a", { href: URL.createObjectURL(blob), download: name });
  document.body.append(a);
  a.click();
  a.remove();
  setStatus(`saved ${name} (${blob.size} bytes)`);
}

export function buildSheet() {
  const panel = document.getElementById("sheet-panel");
  if (!panel) return;
  panel.replaceChildren();
  panel.append(row("Directions", directionsInput(), ["turntable", "frames"]));
  panel.append(...clipsControl());
  if (severalFrames(state.scene)) {
    panel.append(row("Columns (empty: automatic)", numberInput(["sheet", "columns"], "", { int: true, step: 1 }), ["sheet", "columns"]));
    panel.append(row("Padding (px)", numberInput(["sheet", "padding"], 0, { int: true, step: 1 }), ["sheet", "padding"]));
    const trim = el("input", { type: "checkbox", checked: !!getAt(state.scene, ["sheet", "trim"]), "data-loc": "sheet.trim",
      on: { change: (e) => setField(["sheet", "trim"], e.target.checked || undefined) } });
    panel.append(row("Trim cells", trim, ["sheet", "trim"]));
    panel.append(row("Pivot", pivotInput(), ["sheet", "pivot"]));
  }
  panel.append(...pixelArt());
  const several = severalFrames(state.scene);
  panel.append(el("div", { class: "row downloads" },
    button("Download zip (images, sheet, engine files)", () => download("application/zip", "render.zip"), { id: "download-zip" }),
    button("Download animated PNG", () => download("image/apng", "frames.png"), { id: "download-apng", disabled: !several })));
  // the look as the engine's own material: three.js, Godot 4, Godot 3 (POST /v1/export)
  panel.append(el("div", { class: "row downloads" }, el("span", { class: "hint", text: "Export to engine:" }),
    ...[["threejs", "three.js"], ["godot4", "Godot 4"], ["godot3", "Godot 3"]].map(([target, label]) =>
      button(label, () => download("application/zip", `toonlit-${target}.zip`, `/v1/export?target=${target}`),
        { id: `export-${target}`, title: `the look as a ${label} material: shader, ramps, README.txt` }))));
  panel.append(el("span", { class: "error", "data-error-for": "sheet" }));
  panel.append(el("span", { class: "error", "data-error-for": "pixel_art" }));
}
