// The Look panel: an artist's controls over `look` (schemas/looks.py) — the bands as stops on a
// gradient bar, the light dragged on a sphere, the shadow colour, ambient, outline and samples.
// The GX panels below show what the look expands to (the last answer's `scene`), read-only,
// until "Edit as GX registers" makes that expansion the scene.

import { state } from "./state.js";
import { dispatch } from "./store.js";
import { button, changed, checkbox, colourInput, el, fromHex, nextId, numberInput, row, selectInput, toHex } from "./dom.js";
import { finishControls } from "./panel-image.js";

const WHITE = [255, 255, 255, 255];

/** The look's defaults as the service expands them (GET /v1/look-defaults, from
 * schemas/looks.py): the shadow colour, the light, the ramp look's colours, the fields a look
 * writes. */
export function lookDefaults() {
  if (!state.lookDefaults) throw new Error("the look defaults are not loaded (GET /v1/look-defaults)");
  return state.lookDefaults;
}

/** The bands the look uses: its own, or the defaults it expands to (schemas/looks.py). */
export function bandsOf(look) {
  if (look.bands) return look.bands;
  const d = lookDefaults();
  if (look.color === "ramp") return { stops: d.demo_colours.map((c, k) => ({ at: k / d.demo_colours.length, color: [...c] })), interpolation: "constant" };
  return { stops: [{ at: 0, color: [...(look.shadow || d.shadow)] }, { at: d.band_edge, color: [...WHITE] }], interpolation: "constant" };
}

/** A constant ramp with soft edges as the linear ramp it stands for (schemas/ramps.py
 * without_soft_edges): each band flat, each soft edge a blend over `soft` centred on its stop,
 * at most half of each band beside it; a hard edge two stops at one point. */
export function plainBands(bands) {
  const constant = (bands.interpolation || "constant") === "constant";
  if (!constant || !bands.stops.some((st) => (st.soft || 0) > 0)) return bands;
  const stops = [...bands.stops].sort((a, b) => a.at - b.at);
  const out = [{ at: stops[0].at, color: stops[0].color }];
  for (let k = 1; k < stops.length; k++) {
    const a = stops[k].at;
    const below = a - stops[k - 1].at;
    const above = (k + 1 < stops.length ? stops[k + 1].at : 1) - a;
    const half = Math.min((stops[k].soft || 0) / 2, below / 2, above / 2);
    out.push({ at: Math.max(a - half, 0), color: stops[k - 1].color });
    out.push({ at: Math.min(a + half, 1), color: stops[k].color });
  }
  return { stops: out, interpolation: "linear" };
}

/** The band colour at s (constant: the last stop at or below s; linear: blended). */
export function bandAt(given, s) {
  const bands = plainBands(given);
  const stops = [...bands.stops].sort((a, b) => a.at - b.at);
  if (s < stops[0].at) return stops[0].color;
  if ((bands.interpolation || "constant") === "constant") return stops.filter((st) => st.at <= s).pop().color;
  for (let k = 0; k + 1 < stops.length; k++) {
    const lo = stops[k], hi = stops[k + 1];
    if (lo.at <= s && s < hi.at) {
      const f = (s - lo.at) / (hi.at - lo.at);
      return lo.color.map((c, i) => Math.floor(c + (hi.color[i] - c) * f + 0.5));
    }
  }
  return stops[stops.length - 1].color;
}

/** Make the look's bands its own (a copy of the defaults) before an edit. */
function ownBands(look) {
  if (!look.bands) look.bands = JSON.parse(JSON.stringify(bandsOf(look)));
  return look.bands;
}

/** The bands listed in the order they lie (stable: a tie keeps which wins). */
function sortBands(look) {
  if (look.bands) look.bands.stops.sort((a, b) => a.at - b.at);
}

/** A colour that reads as its own band beside `c`: halfway to `next`, unless that is too
 * close to tell apart, then `c` lightened or darkened by a third. */
function distinctColour(c, next) {
  const mid = c.map((v, i) => Math.round((v + (next ? next[i] : v)) / 2));
  const diff = Math.max(...[0, 1, 2].map((i) => Math.abs(mid[i] - c[i])));
  if (diff >= 40) return [mid[0], mid[1], mid[2], c[3]];
  const light = (c[0] + c[1] + c[2]) / 3 > 127;
  return [0, 1, 2].map((i) => Math.round(light ? c[i] * 0.66 : c[i] + (255 - c[i]) * 0.34)).concat([c[3]]);
}

