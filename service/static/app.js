// toonlit preview page: edit a scene document (spec/api.md) and watch the service re-render it.
// Plain JavaScript modules, no build step and no network beyond the service. Every change
// schedules one debounced render; older requests are aborted, and only the newest answer is shown.

import { state } from "./state.js";
import { hooks } from "./dom.js";
import { buildLook } from "./panel-look.js";
import { buildMesh } from "./panel-mesh.js";
import { buildChannels, buildLights, buildRegisters } from "./panel-lights.js";
import { buildTextures } from "./panel-textures.js";
import { buildStages } from "./panel-stages.js";
import { buildFinish, buildImage } from "./panel-image.js";
import { buildSheet } from "./panel-sheet.js";
import { installOrbit, orbitFromScene } from "./camera.js";
import { render, schedule, setStatus, stopTurntable } from "./preview.js";
import { authHeaders, storeModel } from "./client.js";
import { glbJson, gltfInfo } from "./panel-mesh.js";
import { applyJson, copyCurl, curlCommand, downloadImage, downloadJson } from "./actions.js";
import { canRedo, canUndo, listen, redo, reset, undo } from "./store.js";
import { droppedFiles, loadScene, openFiles } from "./files.js";
import * as persist from "./persist.js";

export function buildControls() {
  buildLook();
  buildMesh();
  buildAdvanced();
  buildImage();
  buildSheet();
  buildFinish();
}

/** The GX panels. With a look they show what it expands to (the last answer's `scene`),
 * disabled: "Edit as GX registers" in the Look panel makes the expansion the scene. */
function buildAdvanced() {
  const look = !!state.scene.look;
  const fields = document.getElementById("advanced-fields");
  const note = document.getElementById("advanced-note");
  fields.disabled = look;
  note.hidden = !look;
  note.textContent = look ? "What the look expands to, shown as registers. Edit them with “Edit as GX registers” in the Look panel." : "";
  const real = state.scene;
  // the builders read (and fill defaults into) state.scene: a copy of the expansion here
  if (look) state.scene = JSON.parse(JSON.stringify(state.expanded || { look: real.look }));
  try {
    buildLights();
    buildChannels();
    buildRegisters();
    buildTextures();
    buildStages();
  } finally {
    state.scene = real;
  }
}

/** The API key: kept for the tab only (sessionStorage), sent as a bearer token. */
function installApiKey() {
  const input = document.getElementById("api-key");
  document.getElementById("key-form").addEventListener("submit", (e) => { e.preventDefault(); input.dispatchEvent(new Event("change")); });
  state.apiKey = sessionStorage.getItem("toonlit-api-key") || "";
  input.value = state.apiKey;
  input.addEventListener("change", () => {
    state.apiKey = input.value.trim();
    if (state.apiKey) sessionStorage.setItem("toonlit-api-key", state.apiKey); else sessionStorage.removeItem("toonlit-api-key");
    state.answers.clear();
    if (state.scene) schedule(); else start();
  });
}

/** The work as saved in the browser: the scene, the model's files, what the page read of it. */
const work = () => ({ scene: state.scene, files: state.mesh ? state.mesh.files : [], info: state.mesh ? state.mesh.info : null });

/** After every change: the undo buttons, the work saved; an undo or redo redraws the controls
 * and renders the scene it restored. */
function onChange(kind) {
  document.getElementById("undo").disabled = !canUndo();
  document.getElementById("redo").disabled = !canRedo();
  if (kind === "reset" && !state.scene) return;
  persist.saveSoon(work);
  if (kind === "undo" || kind === "redo") {
    orbitFromScene();
    buildControls();
    schedule();
  }
}

function installShortcuts() {
  document.getElementById("undo").addEventListener("click", () => undo());
  document.getElementById("redo").addEventListener("click", () => redo());
  document.addEventListener("keydown", (e) => {
    if (!(e.ctrlKey || e.metaKey) || e.key.toLowerCase() !== "z") return;
    if (e.target.closest && e.target.closest("textarea, input[type=text], input[type=password]")) return; // their own undo
    e.preventDefault();
    if (e.shiftKey) redo(); else undo();
  });
  document.getElementById("new-scene").addEventListener("click", startOver);
  document.getElementById("open-scene").addEventListener("click", () => document.getElementById("open-file").click());
  // drop a scene file, a model, or a model's files and folder anywhere on the page
  document.addEventListener("dragover", (e) => { e.preventDefault(); document.body.dataset.dropping = "1"; });
  document.addEventListener("dragleave", () => { delete document.body.dataset.dropping; });
  document.addEventListener("drop", async (e) => {
    e.preventDefault();
    delete document.body.dataset.dropping;
    openFiles(await droppedFiles(e.dataTransfer));
  });
}

