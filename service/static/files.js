// Open: a scene file (.json), or a model: a .glb, a .gltf with its files (several files or a
// folder), or a zip, picked or dropped on the page. A model is stored by the service first
// (POST /v1/models), so a model it refuses changes nothing on the page; a new model keeps the
// look.

import { state } from "./state.js";
import { dispatch } from "./store.js";
import { hooks } from "./dom.js";
import { storeModel } from "./client.js";
import { glbJson, gltfInfo } from "./panel-mesh.js";
import { setLook } from "./panel-look.js";
import { orbitFromScene } from "./camera.js";
import { setStatus, showProblem } from "./preview.js";

const MODEL = /\.(glb|gltf|zip)$/i;

/** What the page reads of a model's main file: its animations (a zip: none it can read). */
async function infoOf(main) {
  const lower = main.name.toLowerCase();
  try {
    if (lower.endsWith(".glb")) return gltfInfo(glbJson(await main.arrayBuffer()) || {});
    if (lower.endsWith(".gltf")) return gltfInfo(JSON.parse(await main.text()));
  } catch { /* the service says what is wrong with it */ }
  return { animations: [] };
}

/** The scene for a new model: the look stays the user's (a scene without one gets the cel
 * look), drawn from the three-quarter view, the service framing it, at rest. */
export function forNewModel(scene) {
  if (!scene.look) setLook(true, scene);
  else scene.image = { ...(scene.image || {}), cull: "material" };
  delete scene.mesh;
  delete scene.animation;
  scene.camera = { view: "three_quarter" };
}

/** Open picked or dropped files: one scene file, or a model and the files beside it. */
export async function openFiles(list) {
  const files = [...list];
  if (!files.length) return;
  if (files.length === 1 && files[0].name.toLowerCase().endsWith(".json")) return openScene(files[0]);
  const main = files.find((f) => MODEL.test(f.name) && !f.name.toLowerCase().endsWith(".zip")) || files.find((f) => MODEL.test(f.name));
  if (!main) {
    setStatus(`no .glb, .gltf or zip among ${files.map((f) => f.name).join(", ")}`);
    return;
  }
  const rest = files.filter((f) => f !== main);
  setStatus(`storing ${main.name}…`);
  const stored = await storeModel([main, ...rest]);
  if (stored.problem) {
    // refused: the page keeps what it had, and says why at the model's field
    showProblem(stored.problem);
    setStatus(`${main.name}: ${stored.status} ${stored.problem.title}`);
    return;
  }
  const mesh = { files: [main, ...rest], info: await infoOf(main), id: stored.id };
  dispatch({ type: "model", mesh, fn: forNewModel });
  setStatus(`loaded ${main.name} (${main.size} bytes${rest.length ? `, ${rest.length} more file(s)` : ""})`);
  orbitFromScene();
  hooks.rebuild();
  hooks.schedule();
}

/** A scene file: it becomes the scene (its own mesh with it); a new start of the history. */
export async function openScene(file) {
  let scene;
  try {
    scene = JSON.parse(await file.text());
    if (typeof scene !== "object" || scene === null || Array.isArray(scene)) throw new Error("a scene is a JSON object");
  } catch (err) {
    setStatus(`${file.name} is not a scene: ${err.message}`);
    return;
  }
  loadScene(scene);
  setStatus(`opened ${file.name}`);
}

/** Make `scene` the page's scene, with the model it names inline (or the page's uploaded one
 * when it names none and holds only mesh-less fields). */
export function loadScene(scene) {
  const info = modelOf(scene.mesh || {});
  const mesh = scene.mesh ? (info ? { files: [], info, id: null } : null) : state.mesh;
  dispatch({ type: "model", mesh, scene });
  orbitFromScene();
  hooks.rebuild();
  hooks.schedule();
}

/** What the page reads of a scene's own glTF (its animations), or null. */
export function modelOf(mesh) {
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

/** Every file of a drop, folders walked (each file's path inside the dropped folder kept for
 * the .gltf's URIs). */
export async function droppedFiles(dt) {
  const entries = [...dt.items].map((it) => it.webkitGetAsEntry && it.webkitGetAsEntry()).filter(Boolean);
  if (!entries.length) return [...dt.files];
  const out = [];
  const fileOf = (entry) => new Promise((res, rej) => entry.file(res, rej));
  const walkDir = async (dir, prefix) => {
    const reader = dir.createReader();
    for (;;) {
      const batch = await new Promise((res, rej) => reader.readEntries(res, rej));
      if (!batch.length) return;
      for (const e of batch) {
        if (e.isDirectory) await walkDir(e, `${prefix}${e.name}/`);
        else {
          const f = await fileOf(e);
          f.relPath = `${prefix}${f.name}`;
          out.push(f);
        }
      }
    }
  };
  for (const e of entries) {
    if (e.isDirectory) await walkDir(e, "");
    else out.push(await fileOf(e));
  }
  return out;
}