/** Turn the scene into a look: the fields the look writes go, and so do the scene's lights
 * (the look's own light, which the sphere moves, lights it). */
export function useLook() {
  const mesh = state.scene.mesh || {};
  setLook(!!(state.meshFile || mesh.glb || mesh.gltf || mesh.model));
  changed(true);
}

/** The scene as the cel look: the fields the look writes and the scene's lights go;
 * `materialCull`: a glTF model, culled as its materials say. */
export function setLook(materialCull, scene = state.scene) {
  for (const f of [...lookDefaults().look_fields, "lights"]) delete scene[f];
  scene.look = { kind: "cel" };
  if (materialCull) scene.image = { ...(scene.image || {}), cull: "material" };
}

/** The look's expansion becomes the scene, for register-level editing. */
function toRegisters() {
  if (!state.expanded) return;
  const scene = JSON.parse(JSON.stringify(state.expanded));
  if (state.meshFile) delete scene.mesh; // the uploaded model stays the page's (state.mesh)
  dispatch({ type: "replace", scene });
  changed(true);
}

function gradientCss(given) {
  const bands = plainBands(given);
  const stops = [...bands.stops].sort((a, b) => a.at - b.at);
  const rgb = (c) => `rgb(${c[0]}, ${c[1]}, ${c[2]})`;
  if ((bands.interpolation || "constant") === "linear") {
    return `linear-gradient(to right, ${stops.map((st) => `${rgb(st.color)} ${(st.at * 100).toFixed(2)}%`).join(", ")})`;
  }
  const parts = [`${rgb(stops[0].color)} 0%`];
  stops.forEach((st, k) => {
    const end = k + 1 < stops.length ? stops[k + 1].at : 1;
    parts.push(`${rgb(st.color)} ${(st.at * 100).toFixed(2)}%`, `${rgb(st.color)} ${(end * 100).toFixed(2)}%`);
  });
  return `linear-gradient(to right, ${parts.join(", ")})`;
}

