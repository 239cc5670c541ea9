// Orbiting the camera by dragging the image, around the framing the service chose.

import { getAt, state } from "./state.js";
import { schedule } from "./preview.js";
import { dispatch } from "./store.js";
import { el } from "./dom.js";

export function orbitFromScene() {
  const cam = state.scene.camera;
  if (!cam || !cam.eye) { state.orbit = { az: 0, el: 0, dist: 3, target: [0, 0, 0] }; return; }
  orbitFrom(cam.eye, cam.target || [0, 0, 0]);
}

export function orbitFrom(eye, target) {
  const t = target || [0, 0, 0];
  const d = [eye[0] - t[0], eye[1] - t[1], eye[2] - t[2]];
  const dist = Math.hypot(...d) || 3;
  state.orbit = { az: Math.atan2(d[0], d[2]), el: Math.asin(Math.max(-1, Math.min(1, d[1] / dist))), dist, target: [...t] };
}

function applyOrbit() {
  const o = state.orbit;
  o.el = Math.max(-1.45, Math.min(1.45, o.el));
  const t = getAt(state.scene, ["camera", "target"]) || o.target;
  const eye = [t[0] + o.dist * Math.cos(o.el) * Math.sin(o.az), t[1] + o.dist * Math.sin(o.el), t[2] + o.dist * Math.cos(o.el) * Math.cos(o.az)];
  const cam = { ...(state.scene.camera || {}) };
  // a placed camera: the automatic camera's direction fields do not apply to it
  for (const k of ["view", "azimuth", "elevation", "gltf"]) delete cam[k];
  const camera = { ...cam, eye: eye.map((x) => Math.round(x * 1e4) / 1e4), target: t, up: [0, 1, 0] };
  dispatch({ type: "set", path: ["camera"], value: camera }, "camera.orbit"); // a drag: one step
  showCustomView();
  schedule();
}

/** The View menu says "custom" once the camera is placed by an orbit. */
function showCustomView() {
  const menu = document.querySelector('[data-loc="camera.view"]');
  if (!menu) return;
  let custom = [...menu.options].find((o) => o.value === "(placed)");
  if (!custom) {
    custom = el("option", { value: "(placed)", text: "custom" });
    menu.prepend(custom);
  }
  menu.value = "(placed)";
}

export function installOrbit() {
  const img = document.getElementById("final");
  let drag = null;
  img.addEventListener("pointerdown", (e) => { drag = { x: e.clientX, y: e.clientY }; img.setPointerCapture(e.pointerId); });
  img.addEventListener("pointermove", (e) => {
    if (!drag) return;
    state.orbit.az -= (e.clientX - drag.x) * 0.01;
    state.orbit.el += (e.clientY - drag.y) * 0.01;
    drag = { x: e.clientX, y: e.clientY };
    applyOrbit();
  });
  img.addEventListener("pointerup", () => { drag = null; });
  img.addEventListener("wheel", (e) => { e.preventDefault(); state.orbit.dist *= e.deltaY > 0 ? 1.1 : 1 / 1.1; applyOrbit(); }, { passive: false });
  img.addEventListener("keydown", (e) => {
    const step = { ArrowLeft: [0.1, 0], ArrowRight: [-0.1, 0], ArrowUp: [0, 0.1], ArrowDown: [0, -0.1] }[e.key];
    if (step) { state.orbit.az += step[0]; state.orbit.el += step[1]; applyOrbit(); e.preventDefault(); }
    if (e.key === "+" || e.key === "=") { state.orbit.dist /= 1.1; applyOrbit(); }
    if (e.key === "-") { state.orbit.dist *= 1.1; applyOrbit(); }
  });
}
