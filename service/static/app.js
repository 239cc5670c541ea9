// toonlit preview page: edit a scene document (spec/api.md) and watch the service re-render it.
// Plain JavaScript modules, no build step and no network beyond the service. Every change
// schedules one debounced render; older requests are aborted, and only the newest answer is shown.

import { state } from "./state.js";
import { hooks } from "./dom.js";
import { buildMesh } from "./panel-mesh.js";
import { buildChannels, buildLights, buildRegisters } from "./panel-lights.js";
import { buildTextures } from "./panel-textures.js";
import { buildStages } from "./panel-stages.js";
import { buildFinish, buildImage } from "./panel-image.js";
import { installOrbit, orbitFromScene } from "./camera.js";
import { render, schedule, stopTurntable } from "./preview.js";
import { applyJson, copyCurl, curlCommand, downloadJson } from "./actions.js";

export function buildControls() {
  buildMesh();
  buildLights();
  buildChannels();
  buildRegisters();
  buildTextures();
  buildStages();
  buildImage();
  buildFinish();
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

hooks.rebuild = buildControls;
hooks.schedule = schedule;
window.toonlit = { state, render, curlCommand };
init();