function bandsEditor(look) {
  sortBands(look);
  const bands = bandsOf(look);
  const box = el("div", { class: "bands", "data-loc": "look.bands" });
  const bar = el("div", { class: "ramp-bar", role: "group", "aria-label": "bands: drag a stop along the brightness" });
  const gradient = el("div", { class: "ramp-gradient", style: { background: gradientCss(bands) } });
  bar.append(gradient);
  const refresh = () => {
    gradient.style.background = gradientCss(look.bands || bands);
    drawSphere();
  };
  bands.stops.forEach((stop, k) => {
    const handle = el("button", { type: "button", class: "stop-handle", "data-stop": k,
      "aria-label": `band stop ${k} at ${stop.at.toFixed(2)}; arrow keys move it`,
      style: { left: `${stop.at * 100}%`, background: toHex(stop.color) } });
    const moveTo = (at) => {
      const own = ownBands(look);
      own.stops[k].at = Math.round(Math.max(0, Math.min(1, at)) * 1000) / 1000;
      handle.style.left = `${own.stops[k].at * 100}%`;
      handle.setAttribute("aria-label", `band stop ${k} at ${own.stops[k].at.toFixed(2)}; arrow keys move it`);
      const num = box.querySelector(`[data-stop-at="${k}"]`);
      if (num) num.value = String(own.stops[k].at);
      refresh();
      changed(false, `look.bands.stops.${k}`);
    };
    handle.addEventListener("pointerdown", (e) => { handle.setPointerCapture(e.pointerId); handle.dataset.dragging = "1"; });
    handle.addEventListener("pointermove", (e) => {
      if (!handle.dataset.dragging) return;
      const r = bar.getBoundingClientRect();
      moveTo((e.clientX - r.left) / r.width);
    });
    handle.addEventListener("pointerup", () => { delete handle.dataset.dragging; });
    handle.addEventListener("keydown", (e) => {
      const step = { ArrowLeft: -0.01, ArrowRight: 0.01 }[e.key];
      if (step) { e.preventDefault(); moveTo((look.bands || bands).stops[k].at + step); }
    });
    bar.append(handle);
  });
  box.append(bar);
  bands.stops.forEach((stop, k) => {
    const colour = el("input", { type: "color", value: toHex(stop.color), "aria-label": `band ${k} colour`,
      on: { input: (e) => { const own = ownBands(look); own.stops[k].color = [...fromHex(e.target.value), own.stops[k].color[3]]; refresh(); changed(); } } });
    const at = el("input", { type: "number", min: 0, max: 1, step: 0.01, value: stop.at, "data-stop-at": k, "aria-label": `band ${k} starts at`,
      on: { change: (e) => { const own = ownBands(look); own.stops[k].at = Math.max(0, Math.min(1, parseFloat(e.target.value || "0"))); changed(true); } } });
    const remove = button("−", () => { const own = ownBands(look); own.stops.splice(k, 1); changed(true); },
      { "aria-label": `remove band ${k}`, disabled: bands.stops.length <= 1, title: "remove this band" });
    const soft = el("input", { type: "number", min: 0, max: 0.5, step: 0.01, value: stop.soft || 0, "data-stop-soft": k,
      "aria-label": `band ${k} edge softness`, disabled: k === 0,
      title: "how soft the edge into this band is: the width of brightness over which it blends from the band below (0: a hard edge)",
      on: { change: (e) => {
        const own = ownBands(look);
        const v = Math.max(0, Math.min(1, parseFloat(e.target.value || "0")));
        if (v > 0) own.stops[k].soft = v; else delete own.stops[k].soft;
        changed(true);
      } } });
    colour.title = "this band's colour (it multiplies the model's own)";
    at.title = "the brightness (0 dark to 1 lit) where this band begins";
    const line = el("span", { class: "stop-line" }, colour, at, soft, remove);
    line.id = nextId();
    box.append(row(`Band ${k} from`, line, ["look", "bands", "stops", k]));
  });
  box.append(button("Add band", () => {
    const own = ownBands(look);
    const sorted = [...own.stops].sort((a, b) => a.at - b.at);
    let best = { gap: -1, at: 0.5 };
    sorted.forEach((st, k) => {
      const end = k + 1 < sorted.length ? sorted[k + 1].at : 1;
      if (end - st.at > best.gap) best = { gap: end - st.at, at: (st.at + end) / 2 };
    });
    // the widest band split in two, the new half in a colour that shows
    const below = [...sorted].reverse().find((st) => st.at <= best.at) || sorted[0];
    const above = sorted.find((st) => st.at > best.at);
    own.stops.push({ at: Math.round(best.at * 1000) / 1000, color: distinctColour(below.color, above && above.color) });
    changed(true);
  }, { id: "add-band", disabled: bands.stops.length >= 16, title: "split the widest band in two" }));
  const interp = el("select", { "data-loc": "look.bands.interpolation", on: { change: (e) => { ownBands(look).interpolation = e.target.value; changed(true); } } },
    ...["constant", "linear"].map((o) => el("option", { value: o, text: o, selected: o === (bands.interpolation || "constant") })));
  box.append(row("Between bands", interp, ["look", "bands", "interpolation"]));
  if (look.bands) box.append(button("Default bands", () => { delete look.bands; changed(true); }));
  box.append(el("span", { class: "error", "data-error-for": "look.bands" }));
  return box;
}

// ---------------------------------------------------------------------------- the light sphere

let sphere = null; // the canvas of the panel now shown

/** The look's light direction as given (a bare vector or {direction, space}). */
function towardLightDirection(look) {
  return Array.isArray(look.light) ? look.light : (look.light && look.light.direction) || lookDefaults().light;
}

const isWorld = (look) => !!look.light && !Array.isArray(look.light) && look.light.space === "world";

/** World -> the camera's frame (rows: right, up, towards the viewer) of the camera the last
 * answer reports, or null. */
function viewRotation() {
  const c = state.lastCamera;
  if (!c || !c.eye || !c.target) return null;
  const sub = (a, b) => a.map((v, i) => v - b[i]);
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
  const unit = (a) => { const n = Math.hypot(...a) || 1; return a.map((v) => v / n); };
  const f = unit(sub(c.target, c.eye));
  const r = unit(cross(f, c.up || [0, 1, 0]));
  return [r, cross(r, f), f.map((v) => -v)];
}

/** The unit vector toward the light (where it comes from) as the current view sees it: a
 * camera-relative light as given, one fixed in the world turned into the camera's frame. */
