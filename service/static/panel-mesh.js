// The mesh and camera panel: builtins, a .glb or .gltf upload, the lens.

import { BUILTINS, state } from "./state.js";
import { changed, el, numberInput, row, selectInput, vec3Input } from "./dom.js";
import { setStatus } from "./preview.js";

export function buildMesh() {
  const panel = document.getElementById("mesh-panel");
  panel.replaceChildren();
  const mesh = state.scene.mesh || {};
  const kind = state.meshFile ? `uploaded ${state.meshFile.name}` : mesh.builtin ? mesh.builtin : mesh.glb ? "uploaded .glb" : mesh.gltf ? "glTF JSON" : mesh.arrays ? "arrays" : "sphere";
  const options = [...BUILTINS];
  if (!options.includes(kind)) options.push(kind);
  const sel = el("select", { "data-loc": "mesh", on: { change: (e) => {
    if (BUILTINS.includes(e.target.value)) {
      state.scene.mesh = { builtin: e.target.value, detail: 3 };
      state.meshFile = state.meshBase64 = null;
    }
    changed(true);
  } } }, ...options.map((o) => el("option", { value: o, text: o, selected: o === kind })));
  panel.append(row("Mesh", sel, ["mesh"]));
  if (mesh.builtin && !state.meshFile) panel.append(row("Detail", numberInput(["mesh", "detail"], 3, { int: true, step: 1 }), ["mesh", "detail"]));
  const file = el("input", { type: "file", accept: ".glb,.gltf,model/gltf-binary,model/gltf+json", on: { change: uploadGlb } });
  panel.append(row("Upload .glb or .gltf", file, ["mesh", "glb"]));
  const cam = state.scene.camera || {};
  panel.append(row("Projection", selectInput(["camera", "projection"], ["perspective", "orthographic"], cam.projection || "perspective"), ["camera", "projection"]));
  panel.append(row("Field of view (°)", numberInput(["camera", "fov_y"], 45), ["camera", "fov_y"]));
  panel.append(row("Ortho height", numberInput(["camera", "ortho_height"], 2), ["camera", "ortho_height"]));
  panel.append(vec3Input(["camera", "target"], state.orbit.target, "Camera target"));
  panel.append(el("p", { class: "hint", text: "Orbit the camera by dragging the image." }));
  panel.append(el("span", { class: "error", "data-error-for": "camera" }));
}

function uploadGlb(e) {
  const f = e.target.files[0];
  if (!f) return;
  if (f.name.toLowerCase().endsWith(".gltf")) {
    // glTF JSON (its buffers and images as data: URIs) travels inside the scene
    f.text().then((text) => {
      let gltf;
      try { gltf = JSON.parse(text); } catch (err) { setStatus(`${f.name} is not JSON: ${err.message}`); return; }
      state.meshFile = state.meshBase64 = null;
      state.scene.mesh = { gltf };
      delete state.scene.camera;
      setStatus(`loaded ${f.name} (${f.size} bytes)`);
      changed(true);
    });
    return;
  }
  const reader = new FileReader();
  reader.onload = () => {
    state.meshFile = f;
    state.meshBase64 = reader.result.split(",", 2)[1];
    delete state.scene.mesh; // the multipart mesh part carries it
    delete state.scene.camera; // let the service frame the new model
    setStatus(`loaded ${f.name} (${f.size} bytes)`);
    changed(true);
  };
  reader.readAsDataURL(f);
}
