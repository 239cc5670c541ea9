// Image size, accuracy and rate; anti-aliasing, outline and the turntable.

import { deleteAt, getAt, locKey, setAt, severalFrames, state } from "./state.js";
import { button, changed, colourInput, el, numberInput, row, selectInput } from "./dom.js";
import { playTurntable } from "./preview.js";

export function buildImage() {
  const panel = document.getElementById("image-panel");
  panel.replaceChildren();
  panel.append(row("Width", numberInput(["image", "width"], 512, { int: true, step: 1 }), ["image", "width"]));
  panel.append(row("Height", numberInput(["image", "height"], 512, { int: true, step: 1 }), ["image", "height"]));
  panel.append(colourInput(["image", "background"], [0, 0, 0, 0], "Background"));
  panel.append(row("Cull", selectInput(["image", "cull"], ["none", "back", "front", "material"], "none"), ["image", "cull"]));
  panel.append(row("Accuracy", selectInput(["accuracy"], ["hardware", "reference", "fast"], "hardware"), ["accuracy"]));
  // a look lights per pixel unless it says otherwise (look.rate)
  const rate = state.scene.look ? ["look", "rate"] : ["lighting_rate"];
  panel.append(row("Lighting rate", selectInput(rate, ["pixel", "vertex"], state.scene.look ? "pixel" : "vertex"), rate));
  panel.append(el("span", { class: "error", "data-error-for": "image" }));
}

const OUTLINE_DEFAULT = { color: [0, 0, 0, 255], width: 2.0, method: "hull" };

/** image.samples as a number (1 is today's image: the field is left out). */
function samplesInput() {
  const v = getAt(state.scene, ["image", "samples"]) ?? 1;
  return el("select", { "data-loc": locKey(["image", "samples"]), on: { change: (e) => {
    const n = parseInt(e.target.value, 10);
    if (n === 1) deleteAt(state.scene, ["image", "samples"]); else setAt(state.scene, ["image", "samples"], n);
    changed();
  } } }, ...[1, 2, 4, 8].map((n) => el("option", { value: String(n), text: String(n), selected: n === v })));
}

/** Samples and the outline: shown in the Look panel, with or without a look. */
export function finishControls() {
  const out = [row("Samples (anti-aliasing)", samplesInput(), ["image", "samples"])];
  const on = !!state.scene.outline;
  const toggle = el("input", { type: "checkbox", checked: on, "data-loc": "outline", on: { change: (e) => {
    if (e.target.checked) state.scene.outline = JSON.parse(JSON.stringify(OUTLINE_DEFAULT)); else delete state.scene.outline;
    changed(true);
  } } });
  out.push(row("Outline", toggle, ["outline"]));
  if (on) {
    out.push(colourInput(["outline", "color"], OUTLINE_DEFAULT.color, "Outline"));
    out.push(row("Outline width (px)", numberInput(["outline", "width"], 2.0, { step: 0.5 }), ["outline", "width"]));
    // a look's and a sheet's outline is the lines method unless it names one
    const fallback = state.scene.look || severalFrames(state.scene) ? "lines" : "hull";
    out.push(row("Outline method", selectInput(["outline", "method"], ["lines", "hull", "screen", "silhouette"], fallback), ["outline", "method"]));
    // empty: the silhouette only (the field is left out)
    out.push(row("Crease angle (°, empty: silhouette only)", numberInput(["outline", "crease_angle"], ""), ["outline", "crease_angle"]));
  }
  return out;
}

export function buildFinish() {
  const panel = document.getElementById("finish-panel");
  panel.replaceChildren();
  const frames = el("input", { type: "number", min: 2, max: 64, step: 1, value: state.turntable.frames,
    on: { input: (e) => { state.turntable.frames = parseInt(e.target.value || "8", 10); } } });
  const elevation = el("input", { type: "number", min: -89, max: 89, step: "any", value: state.turntable.elevation,
    on: { input: (e) => { state.turntable.elevation = parseFloat(e.target.value || "0"); } } });
  panel.append(row("Turntable frames", frames, ["turntable", "frames"]));
  panel.append(row("Turntable elevation (°)", elevation, ["turntable", "elevation"]));
  panel.append(button("Play turntable", playTurntable, { id: "play-turntable" }));
  panel.append(el("p", { class: "hint", text: "A scene with several frames (views, a turntable, animation times) shows its sheet and plays its frames in place of the image." }));
}
