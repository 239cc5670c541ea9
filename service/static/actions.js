// Copy as curl, save the scene, paste a scene.

import { state } from "./state.js";
import { el } from "./dom.js";
import { relativeName } from "./client.js";
import { loadScene } from "./files.js";
import { setStatus } from "./preview.js";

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
    // run it beside the model's files; --form-string passes the JSON literally (no @ or ;
    // parsing); a .gltf's files go as parts named by the URIs it gives them
    const [main, ...rest] = state.mesh.files;
    const lower = main.name.toLowerCase();
    const type = lower.endsWith(".gltf") ? "model/gltf+json" : lower.endsWith(".zip") ? "application/zip" : "model/gltf-binary";
    const parts = [`-F ${shellQuote(`mesh=@${main.name};type=${type}`)}`,
      ...rest.map((f) => `-F ${shellQuote(`file=@${relativeName(f)};filename=${relativeName(f)}`)}`)];
    return `curl --fail -s -X POST ${url}${auth} -H 'Accept: image/png' --form-string ${shellQuote(`scene=${scene}`)} ${parts.join(" ")} -o final.png`;
  }
  return `curl --fail -s -X POST ${url}${auth} -H 'Content-Type: application/json' -H 'Accept: image/png' -d ${shellQuote(scene)} -o final.png`;
}

/** The scene as a file that stands on its own: an uploaded .glb goes inside it (base64); a
 * model of several files is named by the page only, so the file says so. */
async function sceneForDownload() {
  const scene = JSON.parse(JSON.stringify(state.scene));
  const files = state.mesh ? state.mesh.files : [];
  if (files.length === 1 && files[0].name.toLowerCase().endsWith(".glb")) {
    const bytes = new Uint8Array(await files[0].arrayBuffer());
    let bin = "";
    for (let i = 0; i < bytes.length; i += 0x8000) bin += String.fromCharCode(...bytes.subarray(i, i + 0x8000));
    scene.mesh = { ...(scene.mesh || {}), glb: btoa(bin) };
  } else if (files.length) {
    setStatus(`saved without ${files[0].name} and its files: open them beside the scene`);
  }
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

/** Save: the scene file (scene.json), which Open takes back. */
export async function downloadJson() {
  const blob = new Blob([JSON.stringify(await sceneForDownload(), null, 1)], { type: "application/json" });
  const a = el("a", { href: URL.createObjectURL(blob), download: "scene.json" });
  document.body.append(a);
  a.click();
  a.remove();
}

export function applyJson() {
  const box = document.querySelector('[data-error-for="(document)"]');
  box.textContent = "";
  let scene;
  try {
    scene = JSON.parse(document.getElementById("scene-json").value);
    if (typeof scene !== "object" || scene === null || Array.isArray(scene)) throw new Error("a scene is a JSON object");
  } catch (err) {
    box.textContent = `not a scene: ${err.message}`;
    return;
  }
  // a pasted scene that names no mesh (an answer's scene with the uploaded model's part left
  // out) is drawn with the page's model
  loadScene(scene);
}

/** Download image: the final image (a sheet's: the sprite sheet) as the last answer holds it. */
export function downloadImage() {
  const b64 = state.lastImages && state.lastImages.final;
  if (!b64) { setStatus("nothing rendered yet"); return; }
  const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
  const a = el("a", { href: URL.createObjectURL(new Blob([bytes], { type: "image/png" })), download: "final.png" });
  document.body.append(a);
  a.click();
  a.remove();
}
