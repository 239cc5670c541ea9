// toonlit preview page: edit a scene document (spec/api.md) and watch the service re-render it.
// Plain JavaScript, no build step. The scene object is the single source of truth: controls
// write into it by path, and every change schedules one debounced render; older requests are
// aborted, and only the newest answer is shown.
"use strict";

const DEBUG_IMAGES = ["color0", "alpha0", "color1", "alpha1", "texcoord0", "texel0"];
const KINDS = ["point", "spot", "directional", "specular"];
const SPOT_FNS = ["off", "flat", "cos", "cos2", "sharp", "ring1", "ring2"];
const DIST_FNS = ["off", "gentle", "medium", "steep"];
const CHANNELS = ["color0", "alpha0", "color1", "alpha1"];
const PRESETS = ["modulate", "replace", "passclr", "decal", "blend"];
const BUILTINS = ["sphere", "torus", "knot", "cube"];
// A stage op's inputs (semantics.md section 8); the *_alpha ones are colour-op only.
const STAGE_INPUTS = ["prev", "texture", "raster", "konst", "one", "half", "zero"];
const COLOUR_ONLY_INPUTS = ["prev_alpha", "texture_alpha", "raster_alpha", "konst_alpha"];
const FROM_PRESET = "(preset)";
const CLASSIC_RAMPS = {
  "2 bands": [[60, 60, 90], [255, 250, 240]],
  "3 bands, warm": [[70, 30, 50], [200, 100, 80], [255, 225, 190]],
  "4 bands, cool": [[20, 30, 60], [60, 90, 160], [140, 180, 240], [235, 245, 255]],
  "4 bands, dusk": [[38, 28, 70], [98, 62, 140], [214, 120, 150], [255, 214, 170]],
  "grey, 8 steps": [0, 1, 2, 3, 4, 5, 6, 7].map((i) => [36 * i + 3, 36 * i + 3, 36 * i + 3]),
};
const DEBOUNCE_MS = 200;
const TURNTABLE_FRAME_MS = 125;
const ANSWERS_KEPT = 16; // answers the page keeps to reuse on a 304

const state = {
  scene: null,
  orbit: { az: 0, el: 0, dist: 3, target: [0, 0, 0] },
  seq: 0,
  controller: null,
  timer: null,
  lastImages: {},
  lastVertices: null,
  // An uploaded .glb travels as its own multipart part, not as base64 in the scene: requests
  // stay a third smaller and "Copy as curl" names the file instead of inlining it.
  meshFile: null, // File
  meshBase64: null, // for "Download scene JSON" only, so that the file stands on its own
  presets: {}, // each stage preset's ops, from GET /v1/stage-presets
  turntable: { frames: 8, elevation: 20, timer: null, frameCount: 0 },
  answers: new Map(), // request -> {etag, answer}: the page's copies, oldest first
  lastCamera: null, // the camera the last answer reports: a framed model is orbited around it
  refused: [], // after a 422: [{path, value}] of the fields the service refused
  droppedNotice: null,
};

// ------------------------------------------------------------------------------- paths

function getAt(obj, path) {
  let o = obj;
  for (const p of path) {
    if (o === undefined || o === null) return undefined;
    o = o[p];
  }
  return o;
}

function setAt(obj, path, value) {
  let o = obj;
  for (let i = 0; i < path.length - 1; i++) {
    const p = path[i];
    if (o[p] === undefined || o[p] === null) o[p] = typeof path[i + 1] === "number" ? [] : {};
    o = o[p];
  }
  o[path[path.length - 1]] = value;
}

function deleteAt(obj, path) {
  const parent = getAt(obj, path.slice(0, -1));
  if (parent !== undefined) delete parent[path[path.length - 1]];
}

const locKey = (path) => (path.length ? path.join(".") : "(document)");

// ---------------------------------------------------------------------------- elements

let uid = 0;
const nextId = () => `f${++uid}`;

