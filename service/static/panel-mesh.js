// The model, view and animation panel: builtins, a .glb or .gltf upload (drawn in its own
// materials through the cel look), view presets, the lens, the model's animations with a time
// scrubber and their frames played in place.

import { BUILTINS, VIEWS, state } from "./state.js";
import { button, changed, el, nextId, numberInput, row, selectInput, vec3Input } from "./dom.js";
import { playFrames } from "./preview.js";
import { openFiles } from "./files.js";
import { dispatch } from "./store.js";

/** What the page reads of a glTF document: its animations and their lengths (an animation
 * sampler's input accessor carries its max, glTF 2.0 section 3.11). */
export function gltfInfo(doc) {
  const accessors = doc.accessors || [];
  const animations = (doc.animations || []).map((a, i) => {
    let duration = 0;
    for (const ch of a.channels || []) {
      const sampler = (a.samplers || [])[ch.sampler];
      const acc = sampler ? accessors[sampler.input] : null;
      if (acc && Array.isArray(acc.max)) duration = Math.max(duration, Number(acc.max[0]) || 0);
    }
    return { name: a.name || `animation ${i}`, duration };
  });
  return { animations };
}

/** The JSON chunk of a .glb (glTF 2.0 section 4.4), or null. */
export function glbJson(buffer) {
  const view = new DataView(buffer);
  if (buffer.byteLength < 20 || view.getUint32(0, true) !== 0x46546c67) return null;
  const length = view.getUint32(12, true);
  if (view.getUint32(16, true) !== 0x4e4f534a || 20 + length > buffer.byteLength) return null;
  try { return JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 20, length))); } catch { return null; }
}

function viewControls(panel) {
  const cam = state.scene.camera || {};
  const placed = !!(cam.eye || cam.target || cam.up);
  const preset = el("select", { "data-loc": "camera.view", on: { change: (e) => {
    const lens = Object.fromEntries(Object.entries(state.scene.camera || {}).filter(([k]) => ["fov_y", "projection", "ortho_height", "near", "far", "pixels_per_unit"].includes(k)));
    state.scene.camera = e.target.value === "(placed)" ? { ...lens, eye: [0, 0, 3] } : { ...lens, view: e.target.value };
    changed(true);
  } } }, ...[...(placed ? ["(placed)"] : []), ...VIEWS].map((v) => el("option", { value: v, text: v === "(placed)" ? "custom" : v.replace("_", "-"), selected: placed ? v === "(placed)" : v === (cam.view || "front") })));
  panel.append(row("View", preset, ["camera", "view"]));
  if (!placed && !(cam.gltf !== undefined)) {
    panel.append(row("Azimuth (°)", numberInput(["camera", "azimuth"], "", { rebuild: false }), ["camera", "azimuth"]));
    panel.append(row("Elevation (°)", numberInput(["camera", "elevation"], ""), ["camera", "elevation"]));
  }
}

function animationControls(panel) {
  const anims = state.model ? state.model.animations : [];
  const anim = state.scene.animation;
  if (!anims.length && !anim) return;
  const names = anims.map((a, i) => `${i}: ${a.name} (${a.duration.toFixed(2)} s)`);
  const pick = el("select", { "data-loc": "animation.index", on: { change: (e) => {
    if (e.target.value === "") delete state.scene.animation;
    else state.scene.animation = { ...(state.scene.animation || {}), index: parseInt(e.target.value, 10), time: state.scene.animation?.time ?? 0 };
    changed(true);
  } } }, el("option", { value: "", text: "(at rest)", selected: !anim }),
  ...names.map((n, i) => el("option", { value: String(i), text: n, selected: !!anim && (anim.index ?? 0) === i })));
  if (anim && (anim.index ?? 0) >= names.length) pick.append(el("option", { value: String(anim.index ?? 0), text: `${anim.index ?? 0}`, selected: true }));
  panel.append(row("Animation", pick, ["animation", "index"]));
  if (!anim) return;
  const duration = anims[anim.index ?? 0]?.duration || 1;
  if (anim.times === undefined && anim.frames === undefined) {
    const t = anim.time ?? 0;
    const out = el("output", { text: `${t.toFixed(2)} s` });
    const scrub = el("input", { type: "range", min: 0, max: duration, step: duration / 100, value: t, "data-loc": "animation.time", "aria-label": "animation time (s)",
      on: { input: (e) => { state.scene.animation.time = parseFloat(e.target.value); out.textContent = `${state.scene.animation.time.toFixed(2)} s`; changed(); } } });
    const wrap = el("span", { class: "scrub" }, scrub, out);
    wrap.id = scrub.id = nextId();
    panel.append(row("Time", wrap, ["animation", "time"]));
  }
  panel.append(row("In place", el("input", { type: "checkbox", checked: !!anim.in_place, "data-loc": "animation.in_place",
    on: { change: (e) => { if (e.target.checked) anim.in_place = true; else delete anim.in_place; changed(); } } }), ["animation", "in_place"]));
  panel.append(button("Play animation", () => playAnimation(8), { id: "play-animation" }));
}

