// Copy as curl, download the scene, paste a scene.

import { state } from "./state.js";
import { el, hooks } from "./dom.js";
import { orbitFromScene } from "./camera.js";
import { render, setStatus } from "./preview.js";

function shellQuote(text) { return `'${text.replace(/'/g, "'\\''")}'`; }

export function curlCommand() {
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

export async function copyCurl() {
  const text = curlCommand();
  document.body.dataset.curl = text;
  try {
    await navigator.clipboard.writeText(text);
    setStatus("curl command copied");
  } catch {
    window.prompt("Copy the curl command:", text);
  }
}

export function downloadJson() {
  const blob = new Blob([JSON.stringify(sceneForDownload(), null, 1)], { type: "application/json" });
  const a = el("a", { href: URL.createObjectURL(blob), download: "scene.json" });
  document.body.append(a);
  a.click();
  a.remove();
}

export function applyJson() {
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
  hooks.rebuild();
  render();
}
