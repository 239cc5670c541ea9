// Copy as curl, download the scene, paste a scene.

import { state } from "./state.js";
import { glbJson, gltfInfo } from "./panel-mesh.js";
import { el, hooks } from "./dom.js";
import { orbitFromScene } from "./camera.js";
import { render, setStatus } from "./preview.js";

function shellQuote(text) { return `'${text.replace(/'/g, "'\\''")}'`; }

/** The scene as a curl command (--fail: an error is an exit status, not a PNG-named problem).
 * The API key goes in only when "in curl" is ticked: a copied command is often pasted where
 * others read it. */
export function curlCommand() {
  const scene = JSON.stringify(state.scene);
  const url = `${location.origin}/v1/render`;
  const withKey = state.apiKey && document.getElementById("curl-key")?.checked;
  const auth = withKey ? ` -H ${shellQuote(`Authorization: Bearer ${state.apiKey}`)}` : "";
  if (state.meshFile) {
    // run it beside the .glb; --form-string passes the JSON literally (no @ or ; parsing)
    const mesh = shellQuote(`mesh=@${state.meshFile.name};type=model/gltf-binary`);
    return `curl --fail -s -X POST ${url}${auth} -H 'Accept: image/png' --form-string ${shellQuote(`scene=${scene}`)} -F ${mesh} -o final.png`;
  }
  return `curl --fail -s -X POST ${url}${auth} -H 'Content-Type: application/json' -H 'Accept: image/png' -d ${shellQuote(scene)} -o final.png`;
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

/** What the page reads of a scene's own glTF (its animations), or null. */
function modelOf(mesh) {
  try {
    if (mesh.gltf) return gltfInfo(mesh.gltf);
    if (mesh.glb) {
      const bytes = Uint8Array.from(atob(mesh.glb), (c) => c.charCodeAt(0));
      const doc = glbJson(bytes.buffer);
      return doc ? gltfInfo(doc) : null;
    }
  } catch { /* not readable here: the service says what is wrong */ }
  return null;
}

export function applyJson() {
  const box = document.querySelector('[data-error-for="(document)"]');
  box.textContent = "";
  try {
    const scene = JSON.parse(document.getElementById("scene-json").value);
    if (typeof scene !== "object" || scene === null || Array.isArray(scene)) throw new Error("a scene is a JSON object");
    state.scene = scene;
    if (scene.mesh) {
      state.meshFile = state.meshBase64 = null; // the pasted scene names its mesh
      state.model = modelOf(scene.mesh);
    }
  } catch (err) {
    box.textContent = `not a scene: ${err.message}`;
    return;
  }
  orbitFromScene();
  hooks.rebuild();
  render();
}
