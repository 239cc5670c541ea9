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
import { installOrbit, orbitFromScene } from "./camera.js";
import { render, schedule, setStatus, stopTurntable } from "./preview.js";
import { authHeaders } from "./client.js";
import { applyJson, copyCurl, curlCommand, downloadJson } from "./actions.js";

export function buildControls() {
  buildLook();
  buildMesh();
  buildAdvanced();
  buildImage();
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

async function init() {
  document.getElementById("copy-curl").addEventListener("click", copyCurl);
  document.getElementById("download-json").addEventListener("click", downloadJson);
  document.getElementById("apply-json").addEventListener("click", applyJson);
  document.getElementById("stop-turntable").addEventListener("click", stopTurntable);
  installOrbit();
  installApiKey();
  await start();
}

/** The demo scene and the stage presets, then the first render. A service with API keys
 * answers 401 until the key is given: the page says so and starts once it is. */
async function start() {
  const [sr, pr] = await Promise.all([
    fetch("/v1/demo-scene", { headers: authHeaders() }),
    fetch("/v1/stage-presets", { headers: authHeaders() }),
  ]);
  if (sr.status === 401 || pr.status === 401) {
    setStatus("this service needs an API key: enter it above");
    document.body.dataset.needsKey = "1";
    document.getElementById("api-key").focus();
    return;
  }
  delete document.body.dataset.needsKey;
  state.scene = await sr.json();
  state.presets = await pr.json();
  orbitFromScene();
  buildControls();
  render();
}

hooks.rebuild = buildControls;
hooks.advanced = buildAdvanced;
hooks.schedule = schedule;
window.toonlit = { state, render, curlCommand };
init();
