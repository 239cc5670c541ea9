// The work saved in the browser (IndexedDB, this origin only): the scene, the model's files and
// what the page read of them, written shortly after every change and read back on a reload.

const DB = "toonlit-page";
const STORE = "work";
const KEY = "current";
export const SAVE_DELAY_MS = 300;

function db() {
  return new Promise((resolve, reject) => {
    const req = indexedDB.open(DB, 1);
    req.onupgradeneeded = () => req.result.createObjectStore(STORE);
    req.onsuccess = () => resolve(req.result);
    req.onerror = () => reject(req.error);
  });
}

async function run(mode, fn) {
  const d = await db();
  try {
    return await new Promise((resolve, reject) => {
      const tx = d.transaction(STORE, mode);
      const req = fn(tx.objectStore(STORE));
      tx.oncomplete = () => resolve(req.result);
      tx.onerror = tx.onabort = () => reject(tx.error);
    });
  } finally {
    d.close();
  }
}

/** The saved work ({scene, files, model, saved_at}), or undefined. */
export async function load() {
  try { return await run("readonly", (s) => s.get(KEY)); } catch { return undefined; }
}

export function save(work) {
  return run("readwrite", (s) => s.put({ ...work, saved_at: Date.now() }, KEY));
}

export function clear() { return run("readwrite", (s) => s.delete(KEY)); }

let timer = null;
let pending = Promise.resolve();

/** Save `work()` SAVE_DELAY_MS after the last call; `flushed()` resolves once it is written. */
export function saveSoon(work) {
  clearTimeout(timer);
  document.body.dataset.saving = "1";
  timer = setTimeout(() => {
    pending = save(work()).catch(() => {}).finally(() => {
      delete document.body.dataset.saving;
      document.body.dataset.saved = String(Date.now());
    });
  }, SAVE_DELAY_MS);
}

export const flushed = () => pending;