function towardLight(look) {
  let d = towardLightDirection(look);
  const rot = isWorld(look) ? viewRotation() : null;
  if (rot) d = rot.map((row) => row[0] * d[0] + row[1] * d[1] + row[2] * d[2]);
  const n = Math.hypot(...d) || 1;
  return [-d[0] / n, -d[1] / n, -d[2] / n];
}

/** The sphere lit as the look would light it: each pixel's brightness through the bands. */
function drawSphere() {
  if (!sphere || !state.scene.look) return;
  const look = state.scene.look;
  const g = sphere.getContext("2d");
  const size = sphere.width;
  const r = size / 2 - 3;
  const img = g.createImageData(size, size);
  const p = towardLight(look);
  const bands = bandsOf(look);
  const ambient = (look.ambient || 0) / 255;
  const flat = Array.isArray(look.color) ? look.color : WHITE;
  for (let y = 0; y < size; y++) {
    for (let x = 0; x < size; x++) {
      const nx = (x + 0.5 - size / 2) / r, ny = -(y + 0.5 - size / 2) / r;
      const q = nx * nx + ny * ny;
      if (q > 1) continue;
      const nz = Math.sqrt(1 - q);
      const lit = Math.min(1, ambient + Math.max(0, nx * p[0] + ny * p[1] + nz * p[2]));
      const band = bandAt(bands, Math.floor(lit * 255) / 255);
      const base = look.color === "ramp" ? WHITE : flat;
      const o = (y * size + x) * 4;
      for (let i = 0; i < 3; i++) img.data[o + i] = Math.round((band[i] * base[i]) / 255);
      img.data[o + 3] = 255;
    }
  }
  g.putImageData(img, 0, 0);
  // the dot where the light comes from (hollow when it is behind)
  g.beginPath();
  g.arc(size / 2 + p[0] * r, size / 2 - p[1] * r, 5, 0, 2 * Math.PI);
  g.lineWidth = 2;
  g.strokeStyle = "#222";
  if (p[2] >= 0) { g.fillStyle = "#ffd54a"; g.fill(); }
  g.stroke();
}

/** Where the light comes from, in artist words: azimuth (0 in front, positive to the right) and
 * elevation (positive from above), relative to the camera unless fixed in the world. */
export function lightCaption(look) {
  const p = towardLight(look);
  const az = Math.round((Math.atan2(p[0], p[2]) * 180) / Math.PI);
  const elev = Math.round((Math.asin(Math.max(-1, Math.min(1, p[1]))) * 180) / Math.PI);
  const world = isWorld(look);
  const side = az === 0 ? "in front" : `${Math.abs(az)}° to the ${az < 0 ? "left" : "right"}`;
  const height = elev === 0 ? "level" : `${Math.abs(elev)}° ${elev > 0 ? "above" : "below"}`;
  return `light from ${side}, ${height}${world ? ", fixed in the world" : ", relative to the camera"}${look.light ? "" : " (default)"}`;
}

function lightControl(look) {
  sphere = el("canvas", { width: 112, height: 112, class: "light-sphere", tabindex: "0", "data-loc": "look.light",
    "aria-label": "light direction: drag on the sphere to where the light comes from; arrow keys move it" });
  const setFrom = (x, y) => {
    const q = x * x + y * y;
    const s = q > 1 ? 1 / Math.sqrt(q) : 1;
    const px = x * s, py = y * s, pz = Math.sqrt(Math.max(0, 1 - (px * px + py * py)));
    let d = [-px, -py, -pz];
    const rot = isWorld(look) ? viewRotation() : null;
    if (rot) d = [0, 1, 2].map((i) => rot[0][i] * d[0] + rot[1][i] * d[1] + rot[2][i] * d[2]);
    d = d.map((v) => Math.round(v * 1000) / 1000 || 0);
    look.light = isWorld(look) ? { ...look.light, direction: d } : d;
    drawSphere();
    caption.textContent = lightCaption(look);
    changed(false, "look.light");
  };
  const fromEvent = (e) => {
    const b = sphere.getBoundingClientRect();
    const r = b.width / 2 - 3;
    setFrom((e.clientX - b.left - b.width / 2) / r, -(e.clientY - b.top - b.height / 2) / r);
  };
  sphere.addEventListener("pointerdown", (e) => { sphere.setPointerCapture(e.pointerId); sphere.dataset.dragging = "1"; fromEvent(e); });
  sphere.addEventListener("pointermove", (e) => { if (sphere.dataset.dragging) fromEvent(e); });
  sphere.addEventListener("pointerup", () => { delete sphere.dataset.dragging; });
  sphere.addEventListener("keydown", (e) => {
    const step = { ArrowLeft: [-0.1, 0], ArrowRight: [0.1, 0], ArrowUp: [0, 0.1], ArrowDown: [0, -0.1] }[e.key];
    if (!step) return;
    e.preventDefault();
    const p = towardLight(look);
    setFrom(p[0] + step[0], p[1] + step[1]);
  });
  const caption = el("span", { class: "hint", "data-light-caption": "1", text: lightCaption(look) });
  const fixed = el("label", { class: "check", title: "on: the light stays put in the world as the camera turns; off: it turns with the camera, so every view is lit alike" },
    el("input", { type: "checkbox", id: "light-world", checked: isWorld(look), on: { change: (e) => {
      const d = towardLightDirection(look);
      // the same light in the view now, given in the other space
      const rot = viewRotation();
      let turned = d;
      if (rot && e.target.checked) turned = [0, 1, 2].map((i) => rot[0][i] * d[0] + rot[1][i] * d[1] + rot[2][i] * d[2]);
      if (rot && !e.target.checked) turned = rot.map((row) => row[0] * d[0] + row[1] * d[1] + row[2] * d[2]);
      turned = turned.map((v) => Math.round(v * 1000) / 1000 || 0);
      look.light = e.target.checked ? { direction: turned, space: "world" } : turned;
      changed(true);
    } } }), " fixed in the world");
  const wrap = el("span", { class: "light-control" }, sphere, caption, fixed);
  wrap.id = sphere.id = nextId();
  return wrap;
}

