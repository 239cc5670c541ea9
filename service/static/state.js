// The page's state: the scene document (the single source of truth: controls write into it
// by path), what the service answered, and the constants of the scene schema the controls offer.


export const DEBUG_IMAGES = ["color0", "alpha0", "color1", "alpha1", "texcoord0", "texel0"];

export const KINDS = ["point", "spot", "directional", "specular"];

export const SPOT_FNS = ["off", "flat", "cos", "cos2", "sharp", "ring1", "ring2"];

export const DIST_FNS = ["off", "gentle", "medium", "steep"];

export const CHANNELS = ["color0", "alpha0", "color1", "alpha1"];

export const PRESETS = ["modulate", "replace", "passclr", "decal", "blend"];

export const BUILTINS = ["sphere", "torus", "knot", "cube"];

// A stage op's inputs (semantics.md section 8); the *_alpha ones are colour-op only.
export const STAGE_INPUTS = ["prev", "texture", "raster", "konst", "one", "half", "zero"];

export const COLOUR_ONLY_INPUTS = ["prev_alpha", "texture_alpha", "raster_alpha", "konst_alpha"];

export const FROM_PRESET = "(preset)";

export const CLASSIC_RAMPS = {
  "2 bands": [[60, 60, 90], [255, 250, 240]],
  "3 bands, warm": [[70, 30, 50], [200, 100, 80], [255, 225, 190]],
  "4 bands, cool": [[20, 30, 60], [60, 90, 160], [140, 180, 240], [235, 245, 255]],
  "4 bands, dusk": [[38, 28, 70], [98, 62, 140], [214, 120, 150], [255, 214, 170]],
  "grey, 8 steps": [0, 1, 2, 3, 4, 5, 6, 7].map((i) => [36 * i + 3, 36 * i + 3, 36 * i + 3]),
};

export const DEBOUNCE_MS = 200;

export const TURNTABLE_FRAME_MS = 125;

export const ANSWERS_KEPT = 16; // answers the page keeps to reuse on a 304

// the automatic camera's named directions (schemas/scene.py VIEWS)
export const VIEWS = ["front", "three_quarter", "right", "left", "back", "top", "bottom"];

/** Whether a scene asks for several frames (views, a turntable, animation times). */
export function severalFrames(scene) {
  const anim = scene.animation || {};
  return !!(scene.views || scene.turntable || anim.times || anim.frames);
}

export const state = {
  scene: null,
  orbit: { az: 0, el: 0, dist: 3, target: [0, 0, 0] },
  seq: 0,
  controller: null,
  timer: null,
  lastImages: {},
  lastVertices: null,
  // The model the user gave (a .glb, a .gltf with its files, a zip), or null: its files, what
  // the page read of it ({animations}) and the id the service stored it under (POST
  // /v1/models), so that a tweak sends the scene alone. Replaced, never edited: the history
  // keeps the model each scene was drawn with (store.js).
  mesh: null, // {files: File[], info: {animations}, id: string | null}
  presets: {}, // each stage preset's ops, from GET /v1/stage-presets
  turntable: { frames: 8, elevation: 20, timer: null, frameCount: 0 },
  answers: new Map(), // request -> {etag, answer}: the page's copies, oldest first
  lastCamera: null, // the camera the last answer reports: a framed model is orbited around it
  expanded: null, // a look's expansion, as the last answer reports it (`scene`)
  lookDefaults: null, // GET /v1/look-defaults: the look's defaults (schemas/looks.py)
  apiKey: "", // kept for the tab only (sessionStorage), sent as a bearer token
  refused: [], // after a 422: [{path, value}] of the fields the service refused
  droppedNotice: null,
};

// the uploaded model's main file, and what the page read of a model: its animations
Object.defineProperty(state, "meshFile", { get: () => state.mesh?.files?.[0] ?? null });
Object.defineProperty(state, "model", { get: () => state.mesh?.info ?? null });

export function getAt(obj, path) {
  let o = obj;
  for (const p of path) {
    if (o === undefined || o === null) return undefined;
    o = o[p];
  }
  return o;
}

export function setAt(obj, path, value) {
  let o = obj;
  for (let i = 0; i < path.length - 1; i++) {
    const p = path[i];
    if (o[p] === undefined || o[p] === null) o[p] = typeof path[i + 1] === "number" ? [] : {};
    o = o[p];
  }
  o[path[path.length - 1]] = value;
}

export function deleteAt(obj, path) {
  const parent = getAt(obj, path.slice(0, -1));
  if (parent !== undefined) delete parent[path[path.length - 1]];
}

export const locKey = (path) => (path.length ? path.join(".") : "(document)");