function el(tag, attrs = {}, ...children) {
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
function row(label, control, path) {
  const id = control.id || nextId();
  control.id = id;
  return el("div", { class: "row" },
    el("label", { for: id, text: label }), control,
    el("span", { class: "error", "data-error-for": locKey(path), role: "note" }));
}

function changed(rebuild = false) {
  if (rebuild) buildControls();
  schedule();
}

function numberInput(path, fallback, opts = {}) {
  const v = getAt(state.scene, path);
  return el("input", {
    type: "number", step: opts.step ?? "any", value: v ?? fallback, "data-loc": locKey(path),
    on: { input: (e) => {
      const x = e.target.value === "" ? undefined : (opts.int ? parseInt(e.target.value, 10) : parseFloat(e.target.value));
      if (x === undefined || Number.isNaN(x)) deleteAt(state.scene, path); else setAt(state.scene, path, x);
      changed(opts.rebuild);
    } },
  });
}

function selectInput(path, options, fallback, rebuild = false) {
  const v = getAt(state.scene, path) ?? fallback;
  const s = el("select", { "data-loc": locKey(path), on: { change: (e) => { setAt(state.scene, path, e.target.value); changed(rebuild); } } },
    ...options.map((o) => el("option", { value: o, text: o, selected: o === v })));
  return s;
}

function checkbox(path, fallback, rebuild = false) {
  const v = getAt(state.scene, path) ?? fallback;
  return el("input", { type: "checkbox", checked: !!v, "data-loc": locKey(path),
    on: { change: (e) => { setAt(state.scene, path, e.target.checked); changed(rebuild); } } });
}

const hex2 = (n) => Math.max(0, Math.min(255, n | 0)).toString(16).padStart(2, "0");
const toHex = (c) => `#${hex2(c[0])}${hex2(c[1])}${hex2(c[2])}`;
const fromHex = (h) => [1, 3, 5].map((i) => parseInt(h.slice(i, i + 2), 16));

/** An RGBA8 colour: a colour picker for RGB and a number for A. */
function colourInput(path, fallback, label) {
  const c = getAt(state.scene, path) ?? fallback;
  const pick = el("input", { type: "color", value: toHex(c), "data-loc": locKey(path), "aria-label": `${label} colour`,
    on: { input: (e) => { const cur = getAt(state.scene, path) ?? [...fallback]; setAt(state.scene, path, [...fromHex(e.target.value), cur[3]]); changed(); } } });
  const alpha = el("input", { type: "number", min: 0, max: 255, step: 1, value: c[3], class: "alpha", "aria-label": `${label} alpha`,
    on: { input: (e) => { const cur = getAt(state.scene, path) ?? [...fallback]; setAt(state.scene, path, [cur[0], cur[1], cur[2], parseInt(e.target.value || "0", 10)]); changed(); } } });
  const wrap = el("span", { class: "colour" }, pick, alpha);
  wrap.id = pick.id = nextId();
  return row(label, wrap, path);
}

function vec3Input(path, fallback, label) {
  const v = getAt(state.scene, path) ?? fallback;
  const inputs = [0, 1, 2].map((i) => el("input", { type: "number", step: "any", value: v[i], "aria-label": `${label} ${"xyz"[i]}`, "data-loc": locKey([...path, i]),
    on: { input: (e) => { const cur = [...(getAt(state.scene, path) ?? fallback)]; cur[i] = parseFloat(e.target.value || "0"); setAt(state.scene, path, cur); changed(); } } }));
  const group = el("span", { class: "vec3" }, ...inputs);
  group.id = inputs[0].id = nextId();
  return row(label, group, path);
}

function button(text, onClick, attrs = {}) {
  return el("button", { type: "button", text, ...attrs, on: { click: onClick } });
}

// ---------------------------------------------------------------------------- panels

function buildMesh() {
  const panel = document.getElementById("mesh-panel");
  panel.replaceChildren();
  const mesh = state.scene.mesh || {};
  const kind = state.meshFile ? `uploaded ${state.meshFile.name}` : mesh.builtin ? mesh.builtin : mesh.glb ? "uploaded .glb" : mesh.gltf ? "glTF JSON" : mesh.arrays ? "arrays" : "sphere";
  const options = [...BUILTINS];
  if (!options.includes(kind)) options.push(kind);
  const sel = el("select", { "data-loc": "mesh", on: { change: (e) => {
    if (BUILTINS.includes(e.target.value)) {
      state.scene.mesh = { builtin: e.target.value, detail: 3 };
      state.meshFile = state.meshBase64 = null;
    }
    changed(true);
  } } }, ...options.map((o) => el("option", { value: o, text: o, selected: o === kind })));
  panel.append(row("Mesh", sel, ["mesh"]));
  if (mesh.builtin && !state.meshFile) panel.append(row("Detail", numberInput(["mesh", "detail"], 3, { int: true, step: 1 }), ["mesh", "detail"]));
  const file = el("input", { type: "file", accept: ".glb,.gltf,model/gltf-binary,model/gltf+json", on: { change: uploadGlb } });
  panel.append(row("Upload .glb or .gltf", file, ["mesh", "glb"]));
  const cam = state.scene.camera || {};
  panel.append(row("Projection", selectInput(["camera", "projection"], ["perspective", "orthographic"], cam.projection || "perspective"), ["camera", "projection"]));
  panel.append(row("Field of view (°)", numberInput(["camera", "fov_y"], 45), ["camera", "fov_y"]));
  panel.append(row("Ortho height", numberInput(["camera", "ortho_height"], 2), ["camera", "ortho_height"]));
  panel.append(vec3Input(["camera", "target"], state.orbit.target, "Camera target"));
  panel.append(el("p", { class: "hint", text: "Orbit the camera by dragging the image." }));
  panel.append(el("span", { class: "error", "data-error-for": "camera" }));
}

function uploadGlb(e) {
  const f = e.target.files[0];
  if (!f) return;
  if (f.name.toLowerCase().endsWith(".gltf")) {
    // glTF JSON (its buffers and images as data: URIs) travels inside the scene
    f.text().then((text) => {
      let gltf;
      try { gltf = JSON.parse(text); } catch (err) { setStatus(`${f.name} is not JSON: ${err.message}`); return; }
      state.meshFile = state.meshBase64 = null;
      state.scene.mesh = { gltf };
      delete state.scene.camera;
      setStatus(`loaded ${f.name} (${f.size} bytes)`);
      changed(true);
    });
    return;
  }
  const reader = new FileReader();
  reader.onload = () => {
    state.meshFile = f;
    state.meshBase64 = reader.result.split(",", 2)[1];
    delete state.scene.mesh; // the multipart mesh part carries it
    delete state.scene.camera; // let the service frame the new model
    setStatus(`loaded ${f.name} (${f.size} bytes)`);
    changed(true);
  };
  reader.readAsDataURL(f);
}

function defaultLight() {
  return { kind: "point", color: [255, 255, 255, 255], position: [1.5, 1.5, 2] };
}

function buildLights() {
  const panel = document.getElementById("lights-panel");
  panel.replaceChildren();
  if (!state.scene.lights) state.scene.lights = [{ kind: "directional", direction: [-1, -1, -1] }];
  const lights = state.scene.lights;
  lights.forEach((light, i) => {
    const p = ["lights", i];
    const fs = el("fieldset", { class: "light" }, el("legend", { text: `Light ${i}` }));
    fs.append(row("Kind", selectInput([...p, "kind"], KINDS, "point", true), [...p, "kind"]));
    fs.append(row("Space", selectInput([...p, "space"], ["world", "view"], "world"), [...p, "space"]));
    fs.append(colourInput([...p, "color"], [255, 255, 255, 255], "Colour"));
    const kind = light.kind || "point";
    if (kind === "point" || kind === "spot") {
      if (!light.position) light.position = [1.5, 1.5, 2];
      fs.append(vec3Input([...p, "position"], [1.5, 1.5, 2], "Position"));
    }
    if (kind !== "point") {
      if (!light.direction) light.direction = [-1, -1, -1];
      fs.append(vec3Input([...p, "direction"], [-1, -1, -1], "Direction"));
    }
    if (kind === "spot") {
      fs.append(row("Spot cutoff (°)", numberInput([...p, "spot", "cutoff"], 30), [...p, "spot", "cutoff"]));
      fs.append(row("Spot function", selectInput([...p, "spot", "fn"], SPOT_FNS, "off"), [...p, "spot", "fn"]));
    }
    if (kind === "spot" || kind === "point") {
      fs.append(row("Reference distance", numberInput([...p, "distance", "ref_distance"], 1), [...p, "distance", "ref_distance"]));
      fs.append(row("Reference brightness", numberInput([...p, "distance", "ref_brightness"], 0.5), [...p, "distance", "ref_brightness"]));
      fs.append(row("Distance function", selectInput([...p, "distance", "fn"], DIST_FNS, "off"), [...p, "distance", "fn"]));
    }
    if (kind === "specular") fs.append(row("Shininess", numberInput([...p, "shininess"], 16), [...p, "shininess"]));
    fs.append(el("span", { class: "error", "data-error-for": locKey(p) }));
    fs.append(button(`Remove light ${i}`, () => { removeLight(i); }));
    panel.append(fs);
  });
  panel.append(button("Add light", () => {
    lights.push(defaultLight());
    // the lit channels with a mask take the new light too: otherwise it lights nothing
    const added = lights.length - 1;
    for (const name of CHANNELS) {
      const ch = state.scene.channels?.[name];
      if (ch && ch.lighting && Array.isArray(ch.lights) && !ch.lights.includes(added)) ch.lights.push(added);
    }
    changed(true);
  }, { disabled: lights.length >= 8 }));
  panel.append(rampHint());
  panel.append(el("span", { class: "error", "data-error-for": "lights" }));
}

function removeLight(i) {
  state.scene.lights.splice(i, 1);
  for (const name of CHANNELS) {
    const ch = state.scene.channels?.[name];
    if (ch && Array.isArray(ch.lights)) ch.lights = ch.lights.filter((k) => k !== i).map((k) => (k > i ? k - 1 : k));
  }
  changed(true);
}

function buildChannels() {
  const panel = document.getElementById("channels-panel");
  panel.replaceChildren();
  state.scene.channels = state.scene.channels || {};
  const n = (state.scene.lights || []).length;
  for (const name of CHANNELS) {
    const p = ["channels", name];
    const ch = getAt(state.scene, p) || {};
    const fs = el("fieldset", { class: "channel" }, el("legend", { text: name.toUpperCase() }));
    fs.append(row("Lighting", checkbox([...p, "lighting"], name === "color0", true), [...p, "lighting"]));
    fs.append(row("Material source", selectInput([...p, "material_source"], ["register", "vertex"], "register"), [...p, "material_source"]));
    if ((ch.lighting ?? name === "color0")) {
      fs.append(row("Ambient source", selectInput([...p, "ambient_source"], ["register", "vertex"], "register"), [...p, "ambient_source"]));
      fs.append(row("Diffuse", selectInput([...p, "diffuse"], ["clamp", "signed", "none"], "clamp"), [...p, "diffuse"]));
      fs.append(row("Attenuation", selectInput([...p, "attenuation"], ["spot", "specular", "none"], "spot"), [...p, "attenuation"]));
      const all = !Array.isArray(ch.lights);
      const mask = el("span", { class: "mask" });
      mask.append(el("label", {}, el("input", { type: "checkbox", checked: all, on: { change: (e) => {
        if (e.target.checked) deleteAt(state.scene, [...p, "lights"]); else setAt(state.scene, [...p, "lights"], [...Array(n).keys()]);
        changed(true);
      } } }), " all"));
      for (let i = 0; i < n; i++) {
        const on = all || ch.lights.includes(i);
        mask.append(el("label", {}, el("input", { type: "checkbox", checked: on, disabled: all, "aria-label": `${name} uses light ${i}`, on: { change: (e) => {
          const cur = new Set(getAt(state.scene, [...p, "lights"]) || []);
          if (e.target.checked) cur.add(i); else cur.delete(i);
          setAt(state.scene, [...p, "lights"], [...cur].sort((a, b) => a - b));
          changed();
        } } }), ` ${i}`));
      }
      mask.id = nextId();
      fs.append(row("Lights", mask, [...p, "lights"]));
    }
    panel.append(fs);
  }
}

function buildRegisters() {
  const panel = document.getElementById("registers-panel");
  panel.replaceChildren();
  const defaults = { material0: [255, 255, 255, 255], ambient0: [0, 0, 0, 255], material1: [255, 255, 255, 255], ambient1: [0, 0, 0, 255] };
  for (const [name, d] of Object.entries(defaults)) panel.append(colourInput(["registers", name], d, name));
}

function buildTextures() {
  const panel = document.getElementById("textures-panel");
  panel.replaceChildren();
  state.scene.texgens = state.scene.texgens || [];
  state.scene.textures = state.scene.textures || [];
  state.scene.texgens.forEach((tg, k) => {
    const fs = el("fieldset", {}, el("legend", { text: `Texgen ${k}` }));
    fs.append(row("Source", selectInput(["texgens", k, "source"], ["color0", "color1", "uv0", "uv1"], "color0", true), ["texgens", k, "source"]));
    if ((tg.source || "color0").startsWith("uv")) {
      // the 2x3 matrix applies to uv sources only (semantics.md section 6)
      if (!Array.isArray(tg.matrix)) tg.matrix = [[1, 0, 0], [0, 1, 0]];
      fs.append(vec3Input(["texgens", k, "matrix", 0], [1, 0, 0], "Matrix row s"));
      fs.append(vec3Input(["texgens", k, "matrix", 1], [0, 1, 0], "Matrix row t"));
    }
    fs.append(button(`Remove texgen ${k}`, () => { state.scene.texgens.splice(k, 1); changed(true); }));
    panel.append(fs);
  });
  panel.append(button("Add texgen", () => { state.scene.texgens.push({ source: "color0" }); changed(true); }, { disabled: state.scene.texgens.length >= 8 }));
  panel.append(el("span", { class: "error", "data-error-for": "texgens" }));
  state.scene.textures.forEach((tex, t) => panel.append(textureEditor(tex, t)));
  panel.append(button("Add ramp", () => {
    state.scene.textures.push({ rows: [CLASSIC_RAMPS["3 bands, warm"].map((c) => [...c, 255])] });
    if (!state.scene.texgens.length) state.scene.texgens.push({ source: "color0" });
    changed(true);
  }, { disabled: state.scene.textures.length >= 8 }));
  // a glTF model's own image (its index in the file), sampled through its first uv set
  panel.append(button("Add mesh image", () => {
    state.scene.textures.push({ mesh_image: 0, filter: "linear", wrap: "repeat" });
    if (!state.scene.texgens.some((tg) => tg.source === "uv0")) state.scene.texgens.push({ source: "uv0" });
    changed(true);
  }, { id: "add-mesh-image", disabled: state.scene.textures.length >= 8 || !meshIsGltf() }));
  panel.append(rampHint());
  panel.append(el("span", { class: "error", "data-error-for": "textures" }));
}

function meshIsGltf() {
  const mesh = state.scene.mesh || {};
  return !!(state.meshFile || mesh.glb || mesh.gltf || mesh.file);
}

/** One line on what drives each colour texgen's ramp coordinate (semantics.md section 6:
 * s = R/255 and t = G/255 of the pair's lit COLOR), and which lights reach it. */
function rampHint() {
  const parts = (state.scene.texgens || []).map((tg, k) => {
    const src = tg.source || "color0";
    if (!src.startsWith("color")) return null;
    const channel = src; // COLOR0 or COLOR1
    const ch = (state.scene.channels || {})[channel] || {};
    if (ch.lighting === false) return `texgen ${k}: ${channel.toUpperCase()} is unlit, so its material's red and green alone pick the texel`;
    const lights = Array.isArray(ch.lights) ? ch.lights : (state.scene.lights || []).map((_, i) => i);
    const which = lights.length ? `light${lights.length > 1 ? "s" : ""} ${lights.join(", ")}` : "no light";
    return `texgen ${k}: s is ${channel.toUpperCase()}'s red, t its green, lit by ${which}: a light's red moves the bands, its blue does not`;
  }).filter(Boolean);
  return el("p", { class: "hint ramp-hint", text: parts.length ? parts.join("; ") + "." : "" });
}

function textureEditor(tex, t) {
  const p = ["textures", t];
  const fs = el("fieldset", { class: "texture" }, el("legend", { text: `Texture ${t}` }));
  if (tex.rows) {
    const classic = el("select", { "aria-label": `classic ramps for texture ${t}`, on: { change: (e) => {
      if (!e.target.value) return;
      tex.rows = [CLASSIC_RAMPS[e.target.value].map((c) => [...c, 255])];
      changed(true);
    } } }, el("option", { value: "", text: "start from a classic ramp…" }), ...Object.keys(CLASSIC_RAMPS).map((k) => el("option", { value: k, text: k })));
    classic.id = nextId();
    fs.append(row("Classic ramps", classic, [...p, "classic"]));
    tex.rows.forEach((r, j) => {
      const stops = el("span", { class: "stops" });
      r.forEach((c, i) => {
        stops.append(el("input", { type: "color", value: toHex(c), "aria-label": `texture ${t} row ${j} stop ${i}`, "data-loc": locKey([...p, "rows", j, i]),
          on: { input: (e) => { tex.rows[j][i] = [...fromHex(e.target.value), tex.rows[j][i][3]]; changed(); } } }));
      });
      stops.append(button("+", () => { r.push([...r[r.length - 1]]); changed(true); }, { "aria-label": `add a stop to row ${j}` }));
      stops.append(button("−", () => { if (r.length > 1) { r.pop(); changed(true); } }, { "aria-label": `remove the last stop of row ${j}` }));
      stops.id = nextId();
      fs.append(row(`Row ${j} (t = ${j})`, stops, [...p, "rows", j]));
    });
    fs.append(button("Add row", () => { tex.rows.push(tex.rows[tex.rows.length - 1].map((c) => [...c])); changed(true); }));
    if (tex.rows.length > 1) fs.append(button("Remove last row", () => { tex.rows.pop(); changed(true); }));
  } else if (tex.png !== undefined) {
    fs.append(el("p", { class: "hint", text: "A PNG texture (kept as given)." }));
  } else {
    fs.append(row("Mesh image", numberInput([...p, "mesh_image"], 0, { int: true, step: 1 }), [...p, "mesh_image"]));
  }
  fs.append(row("Filter", selectInput([...p, "filter"], ["nearest", "linear"], "nearest"), [...p, "filter"]));
  fs.append(row("Wrap", selectInput([...p, "wrap"], ["clamp", "repeat", "mirror"], "clamp"), [...p, "wrap"]));
  fs.append(row("Texel rule", selectInput([...p, "texel_rule"], ["seed", "gl"], "seed"), [...p, "texel_rule"]));
  fs.append(el("span", { class: "error", "data-error-for": locKey([...p, "rows"]) }));
  fs.append(el("span", { class: "error", "data-error-for": locKey(p) }));
  fs.append(button(`Remove texture ${t}`, () => { state.scene.textures.splice(t, 1); changed(true); }));
  return fs;
}

function buildStages() {
  const panel = document.getElementById("stages-panel");
  panel.replaceChildren();
  state.scene.stages = state.scene.stages || [];
  state.scene.stages.forEach((st, s) => {
    const p = ["stages", s];
    const fs = el("fieldset", {}, el("legend", { text: `Stage ${s}` }));
    fs.append(row("Preset", selectInput([...p, "preset"], PRESETS, "modulate", true), [...p, "preset"]));
    fs.append(row("Texgen", numberInput([...p, "texgen"], 0, { int: true, step: 1 }), [...p, "texgen"]));
    fs.append(row("Texture", numberInput([...p, "texture"], 0, { int: true, step: 1 }), [...p, "texture"]));
    fs.append(row("Raster", selectInput([...p, "raster"], ["pair0", "pair1", "none"], "pair0"), [...p, "raster"]));
    fs.append(opEditor(p, "color"), opEditor(p, "alpha"));
    fs.append(colourInput([...p, "konst"], [255, 255, 255, 255], "Konst"));
    fs.append(el("span", { class: "error", "data-error-for": locKey(p) }));
    fs.append(button(`Remove stage ${s}`, () => { state.scene.stages.splice(s, 1); changed(true); }));
    panel.append(fs);
  });
  panel.append(el("p", { class: "hint", text: "Each op: out = clamp(scale × (d + (1−c)·a + c·b + bias), 0, 1). A field at (preset) takes the preset's value." }));
  panel.append(button("Add stage", () => { state.scene.stages.push({ preset: "modulate" }); changed(true); }, { disabled: state.scene.stages.length >= 8 }));
  panel.append(el("span", { class: "error", "data-error-for": "stages" }));
}

/** One field of a stage op: "(preset)" leaves it to the preset (an explicit op overrides the
 * preset field by field), and an op with no field left is dropped. */
function opField(path, options, label) {
  const v = getAt(state.scene, path);
  const shown = v === undefined || v === null ? FROM_PRESET : String(v);
  const numeric = typeof options[0] === "number";
  // name the preset's value beside "(preset)": ["stages", s, "color", field]
  const stage = getAt(state.scene, path.slice(0, 2)) || {};
  const given = getAt(state.presets, [stage.preset || "modulate", path[2], path[3]]);
  const fromPreset = given === undefined ? FROM_PRESET : `(preset: ${given})`;
  const sel = el("select", { "data-loc": locKey(path), on: { change: (e) => {
    if (e.target.value === FROM_PRESET) {
      deleteAt(state.scene, path);
      const op = getAt(state.scene, path.slice(0, -1));
      if (op && Object.keys(op).length === 0) deleteAt(state.scene, path.slice(0, -1));
    } else {
      setAt(state.scene, path, numeric ? Number(e.target.value) : e.target.value);
    }
    changed(true);
  } } }, el("option", { value: FROM_PRESET, text: fromPreset, selected: shown === FROM_PRESET }),
  ...options.map((o) => el("option", { value: String(o), text: String(o), selected: String(o) === shown })));
  return row(label, sel, path);
}

function opEditor(p, which) {
  const name = which === "color" ? "Colour" : "Alpha";
  const op = getAt(state.scene, [...p, which]);
  const box = el("details", { class: "op", open: op ? true : undefined },
    el("summary", { text: `${name} op${op ? "" : " (the preset's)"}` }));
  const inputs = which === "color" ? [...STAGE_INPUTS, ...COLOUR_ONLY_INPUTS] : STAGE_INPUTS;
  for (const f of ["a", "b", "c", "d"]) box.append(opField([...p, which, f], inputs, `${name} ${f}`));
  box.append(opField([...p, which, "bias"], [0, 0.5, -0.5], `${name} bias`));
  box.append(opField([...p, which, "scale"], [0.5, 1, 2, 4], `${name} scale`));
  box.append(el("span", { class: "error", "data-error-for": locKey([...p, which]) }));
  return box;
}

function buildImage() {
  const panel = document.getElementById("image-panel");
  panel.replaceChildren();
  panel.append(row("Width", numberInput(["image", "width"], 512, { int: true, step: 1 }), ["image", "width"]));
  panel.append(row("Height", numberInput(["image", "height"], 512, { int: true, step: 1 }), ["image", "height"]));
  panel.append(colourInput(["image", "background"], [0, 0, 0, 0], "Background"));
  panel.append(row("Cull", selectInput(["image", "cull"], ["none", "back", "front"], "none"), ["image", "cull"]));
  panel.append(row("Accuracy", selectInput(["accuracy"], ["hardware", "reference", "fast"], "hardware"), ["accuracy"]));
  panel.append(row("Lighting rate", selectInput(["lighting_rate"], ["vertex", "pixel"], "vertex"), ["lighting_rate"]));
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

function buildFinish() {
  const panel = document.getElementById("finish-panel");
  panel.replaceChildren();
  panel.append(row("Samples (anti-aliasing)", samplesInput(), ["image", "samples"]));
  const on = !!state.scene.outline;
  const toggle = el("input", { type: "checkbox", checked: on, "data-loc": "outline", on: { change: (e) => {
    if (e.target.checked) state.scene.outline = JSON.parse(JSON.stringify(OUTLINE_DEFAULT)); else delete state.scene.outline;
    changed(true);
  } } });
  panel.append(row("Outline", toggle, ["outline"]));
  if (on) {
    panel.append(colourInput(["outline", "color"], OUTLINE_DEFAULT.color, "Outline"));
    panel.append(row("Outline width (px)", numberInput(["outline", "width"], 2.0, { step: 0.5 }), ["outline", "width"]));
    panel.append(row("Outline method", selectInput(["outline", "method"], ["hull", "screen"], "hull"), ["outline", "method"]));
    // empty: the silhouette only (the field is left out)
    panel.append(row("Crease angle (°, empty: silhouette only)", numberInput(["outline", "crease_angle"], ""), ["outline", "crease_angle"]));
  }
  const frames = el("input", { type: "number", min: 2, max: 64, step: 1, value: state.turntable.frames,
    on: { input: (e) => { state.turntable.frames = parseInt(e.target.value || "8", 10); } } });
  const elevation = el("input", { type: "number", min: -89, max: 89, step: "any", value: state.turntable.elevation,
    on: { input: (e) => { state.turntable.elevation = parseFloat(e.target.value || "0"); } } });
  panel.append(row("Turntable frames", frames, ["turntable", "frames"]));
  panel.append(row("Turntable elevation (°)", elevation, ["turntable", "elevation"]));
  panel.append(button("Play turntable", playTurntable, { id: "play-turntable" }));
}

function buildControls() {
  buildMesh();
  buildLights();
  buildChannels();
  buildRegisters();
  buildTextures();
  buildStages();
  buildImage();
  buildFinish();
}

// ---------------------------------------------------------------------------- camera

function orbitFromScene() {
  const cam = state.scene.camera;
  if (!cam || !cam.eye) { state.orbit = { az: 0, el: 0, dist: 3, target: [0, 0, 0] }; return; }
  orbitFrom(cam.eye, cam.target || [0, 0, 0]);
}

function orbitFrom(eye, target) {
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
  state.scene.camera = { ...(state.scene.camera || {}), eye: eye.map((x) => Math.round(x * 1e4) / 1e4), target: t, up: [0, 1, 0] };
  schedule();
}

function installOrbit() {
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

// ---------------------------------------------------------------------------- render

function setStatus(text) { document.getElementById("status").textContent = text; }

function schedule() {
  dropRefused();
  clearTimeout(state.timer);
  state.timer = setTimeout(render, DEBOUNCE_MS);
}

/** After a 422, the user's next edit drops every refused field that still holds the value the
 * service refused (an edit of that field itself keeps the new value), so that one bad pasted
 * field does not fail every later render. */
function dropRefused() {
  const refused = state.refused || [];
  state.refused = [];
  const dropped = [];
  for (const { path, value } of refused) {
    if (path.length && JSON.stringify(getAt(state.scene, path)) === value) {
      deleteAt(state.scene, path);
      dropped.push(path.join("."));
    }
  }
  if (dropped.length) {
    buildControls();
    state.droppedNotice = `Dropped what the service refused: ${dropped.join(", ")}`;
  }
}

function requestScene() {
  const scene = JSON.parse(JSON.stringify(state.scene));
  scene.outputs = { images: ["final", ...DEBUG_IMAGES], vertices: true, vertex_detail: false };
  return scene;
}

/** POST a scene for JSON, with the uploaded model as its own multipart part when there is one.
 * A scene the page has had answered before is sent with that answer's ETag in If-None-Match:
 * a 304 reuses the page's copy (answered.get). */
function postScene(scene, signal) {
  let body = JSON.stringify(scene);
  const memo = answerKey(body);
  const headers = { Accept: "application/json" };
  const known = state.answers.get(memo);
  if (known) headers["If-None-Match"] = known.etag;
  if (state.meshFile) {
    const form = new FormData();
    form.append("scene", body);
    form.append("mesh", new Blob([state.meshFile], { type: "model/gltf-binary" }), state.meshFile.name);
    body = form; // the browser sets the multipart Content-Type with its boundary
  } else {
    headers["Content-Type"] = "application/json";
  }
  return fetch("/v1/render", { method: "POST", headers, body, signal }).then((resp) => {
    resp.memo = memo;
    return resp;
  });
}

function answerKey(body) {
  const f = state.meshFile;
  return f ? `${body}\n${f.name}\n${f.size}\n${f.lastModified}` : body;
}

/** The answer's JSON: the page's copy on a 304, else the body (kept with its ETag, the last
 * ANSWERS_KEPT answers). origin says where it came from: null (rendered), "service-cache", or
 * "page-copy". */
async function readAnswer(resp) {
  if (resp.status === 304) {
    const known = state.answers.get(resp.memo);
    return { answer: known.answer, ok: true, status: 200, origin: "page-copy" };
  }
  const answer = await resp.json();
  const etag = resp.headers.get("ETag");
  if (resp.ok && etag) {
    state.answers.delete(resp.memo);
    state.answers.set(resp.memo, { etag, answer });
    while (state.answers.size > ANSWERS_KEPT) state.answers.delete(state.answers.keys().next().value);
  }
  const hit = (resp.headers.get("Server-Timing") || "").startsWith("cache");
  return { answer, ok: resp.ok, status: resp.status, origin: hit ? "service-cache" : null };
}

// ---------------------------------------------------------------------------- turntable

function stopTurntable() {
  clearInterval(state.turntable.timer);
  state.turntable.timer = null;
  document.getElementById("turntable").hidden = true;
  delete document.body.dataset.turntable;
}

/** One request of the scene as a turntable (final images only), its frames played in turn in
 * the page; the scene itself is left as it is. */
async function playTurntable() {
  stopTurntable();
  const scene = JSON.parse(JSON.stringify(state.scene));
  const lens = scene.camera ? Object.fromEntries(Object.entries(scene.camera).filter(([k]) => ["fov_y", "projection", "ortho_height", "near", "far"].includes(k))) : null;
  if (lens && Object.keys(lens).length) scene.camera = lens; else delete scene.camera;
  scene.turntable = { frames: state.turntable.frames, elevation: state.turntable.elevation };
  scene.outputs = { images: ["final"], vertices: false };
  setStatus("rendering the turntable…");
  const { answer, ok, status } = await readAnswer(await postScene(scene));
  if (!ok) { showProblem(answer); setStatus(`${status} ${answer.title}`); return; }
  const frames = answer.frames.map((f) => `data:image/png;base64,${f.images.final}`);
  const img = document.getElementById("turntable-frame");
  const caption = document.getElementById("turntable-caption");
  let k = 0;
  const show = () => {
    img.src = frames[k];
    caption.textContent = `frame ${k + 1} of ${frames.length}`;
    document.body.dataset.turntable = String(k);
    k = (k + 1) % frames.length;
  };
  document.getElementById("turntable").hidden = false;
  show();
  state.turntable.frameCount = frames.length;
  state.turntable.timer = setInterval(show, TURNTABLE_FRAME_MS);
  setStatus(`turntable: ${frames.length} frames`);
}

async function render() {
  const seq = ++state.seq;
  if (state.controller) state.controller.abort(); // only the latest request counts
  const controller = new AbortController();
  state.controller = controller;
  setStatus("rendering…");
  document.body.dataset.rendering = "1";
  try {
    const send = (scene) => postScene(scene, controller.signal);
    const scene = requestScene();
    let resp = await send(scene);
    let got = await readAnswer(resp);
    let answer = got.answer;
    let notice = null;
    if (got.status === 413 && String(answer.type).endsWith("/dump-too-large")) {
      // a mesh too large for the service's dump limit still previews: images without the
      // per-vertex dump (and so without the histogram), saying why
      notice = `Shown without the per-vertex dump: ${answer.detail}`;
      scene.outputs.vertices = false;
      resp = await send(scene);
      got = await readAnswer(resp);
      answer = got.answer;
    }
    const timing = resp.headers.get("Server-Timing");
    if (seq !== state.seq) return;
    if (!got.ok) {
      showProblem(answer);
      setStatus(`${got.status} ${answer.title}`);
      if (got.status === 422) {
        state.refused = (answer.errors || []).filter((e) => Array.isArray(e.loc) && e.loc.length)
          .map((e) => ({ path: e.loc, value: JSON.stringify(getAt(state.scene, e.loc)) }))
          .filter((e) => e.value !== undefined);
      }
      return;
    }
    clearErrors();
    if (state.droppedNotice) {
      document.getElementById("errors").append(el("p", { class: "notice", text: state.droppedNotice }));
      state.droppedNotice = null;
    }
    if (notice) document.getElementById("errors").append(el("p", { class: "notice", text: notice }));
    showImages(answer.images);
    state.lastCamera = answer.camera || null;
    if (answer.camera && answer.camera.eye && !(state.scene.camera && state.scene.camera.eye)) {
      // the service framed the model: orbit and zoom around the camera it used
      orbitFrom(answer.camera.eye, answer.camera.target);
    }
    state.lastVertices = answer.vertices;
    drawHistogram(answer.vertices);
    document.getElementById("shader-key").textContent = JSON.stringify(JSON.parse(answer.shader_key), null, 1);
    showTimings(timing, answer, got.origin);
    document.body.dataset.answerOrigin = got.origin || "rendered";
    const text = JSON.stringify(state.scene, null, 1);
    if (text.length < 200000) document.getElementById("scene-json").value = text;
    setStatus(`rendered ${answer.vertices ? answer.vertices.count + " vertices" : ""}`);
    document.body.dataset.rendered = String(seq);
  } catch (err) {
    if (err.name === "AbortError") return;
    if (seq === state.seq) setStatus(`request failed: ${err.message}`);
  } finally {
    if (seq === state.seq) delete document.body.dataset.rendering;
  }
}

function showImages(images) {
  state.lastImages = images;
  document.getElementById("final").src = `data:image/png;base64,${images.final}`;
  const box = document.getElementById("debug-images");
  box.replaceChildren(...DEBUG_IMAGES.filter((n) => images[n]).map((n) =>
    el("figure", {}, el("img", { src: `data:image/png;base64,${images[n]}`, alt: `${n} debug image`, "data-image": n }), el("figcaption", { text: n }))));
}

function clearErrors() {
  document.getElementById("errors").replaceChildren();
  for (const e of document.querySelectorAll(".error")) e.textContent = "";
  for (const e of document.querySelectorAll("[aria-invalid]")) e.removeAttribute("aria-invalid");
}

/** Each API error appears next to the control of the field it names (the longest known prefix). */
function showProblem(problem) {
  clearErrors();
  document.getElementById("errors").append(el("p", { text: `${problem.title}: ${problem.detail}` }));
  for (const err of problem.errors || []) {
    const loc = err.loc || [];
    for (let k = loc.length; k >= 0; k--) {
      const key = locKey(loc.slice(0, k));
      const target = document.querySelector(`[data-error-for="${CSS.escape(key)}"]`);
      if (target) {
        target.textContent = target.textContent ? `${target.textContent}; ${err.msg}` : err.msg;
        const control = target.parentElement && target.parentElement.querySelector("input, select, textarea, span[id]");
        if (control) control.setAttribute("aria-invalid", "true");
        break;
      }
    }
  }
}

function showTimings(header, answer, origin) {
  const box = document.getElementById("timings");
  box.replaceChildren();
  if (!header && !answer) return;
  let stages = (header || "").split(",").map((s) => {
    const [name, ...params] = s.trim().split(";");
    const dur = params.find((x) => x.trim().startsWith("dur="));
    return [name, dur ? parseFloat(dur.split("=")[1]) : 0];
  });
  if (origin && answer && answer.timings_ms) {
    // a repeat: the answer carries the stage times of the render that made it
    stages = Object.entries(answer.timings_ms);
  }
  const max = Math.max(1, ...stages.map((s) => s[1]));
  for (const [name, ms] of stages) {
    box.append(el("div", { class: "bar" }, el("span", { class: "name", text: name }),
      el("span", { class: "fill", style: { width: `${(100 * ms) / max}%` } }), el("span", { class: "ms", text: ms.toFixed(2) })));
  }
  if (origin) box.append(el("p", { class: "notice", "data-origin": origin, text: origin === "service-cache"
    ? "served from the service's answer cache (the times are the first render's)"
    : "not modified: the page's copy of this answer (the times are the first render's)" }));
}

function drawHistogram(vertices) {
  const canvas = document.getElementById("histogram");
  const g = canvas.getContext("2d");
  g.clearRect(0, 0, canvas.width, canvas.height);
  g.fillStyle = "#666";
  g.font = "12px sans-serif";
  if (!vertices || !vertices.texcoords.length) { g.fillText("no texgen: nothing to plot", 10, 20); return; }
  const s = vertices.texcoords[0].map((st) => st[0]);
  const stage = (state.scene.stages || []).find((st) => (st.texgen ?? 0) === 0);
  const tex = state.scene.textures?.[stage ? stage.texture ?? 0 : 0];
  const at = (vertices.texel_texgens || []).indexOf(0);
  const texels = at >= 0 ? vertices.texels[at] : null;
  const bins = 64;
  const counts = new Array(bins).fill(0);
  const colour = new Array(bins).fill(null);
  s.forEach((v, k) => {
    const b = Math.min(bins - 1, Math.max(0, Math.floor(v * bins)));
    counts[b]++;
    if (tex && tex.rows && texels) {
      const [i, j] = texels[k];
      const c = tex.rows[j]?.[i];
      if (c) colour[b] = toHex(c);
    }
  });
  const max = Math.max(1, ...counts);
  const w = canvas.width / bins;
  counts.forEach((c, b) => {
    const h = ((canvas.height - 20) * c) / max;
    g.fillStyle = colour[b] || "#8899aa";
    g.fillRect(b * w, canvas.height - 14 - h, w - 1, h);
  });
  g.fillStyle = "#333";
  g.fillText("s = 0", 2, canvas.height - 2);
  g.fillText("s = 1", canvas.width - 32, canvas.height - 2);
}

// ---------------------------------------------------------------------------- actions

function shellQuote(text) { return `'${text.replace(/'/g, "'\\''")}'`; }

function curlCommand() {
  const scene = JSON.stringify(state.scene);
  const url = `${location.origin}/v1/render`;
  if (state.meshFile) {
    // run it beside the .glb; --form-string passes the JSON literally (no @ or ; parsing)
    const mesh = shellQuote(`mesh=@${state.meshFile.name};type=model/gltf-binary`);
    return `curl -s -X POST ${url} -H 'Accept: image/png' --form-string ${shellQuote(`scene=${scene}`)} -F ${mesh} -o final.png`;
  }
  return `curl -s -X POST ${url} -H 'Content-Type: application/json' -H 'Accept: image/png' -d ${shellQuote(scene)} -o final.png`;
}

function sceneForDownload() {
  const scene = JSON.parse(JSON.stringify(state.scene));
  if (state.meshFile) scene.mesh = { glb: state.meshBase64 }; // a scene file stands on its own
  return scene;
}

async function copyCurl() {
  const text = curlCommand();
  document.body.dataset.curl = text;
  try {
    await navigator.clipboard.writeText(text);
    setStatus("curl command copied");
  } catch {
    window.prompt("Copy the curl command:", text);
  }
}

function downloadJson() {
  const blob = new Blob([JSON.stringify(sceneForDownload(), null, 1)], { type: "application/json" });
  const a = el("a", { href: URL.createObjectURL(blob), download: "scene.json" });
  document.body.append(a);
  a.click();
  a.remove();
}

function applyJson() {
  const box = document.querySelector('[data-error-for="(document)"]');
  box.textContent = "";
  try {
    const scene = JSON.parse(document.getElementById("scene-json").value);
    if (typeof scene !== "object" || scene === null || Array.isArray(scene)) throw new Error("a scene is a JSON object");
    state.scene = scene;
    if (scene.mesh) state.meshFile = state.meshBase64 = null; // the pasted scene names its mesh
  } catch (err) {
    box.textContent = `not a scene: ${err.message}`;
    return;
  }
  orbitFromScene();
  buildControls();
  render();
}

async function init() {
  document.getElementById("copy-curl").addEventListener("click", copyCurl);
  document.getElementById("download-json").addEventListener("click", downloadJson);
  document.getElementById("apply-json").addEventListener("click", applyJson);
  document.getElementById("stop-turntable").addEventListener("click", stopTurntable);
  installOrbit();
  const [scene, presets] = await Promise.all([
    fetch("/v1/demo-scene").then((r) => r.json()),
    fetch("/v1/stage-presets").then((r) => r.json()),
  ]);
  state.scene = scene;
  state.presets = presets;
  orbitFromScene();
  buildControls();
  render();
}

window.toonlit = { state, render, curlCommand };
init();