/** One request of the clip's frames (8 samples over it, the loop's end left out), played in
 * place; the scene itself is left as it is. */
function playAnimation(frames) {
  const scene = JSON.parse(JSON.stringify(state.scene));
  const { time, ...rest } = scene.animation || {};
  scene.animation = { ...rest, frames };
  delete scene.views;
  delete scene.turntable;
  return playFrames(scene, "animation");
}

export function buildMesh() {
  const panel = document.getElementById("mesh-panel");
  panel.replaceChildren();
  const mesh = state.scene.mesh || {};
  const kind = state.meshFile ? `uploaded ${state.meshFile.name}` : mesh.builtin ? mesh.builtin : mesh.glb ? "uploaded .glb" : mesh.gltf ? "glTF JSON" : mesh.arrays ? "arrays" : "sphere";
  const options = [...BUILTINS];
  if (!options.includes(kind)) options.push(kind);
  const sel = el("select", { "data-loc": "mesh", on: { change: (e) => {
    if (BUILTINS.includes(e.target.value)) {
      const builtin = e.target.value;
      dispatch({ type: "model", mesh: null, fn: (scene) => { scene.mesh = { builtin, detail: 3 }; } });
    }
    changed(true);
  } } }, ...options.map((o) => el("option", { value: o, text: o, selected: o === kind })));
  panel.append(row("Mesh", sel, ["mesh"]));
  if (mesh.builtin && !state.meshFile) panel.append(row("Detail", numberInput(["mesh", "detail"], 3, { int: true, step: 1 }), ["mesh", "detail"]));
  // a .glb, a .gltf with its .bin and images (pick them together), a zip, or a scene file
  const file = el("input", { type: "file", multiple: true, id: "open-file",
    accept: ".glb,.gltf,.bin,.zip,.json,.png,.jpg,.jpeg,.webp,.ktx2,model/gltf-binary,model/gltf+json,application/zip",
    title: "a .glb, a .gltf with its files (pick them together), a zip of them, or a scene file; or drop them on the page",
    on: { change: (e) => { openFiles(e.target.files); e.target.value = ""; } } });
  panel.append(row("Open a model or scene", file, ["mesh", "glb"]));
  const cam = state.scene.camera || {};
  panel.append(row("Projection", selectInput(["camera", "projection"], ["perspective", "orthographic"], cam.projection || "perspective"), ["camera", "projection"]));
  panel.append(row("Field of view (°)", numberInput(["camera", "fov_y"], 45), ["camera", "fov_y"]));
  panel.append(row("Ortho height", numberInput(["camera", "ortho_height"], 2), ["camera", "ortho_height"]));
  if (cam.eye) panel.append(vec3Input(["camera", "target"], state.orbit.target, "Camera target"));
  viewControls(panel);
  panel.append(el("p", { class: "hint", text: "Orbit the camera by dragging the image." }));
  panel.append(el("span", { class: "error", "data-error-for": "camera" }));
  animationControls(panel);
  panel.append(el("span", { class: "error", "data-error-for": "animation" }));
}
