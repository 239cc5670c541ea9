// The render client: a scene as JSON or multipart, ETag reuse of the page's own answers.

import { ANSWERS_KEPT, DEBUG_IMAGES, severalFrames, state } from "./state.js";

export function requestScene() {
  const scene = JSON.parse(JSON.stringify(state.scene));
  // several frames: the final images (a sheet) alone; one frame: every debug image and the dump
  scene.outputs = severalFrames(scene)
    ? { images: ["final"], vertices: false }
    : { images: ["final", ...DEBUG_IMAGES], vertices: true, vertex_detail: false };
  return scene;
}

/** Headers every call to the service carries: the API key, when one is given. */
export function authHeaders() {
  return state.apiKey ? { Authorization: `Bearer ${state.apiKey}` } : {};
}

/** The model's files as the multipart form /v1/models and /v1/render read: the main file as
 * `mesh` (a .glb, a .gltf, a zip), each other file as a part named by its filename, which is
 * the URI the .gltf gives it (api.md). */
export function modelForm(files, form = new FormData()) {
  const [main, ...rest] = files;
  const lower = main.name.toLowerCase();
  const type = lower.endsWith(".gltf") ? "model/gltf+json" : lower.endsWith(".zip") ? "application/zip" : "model/gltf-binary";
  form.append("mesh", new Blob([main], { type }), main.name);
  for (const f of rest) form.append("file", f, relativeName(f));
  return form;
}

/** A file's name as the .gltf beside it names it: its path inside the folder given (a
 * dropped folder's, or one picked with the folder input), else its name. */
export function relativeName(f) {
  if (f.relPath) return f.relPath;
  const parts = (f.webkitRelativePath || "").split("/");
  return parts.length > 1 ? parts.slice(1).join("/") : f.name;
}

/** A model's files stored by the service (POST /v1/models): {id}, or {problem, status} when
 * it refuses them. */
export async function storeModel(files, signal) {
  const resp = await fetch("/v1/models", { method: "POST", headers: authHeaders(), body: modelForm(files), signal });
  const answer = await resp.json().catch(() => ({ title: String(resp.status), detail: "" }));
  if (!resp.ok) return { problem: answer, status: resp.status };
  state.uploads = (state.uploads || 0) + 1;
  return { id: answer.id };
}

/** The uploaded model stored once: its id, asked for again only when the model changes or the
 * service no longer holds it. */
async function storedModel(signal, again = false) {
  const mesh = state.mesh;
  if (!again && mesh.id) return mesh.id;
  const got = await storeModel(mesh.files, signal);
  if (got.problem) {
    const err = new Error(got.problem.detail || got.problem.title);
    err.problem = got.problem;
    err.status = got.status;
    throw err;
  }
  mesh.id = got.id; // the same files, now with their id: the history's entry keeps it too
  return mesh.id;
}

const uploaded = () => !!(state.mesh && state.mesh.files.length);

/** The scene as it is sent: an uploaded model named by its stored id (mesh.model). */
async function withModel(scene, signal, again) {
  if (!uploaded()) return scene;
  return { ...scene, mesh: { ...(scene.mesh || {}), model: await storedModel(signal, again) } };
}

/** `send(false)`'s answer, or, where the service let the uploaded model go, `send(true)`'s,
 * which stores it again. */
async function againIfLetGo(send) {
  const resp = await send(false);
  if (resp.status !== 404 || !uploaded()) return resp;
  const problem = await resp.clone().json().catch(() => ({}));
  return String(problem.type || "").endsWith("/model-not-stored") ? send(true) : resp;
}

/** POST a scene for JSON. An uploaded model is stored once and named by its id (mesh.model),
 * so a tweak sends the scene alone; a model the service let go is stored again. A scene the
 * page has had answered before is sent with that answer's ETag in If-None-Match: a 304 reuses
 * the page's copy (answered.get). */
export function postScene(scene, signal) {
  return againIfLetGo(async (again) => {
    const body = JSON.stringify(await withModel(scene, signal, again));
    const headers = { Accept: "application/json", "Content-Type": "application/json", ...authHeaders() };
    const known = state.answers.get(body);
    if (known) headers["If-None-Match"] = known.etag;
    const resp = await fetch("/v1/render", { method: "POST", headers, body, signal });
    resp.memo = body;
    return resp;
  });
}

/** The answer's JSON: the page's copy on a 304, else the body (kept with its ETag, the last
 * ANSWERS_KEPT answers). origin says where it came from: null (rendered), "service-cache", or
 * "page-copy". */
export async function readAnswer(resp) {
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

/** POST the scene as it stands (the page's model named by its id) for an answer of type
 * `accept`: what a download button saves. */
export function postFor(accept, url = "/v1/render") {
  const scene = JSON.parse(JSON.stringify(state.scene));
  return againIfLetGo(async (again) => fetch(url, {
    method: "POST",
    headers: { Accept: accept, "Content-Type": "application/json", ...authHeaders() },
    body: JSON.stringify(await withModel(scene, undefined, again)),
  }));
}
