// The page's one way to change its scene. An action ({type: "set" | "delete" | "replace" |
// "edit", ...}) is applied to the scene, or a panel edits the scene in place and commits;
// either way the scene and model before the change go to the history (undo / redo), and
// listeners save the work in the browser and render it. Actions edit the scene in place (a
// control holds the part of the scene it edits, and stays live); the history keeps JSON
// snapshots, so an undone scene never shares an object with the live one.

import { deleteAt, setAt, state } from "./state.js";

export const HISTORY_LIMIT = 200;
// edits of one control this close together are one step of the history (a drag, typing)
export const MERGE_MS = 700;

const history = { past: [], future: [], now: null, key: null, at: 0 };
const listeners = [];

/** Called after every change with its kind: "change", "undo", "redo" or "reset". */
export function listen(fn) { listeners.push(fn); }

function notify(kind) { for (const fn of listeners) fn(kind); }

/** The scene an action makes of `scene` (edited in place; "replace" gives a copy of its own). */
export function apply(scene, action) {
  if (action.type === "replace") return structuredClone(action.scene);
  if (action.type === "set") setAt(scene, action.path, action.value);
  else if (action.type === "delete") deleteAt(scene, action.path);
  else if (action.type === "edit") action.fn(scene);
  else throw new Error(`unknown action ${action.type}`);
  return scene;
}

/** What the history keeps of the page: the scene (as JSON) and the model it is drawn with. */
function snapshot() {
  return { scene: JSON.stringify(state.scene), model: state.mesh };
}

function restore(entry) {
  state.scene = JSON.parse(entry.scene);
  state.mesh = entry.model;
  history.now = entry;
  history.key = null;
}

/** A fresh start (a loaded or restored scene): no history before it. */
export function reset() {
  history.past = [];
  history.future = [];
  history.now = snapshot();
  history.key = null;
  notify("reset");
}

/** Apply an action to the page's scene and commit it. {type: "model", mesh, fn | scene}: the
 * model becomes `mesh` (state.mesh) and `fn` edits the scene for it (or `scene` replaces it),
 * as one step. */
export function dispatch(action, key = null) {
  if (action.type === "model") {
    state.mesh = action.mesh;
    if (action.scene) state.scene = structuredClone(action.scene);
    if (action.fn) action.fn(state.scene);
  } else {
    state.scene = apply(state.scene, action);
  }
  return commit(key);
}

/** Record the change since the last commit: what was before goes to the history. Changes
 * with the same `key` within MERGE_MS are one step. Returns whether anything changed. */
export function commit(key = null) {
  const entry = snapshot();
  const before = history.now;
  if (before && before.scene === entry.scene && before.model === entry.model) return false;
  const t = performance.now();
  const merge = key !== null && key === history.key && t - history.at < MERGE_MS;
  if (before && !merge) {
    history.past.push(before);
    if (history.past.length > HISTORY_LIMIT) history.past.shift();
  }
  history.future = [];
  history.now = entry;
  history.key = key;
  history.at = t;
  notify("change");
  return true;
}

export const canUndo = () => history.past.length > 0;
export const canRedo = () => history.future.length > 0;

export function undo() {
  if (!canUndo()) return false;
  history.future.push(history.now);
  restore(history.past.pop());
  notify("undo");
  return true;
}

export function redo() {
  if (!canRedo()) return false;
  history.past.push(history.now);
  restore(history.future.pop());
  notify("redo");
  return true;
}
