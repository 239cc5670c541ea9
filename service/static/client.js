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

/** POST a scene for JSON, with the uploaded model as its own multipart part when there is one.
 * A scene the page has had answered before is sent with that answer's ETag in If-None-Match:
 * a 304 reuses the page's copy (answered.get). */
export function postScene(scene, signal) {
  let body = JSON.stringify(scene);
  const memo = answerKey(body);
  const headers = { Accept: "application/json", ...authHeaders() };
  const known = state.answers.get(memo);
  if (known) headers["If-None-Match"] = known.etag;
  if (state.meshFile) {
    const form = new FormData();
    form.append("scene", body);
    form.append("mesh", new Blob([state.meshFile], { type: "model/gltf-binary" }), state.meshFile.name);
    body = form; // the browser sets the multipart Content-Type with its boundary
  } else {
    headers["Content-Type"] = "application/json";
  }
  return fetch("/v1/render", { method: "POST", headers, body, signal }).then((resp) => {
    resp.memo = memo;
    return resp;
  });
}

function answerKey(body) {
  const f = state.meshFile;
  return f ? `${body}\n${f.name}\n${f.size}\n${f.lastModified}` : body;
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