/** A slider that lightens the shadow band: the shadow colour mixed towards white by its value,
 * from the colour it had when the slider was first moved (kept until the colour is set another
 * way). It writes the shadow colour itself, so the scene stays an ordinary look. */
function shadowLightness(look, path) {
  const get = () => (path.length === 2 ? look.shadow : look.bands.stops[0].color) || lookDefaults().shadow;
  const base = state.shadowBase && JSON.stringify(state.shadowBase.now) === JSON.stringify(get()) ? state.shadowBase : null;
  const slider = el("input", { type: "range", min: 0, max: 100, step: 1, value: base ? base.t : 0, "aria-label": "lighten the shadow, percent",
    title: "lightens the shadow band towards white (0: the shadow colour as chosen)",
    on: { input: (e) => {
      if (!state.shadowBase || JSON.stringify(state.shadowBase.now) !== JSON.stringify(get())) state.shadowBase = { from: [...get()], t: 0 };
      const t = parseInt(e.target.value, 10) / 100;
      const from = state.shadowBase.from;
      const colour = [0, 1, 2].map((i) => Math.round(from[i] + (255 - from[i]) * t)).concat([from[3]]);
      if (path.length === 2) look.shadow = colour; else look.bands.stops[0].color = colour;
      state.shadowBase = { from, t: parseInt(e.target.value, 10), now: colour };
      drawSphere();
      changed(false, "look.shadow.lightness");
    } } });
  slider.id = nextId();
  return slider;
}

// ---------------------------------------------------------------------------- look presets

// looks to start from; any of them (and the user's own) applies to any model
export const BUILTIN_LOOKS = {
  "cel, two bands": { kind: "cel" },
  "cel, three warm bands": { kind: "cel", bands: { stops: [
    { at: 0, color: [120, 80, 110, 255] }, { at: 0.35, color: [220, 170, 160, 255], soft: 0.05 }, { at: 0.7, color: [255, 250, 240, 255] }] } },
  "soft shadow": { kind: "cel", bands: { stops: [{ at: 0, color: [150, 140, 200, 255] }, { at: 0.5, color: [255, 255, 255, 255], soft: 0.3 }] } },
  "glossy: highlight and rim": { kind: "cel", light: [0.6, -0.7, -0.9], highlight: { size: 0.2 }, rim: { width: 0.35, color: [120, 140, 200, 255] } },
  "long shadows": { kind: "cel", light: [0.9, -0.35, -0.4], shadows: true },
};
const USER_LOOKS = "toonlit-looks";

/** The user's own looks, saved by name in this browser. */
export function userLooks() {
  try { return JSON.parse(localStorage.getItem(USER_LOOKS) || "{}"); } catch { return {}; }
}