/** New: the saved work goes, and the page starts from the demo scene again. */
async function startOver() {
  if (state.scene && !window.confirm("Start over from the demo scene? The saved work in this browser goes (Save it first to keep it).")) return;
  await persist.clear();
  state.answers.clear();
  state.mesh = null;
  if (!(await firstImpression())) {
    const sr = await fetch("/v1/demo-scene", { headers: authHeaders() });
    state.scene = await sr.json();
  }
  reset();
  orbitFromScene();
  buildControls();
  render();
  setStatus("new: the demo model in the cel look");
}

async function init() {
  document.getElementById("copy-curl").addEventListener("click", copyCurl);
  document.getElementById("download-json").addEventListener("click", downloadJson);
  document.getElementById("download-image").addEventListener("click", downloadImage);
  document.getElementById("apply-json").addEventListener("click", applyJson);
  document.getElementById("stop-turntable").addEventListener("click", stopTurntable);
  listen(onChange);
  installShortcuts();
  installOrbit();
  installApiKey();
  await start();
}

/** The page's start: the look defaults and the stage presets, then the work saved in this
 * browser (or the demo scene), then the first render. A service with API keys answers 401
 * (no key) or 403 (a key it does not take) until a good one is given: the page says which. */
async function start() {
  const [sr, pr, lr] = await Promise.all([
    fetch("/v1/demo-scene", { headers: authHeaders() }),
    fetch("/v1/stage-presets", { headers: authHeaders() }),
    fetch("/v1/look-defaults", { headers: authHeaders() }),
  ]);
  const refused = [sr, pr, lr].find((r) => r.status === 401 || r.status === 403);
  if (refused) {
    setStatus(keyMessage(refused.status));
    document.body.dataset.needsKey = "1";
    document.getElementById("api-key").focus();
    return;
  }
  delete document.body.dataset.needsKey;
  state.presets = await pr.json();
  state.lookDefaults = await lr.json();
  const saved = await persist.load();
  if (saved && saved.scene) {
    state.scene = saved.scene;
    state.mesh = saved.files && saved.files.length ? { files: saved.files, info: saved.info || { animations: [] }, id: null } : null;
    document.body.dataset.restored = "1";
    setStatus("restored the work saved in this browser");
  } else if (!(await firstImpression())) {
    state.scene = await sr.json(); // ?demo=registers, or a service with no demo model
  }
  // the GX registers are for later: folded away under a look
  document.getElementById("advanced").open = !state.scene.look;
  reset();
  orbitFromScene();
  buildControls();
  render();
}

/** The page's first scene: the demo model (GET /v1/demo-model, the Milk Truck) in the cel
 * look, stored once as any model is. False where the page is asked for the register demo
 * (?demo=registers) or the service has no demo model. */
async function firstImpression() {
  if (new URLSearchParams(location.search).get("demo") === "registers") return false;
  try {
    const got = await fetch("/v1/demo-model");
    if (!got.ok) return false;
    const file = new File([await got.blob()], "CesiumMilkTruck.glb", { type: "model/gltf-binary" });
    const stored = await storeModel([file]);
    if (stored.problem) return false;
    const info = gltfInfo(glbJson(await file.arrayBuffer()) || {});
    state.mesh = { files: [file], info, id: stored.id };
    state.scene = {
      image: { width: 512, height: 512, background: [0, 0, 0, 0], cull: "material" },
      camera: { view: "three_quarter" },
      look: { kind: "cel" },
      outline: { width: 2, color: [30, 24, 40, 255] },
    };
    return true;
  } catch {
    return false;
  }
}

/** What a refused key means, in words. */
export function keyMessage(status) {
  // 401 with a key sent: the service does not take that key
  return status === 403 || state.apiKey ? "this API key is not accepted: check it above" : "an API key is needed: enter it above";
}

hooks.rebuild = buildControls;
hooks.advanced = buildAdvanced;
hooks.schedule = schedule;
window.toonlit = { state, render, curlCommand, undo, redo, loadScene, flushed: persist.flushed };
init();
