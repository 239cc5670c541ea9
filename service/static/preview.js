// Rendering and showing: the debounced render, images, errors beside their controls,
// Server-Timing, the ramp histogram and the turntable player.

import { DEBOUNCE_MS, DEBUG_IMAGES, TURNTABLE_FRAME_MS, deleteAt, getAt, locKey, state } from "./state.js";
import { el, hooks, toHex } from "./dom.js";
import { orbitFrom } from "./camera.js";
import { postScene, readAnswer, requestScene } from "./client.js";

export function setStatus(text) { document.getElementById("status").textContent = text; }

export function schedule() {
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
    hooks.rebuild();
    state.droppedNotice = `Dropped what the service refused: ${dropped.join(", ")}`;
  }
}

export function stopTurntable() {
  clearInterval(state.turntable.timer);
  state.turntable.timer = null;
  document.getElementById("turntable").hidden = true;
  delete document.body.dataset.turntable;
}

/** One request of the scene as a turntable (final images only), its frames played in turn in
 * place of the image; the scene itself is left as it is. */
export async function playTurntable() {
  const scene = JSON.parse(JSON.stringify(state.scene));
  const lens = scene.camera ? Object.fromEntries(Object.entries(scene.camera).filter(([k]) => ["fov_y", "projection", "ortho_height", "near", "far"].includes(k))) : null;
  if (lens && Object.keys(lens).length) scene.camera = lens; else delete scene.camera;
  delete scene.views;
  scene.turntable = { frames: state.turntable.frames, elevation: state.turntable.elevation };
  return playFrames(scene, "turntable");
}

/** Render a scene of several frames (final images only) and play its frames in place. */
export async function playFrames(scene, what) {
  stopTurntable();
  scene.outputs = { images: ["final"], vertices: false };
  setStatus(`rendering the ${what}…`);
  const { answer, ok, status } = await readAnswer(await postScene(scene));
  if (!ok) { showProblem(answer); setStatus(`${status} ${answer.title}`); return; }
  startPlayer(answer.frames, false);
  setStatus(`${what}: ${answer.frames.length} frames`);
}

/** Play an answer's frames in turn where the image was, TURNTABLE_FRAME_MS a frame. `auto`:
 * the scene's own frames (a later one-frame answer stops it), not a play the user asked for. */
function startPlayer(answerFrames, auto) {
  stopTurntable();
  const frames = answerFrames.map((f) => `data:image/png;base64,${f.images.final}`);
  const img = document.getElementById("turntable-frame");
  const caption = document.getElementById("turntable-caption");
  let k = 0;
  const show = () => {
    img.src = frames[k];
    const f = answerFrames[k];
    const when = f.time !== undefined && f.time !== null ? `, t = ${Number(f.time).toFixed(2)} s` : "";
    caption.textContent = `frame ${k + 1} of ${frames.length}${when}`;
    document.body.dataset.turntable = String(k);
    k = (k + 1) % frames.length;
  };
  img.onload = () => fitPixels(img);
  document.getElementById("turntable").hidden = false;
  show();
  state.turntable.frameCount = frames.length;
  state.turntable.auto = auto;
  state.turntable.timer = setInterval(show, TURNTABLE_FRAME_MS);
}

/** An image is shown at its own size where it fits, never resampled by a fraction: a small
 * one (a sprite) at the largest whole multiple its box allows, with hard pixels; one larger
 * than its box fills the box (a phone). */