function presetControls(look) {
  const own = userLooks();
  const pick = el("select", { id: "look-preset", "aria-label": "look preset", title: "start from a look: the built-in ones and those you saved; it applies to any model",
    on: { change: (e) => {
      const [from, name] = e.target.value.split(":", 2);
      const chosen = from === "builtin" ? BUILTIN_LOOKS[name] : userLooks()[name];
      if (chosen) dispatch({ type: "set", path: ["look"], value: JSON.parse(JSON.stringify(chosen)) });
      changed(true);
    } } },
  el("option", { value: "", text: "(choose a look)" }),
  ...Object.keys(BUILTIN_LOOKS).map((n) => el("option", { value: `builtin:${n}`, text: n })),
  ...Object.keys(own).map((n) => el("option", { value: `user:${n}`, text: `${n} (yours)` })));
  const save = button("Save look as…", () => {
    const name = window.prompt("Name this look:");
    if (!name) return;
    localStorage.setItem(USER_LOOKS, JSON.stringify({ ...userLooks(), [name]: JSON.parse(JSON.stringify(look)) }));
    changed(true);
  }, { id: "save-look", title: "keep this look by name, to apply it to any model later" });
  const line = el("span", { class: "stop-line" }, pick, save);
  line.id = nextId();
  return row("Look presets", line, ["look"]);
}

// ---------------------------------------------------------------------------- the panel

export function buildLook() {
  const panel = document.getElementById("look-panel");
  panel.replaceChildren();
  sphere = null;
  const look = state.scene.look;
  if (!look) {
    panel.append(el("p", { class: "hint", text: "This scene sets its GX registers itself (Advanced, below). A look draws a model in its own colours with banded light, no register named." }));
    panel.append(button("Use a cel look", useLook, { id: "use-look" }));
    panel.append(...finishControls());
    return;
  }
  panel.append(presetControls(look));
  const mode = Array.isArray(look.color) ? "flat" : look.color || "material";
  const source = el("select", { "data-loc": "look.color", on: { change: (e) => {
    if (e.target.value === "flat") look.color = [200, 120, 90, 255];
    else if (e.target.value === "material") delete look.color;
    else look.color = e.target.value;
    changed(true);
  } } }, ...[["material", "the model's own materials"], ["flat", "one flat colour"], ["ramp", "the bands' colours"]]
    .map(([v, t]) => el("option", { value: v, text: t, selected: v === mode })));
  source.title = "where the model's colour comes from: its own materials and textures, one flat colour, or the bands' colours";
  panel.append(row("Colour from", source, ["look", "color"]));
  if (mode === "flat") panel.append(colourInput(["look", "color"], [200, 120, 90, 255], "Flat colour"));
  panel.append(bandsEditor(look));
  // the shadow colour: the look's `shadow`, or the darkest band's once the bands are the look's
  if (mode !== "ramp") {
    const path = look.bands ? ["look", "bands", "stops", 0, "color"] : ["look", "shadow"];
    panel.append(colourInput(path, lookDefaults().shadow, "Shadow colour"));
    panel.append(row("Lighten the shadow (%)", shadowLightness(look, path), path));
  }
  panel.append(row("Light", lightControl(look), ["look", "light"]));
  if (state.scene.lights && !look.light) panel.append(el("p", { class: "hint", text: "Lit by the scene's own lights; drag the sphere to use one light instead." }));
  const ambient = numberInput(["look", "ambient"], 0, { int: true, step: 1 });
  ambient.title = "light that reaches everywhere (0-255): every point gets this much brighter before the bands are chosen, so the shadow band shrinks towards the dark side";
  panel.append(row("Ambient (0-255)", ambient, ["look", "ambient"]));
  const filter = selectInput(["look", "filter"], ["nearest", "linear"], "nearest");
  filter.title = "nearest: hard band edges; linear: each edge blended over one texel (barely visible; soften an edge with its softness instead)";
  panel.append(row("Band edges", filter, ["look", "filter"]));
  const shadows = checkbox(["look", "shadows"], false);
  shadows.title = "the light's own shadows: what it does not reach (under a chin, a brim, an arm) falls in the shadow band";
  panel.append(row("Cast shadows", shadows, ["look", "shadows"]));
  panel.append(...finishControls());
  panel.append(button("Edit as GX registers", toRegisters, { id: "look-to-registers", disabled: !state.expanded }));
  panel.append(el("span", { class: "error", "data-error-for": "look" }));
  drawSphere();
}

