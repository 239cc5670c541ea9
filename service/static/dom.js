// Elements and the controls that write a scene field by path; a change schedules a render
// (hooks: set by app.js, so that this module needs none of the panels).

import { getAt, locKey, state } from "./state.js";
import { commit, dispatch } from "./store.js";

/** What a change calls: set by app.js (rebuild the controls, schedule a render). */
export const hooks = { rebuild: () => {}, schedule: () => {}, advanced: () => {} };

let uid = 0;

export const nextId = () => `f${++uid}`;

export function el(tag, attrs = {}, ...children) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "on") for (const [ev, fn] of Object.entries(v)) e.addEventListener(ev, fn);
    else if (k === "text") e.textContent = v;
    // through the CSSOM: the page's Content-Security-Policy refuses style attributes
    else if (k === "style") Object.assign(e.style, v);
    else if (v !== undefined && v !== null && v !== false) e.setAttribute(k, v === true ? "" : v);
  }
  for (const c of children) if (c !== null && c !== undefined) e.append(c);
  return e;
}

/** A labelled row: the label names the control, the error span shows what the API says of it. */
export function row(label, control, path) {
  const id = control.id || nextId();
  control.id = id;
  return el("div", { class: "row" },
    el("label", { for: id, text: label }), control,
    el("span", { class: "error", "data-error-for": locKey(path), role: "note" }));
}

/** After a panel edited the scene in place: commit it (store.js; `key`: edits of one control
 * in a row are one step of the history), then rebuild the controls and render. */
export function changed(rebuild = false, key = null) {
  commit(key);
  if (rebuild) hooks.rebuild();
  hooks.schedule();
}

/** Set (or, with undefined, delete) the field at `path`: one action. */
export function setField(path, value, rebuild = false) {
  dispatch(value === undefined ? { type: "delete", path } : { type: "set", path, value }, locKey(path));
  if (rebuild) hooks.rebuild();
  hooks.schedule();
}

export function numberInput(path, fallback, opts = {}) {
  const v = getAt(state.scene, path);
  return el("input", {
    type: "number", step: opts.step ?? "any", value: v ?? fallback, "data-loc": locKey(path),
    on: { input: (e) => {
      const x = e.target.value === "" ? undefined : (opts.int ? parseInt(e.target.value, 10) : parseFloat(e.target.value));
      setField(path, x === undefined || Number.isNaN(x) ? undefined : x, opts.rebuild);
    } },
  });
}

export function selectInput(path, options, fallback, rebuild = false) {
  const v = getAt(state.scene, path) ?? fallback;
  const s = el("select", { "data-loc": locKey(path), on: { change: (e) => setField(path, e.target.value, rebuild) } },
    ...options.map((o) => el("option", { value: o, text: o, selected: o === v })));
  return s;
}

export function checkbox(path, fallback, rebuild = false) {
  const v = getAt(state.scene, path) ?? fallback;
  return el("input", { type: "checkbox", checked: !!v, "data-loc": locKey(path),
    on: { change: (e) => setField(path, e.target.checked, rebuild) } });
}

const hex2 = (n) => Math.max(0, Math.min(255, n | 0)).toString(16).padStart(2, "0");

export const toHex = (c) => `#${hex2(c[0])}${hex2(c[1])}${hex2(c[2])}`;

export const fromHex = (h) => [1, 3, 5].map((i) => parseInt(h.slice(i, i + 2), 16));

/** An RGBA8 colour: a colour picker for RGB and a number for A. */
export function colourInput(path, fallback, label) {
  const c = getAt(state.scene, path) ?? fallback;
  const pick = el("input", { type: "color", value: toHex(c), "data-loc": locKey(path), "aria-label": `${label} colour`,
    on: { input: (e) => { const cur = getAt(state.scene, path) ?? [...fallback]; setField(path, [...fromHex(e.target.value), cur[3]]); } } });
  const alpha = el("input", { type: "number", min: 0, max: 255, step: 1, value: c[3], class: "alpha", "aria-label": `${label} alpha`,
    on: { input: (e) => { const cur = getAt(state.scene, path) ?? [...fallback]; setField(path, [cur[0], cur[1], cur[2], parseInt(e.target.value || "0", 10)]); } } });
  const wrap = el("span", { class: "colour" }, pick, alpha);
  wrap.id = pick.id = nextId();
  return row(label, wrap, path);
}

export function vec3Input(path, fallback, label) {
  const v = getAt(state.scene, path) ?? fallback;
  const inputs = [0, 1, 2].map((i) => el("input", { type: "number", step: "any", value: v[i], "aria-label": `${label} ${"xyz"[i]}`, "data-loc": locKey([...path, i]),
    on: { input: (e) => { const cur = [...(getAt(state.scene, path) ?? fallback)]; cur[i] = parseFloat(e.target.value || "0"); setField(path, cur); } } }));
  const group = el("span", { class: "vec3" }, ...inputs);
  group.id = inputs[0].id = nextId();
  return row(label, group, path);
}

export function button(text, onClick, attrs = {}) {
  return el("button", { type: "button", text, ...attrs, on: { click: onClick } });
}