export function fitPixels(img) {
  const w = img.naturalWidth, h = img.naturalHeight;
  const box = img.closest("section") || document.body;
  const room = (box.clientWidth || 512) - 2; // the image's border
  const k = w ? Math.floor(Math.min(room, 512) / Math.max(w, h)) : 0;
  if (k >= 2) {
    img.classList.add("pixelated");
    img.style.width = `${w * k + 2}px`; // border-box: its 1 px border each side
    img.style.height = `${h * k + 2}px`;
    img.dataset.zoom = String(k);
  } else {
    img.classList.remove("pixelated");
    img.style.width = w && w <= room ? `${w + 2}px` : ""; // border-box: its 1 px border each side
    img.style.height = "";
    delete img.dataset.zoom;
  }
  const note = document.getElementById("zoom-note");
  if (note && img.id === "final") note.textContent = k >= 2 ? `shown at ${k}x, pixels kept hard` : "";
}

export async function render() {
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
      const key = got.status === 401 || got.status === 403;
      const wrong = got.status === 403 || !!state.apiKey; // 401 with a key sent: not that key
      setStatus(key ? (wrong ? "this API key is not accepted: check it above" : "an API key is needed: enter it above") : `${got.status} ${answer.title}`);
      if (key) document.body.dataset.needsKey = "1";
      if (got.status === 422) {
        state.refused = (answer.errors || []).filter((e) => Array.isArray(e.loc) && e.loc.length)
          .map((e) => ({ path: e.loc, value: JSON.stringify(getAt(state.scene, e.loc)) }))
          .filter((e) => e.value !== undefined);
      }
      return;
    }
    clearErrors();
    delete document.body.dataset.needsKey;
    if (state.droppedNotice) {
      document.getElementById("errors").append(el("p", { class: "notice", text: state.droppedNotice }));
      state.droppedNotice = null;
    }
    if (notice) document.getElementById("errors").append(el("p", { class: "notice", text: notice }));
    state.expanded = answer.scene || null;
    if (answer.frames) {
      // several frames: the sheet in place of the image, and its frames played there
      showImages({ final: answer.sprite_sheet });
      startPlayer(answer.frames, true);
    } else {
      if (state.turntable.auto) stopTurntable(); // a sheet's player gives way to one frame
      showImages(answer.images);
    }
    state.lastCamera = answer.camera || null;
    if (answer.camera && answer.camera.eye && !(state.scene.camera && state.scene.camera.eye)) {
      // the service framed the model: orbit and zoom around the camera it used
      orbitFrom(answer.camera.eye, answer.camera.target);
    }
    state.lastVertices = answer.vertices ?? null;
    drawHistogram(answer.vertices);
    document.getElementById("shader-key").textContent = JSON.stringify(JSON.parse(answer.shader_key), null, 1);
    showTimings(timing, answer, got.origin);
    document.body.dataset.answerOrigin = got.origin || "rendered";
    if (state.scene.look) { // the GX panels show the look's expansion
      hooks.advanced();
      const to = document.getElementById("look-to-registers");
      if (to) to.disabled = !state.expanded;
    }
    const text = JSON.stringify(state.scene, null, 1);
    if (text.length < 200000) document.getElementById("scene-json").value = text;
    setStatus(answer.frames ? `rendered ${answer.frames.length} frames` : `rendered ${answer.vertices ? answer.vertices.count + " vertices" : ""}`);
    document.body.dataset.rendered = String(seq);
  } catch (err) {
    if (err.name === "AbortError") return;
    if (err.problem && seq === state.seq) { showProblem(err.problem); setStatus(`${err.status} ${err.problem.title}`); return; }
    if (seq === state.seq) setStatus(`request failed: ${err.message}`);
  } finally {
    if (seq === state.seq) delete document.body.dataset.rendering;
  }
}

function showImages(images) {
  state.lastImages = images;
  const final = document.getElementById("final");
  final.onload = () => fitPixels(final);
  final.src = `data:image/png;base64,${images.final}`;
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
export function showProblem(problem) {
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
  // a look's textures are in its expansion (the answer's scene), with their rows
  const source = state.scene.look ? state.expanded || {} : state.scene;
  const stage = (source.stages || []).find((st) => (st.texgen ?? 0) === 0);
  const tex = source.textures?.[stage ? stage.texture ?? 0 : 0];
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
