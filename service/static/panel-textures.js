// Texgens and textures: ramps as rows of colour stops, mesh images.

import { CLASSIC_RAMPS, locKey, state } from "./state.js";
import { button, changed, el, fromHex, nextId, numberInput, row, selectInput, toHex, vec3Input } from "./dom.js";
import { rampHint } from "./panel-lights.js";

export function buildTextures() {
  const panel = document.getElementById("textures-panel");
  panel.replaceChildren();
  state.scene.texgens = state.scene.texgens || [];
  state.scene.textures = state.scene.textures || [];
  state.scene.texgens.forEach((tg, k) => {
    const fs = el("fieldset", {}, el("legend", { text: `Texgen ${k}` }));
    fs.append(row("Source", selectInput(["texgens", k, "source"], ["color0", "color1", "uv0", "uv1"], "color0", true), ["texgens", k, "source"]));
    if ((tg.source || "color0").startsWith("uv")) {
      // the 2x3 matrix applies to uv sources only (semantics.md section 6)
      if (!Array.isArray(tg.matrix)) tg.matrix = [[1, 0, 0], [0, 1, 0]];
      fs.append(vec3Input(["texgens", k, "matrix", 0], [1, 0, 0], "Matrix row s"));
      fs.append(vec3Input(["texgens", k, "matrix", 1], [0, 1, 0], "Matrix row t"));
    }
    fs.append(button(`Remove texgen ${k}`, () => { state.scene.texgens.splice(k, 1); changed(true); }));
    panel.append(fs);
  });
  panel.append(button("Add texgen", () => { state.scene.texgens.push({ source: "color0" }); changed(true); }, { disabled: state.scene.texgens.length >= 8 }));
  panel.append(el("span", { class: "error", "data-error-for": "texgens" }));
  state.scene.textures.forEach((tex, t) => panel.append(textureEditor(tex, t)));
  panel.append(button("Add ramp", () => {
    state.scene.textures.push({ rows: [CLASSIC_RAMPS["3 bands, warm"].map((c) => [...c, 255])] });
    if (!state.scene.texgens.length) state.scene.texgens.push({ source: "color0" });
    changed(true);
  }, { disabled: state.scene.textures.length >= 8 }));
  // a glTF model's own image (its index in the file), sampled through its first uv set
  panel.append(button("Add mesh image", () => {
    state.scene.textures.push({ mesh_image: 0, filter: "linear", wrap: "repeat" });
    if (!state.scene.texgens.some((tg) => tg.source === "uv0")) state.scene.texgens.push({ source: "uv0" });
    changed(true);
  }, { id: "add-mesh-image", disabled: state.scene.textures.length >= 8 || !meshIsGltf() }));
  panel.append(rampHint());
  panel.append(el("span", { class: "error", "data-error-for": "textures" }));
}

function meshIsGltf() {
  const mesh = state.scene.mesh || {};
  return !!(state.meshFile || mesh.glb || mesh.gltf || mesh.file);
}

function textureEditor(tex, t) {
  const p = ["textures", t];
  const fs = el("fieldset", { class: "texture" }, el("legend", { text: `Texture ${t}` }));
  if (tex.rows) {
    const classic = el("select", { "aria-label": `classic ramps for texture ${t}`, on: { change: (e) => {
      if (!e.target.value) return;
      tex.rows = [CLASSIC_RAMPS[e.target.value].map((c) => [...c, 255])];
      changed(true);
    } } }, el("option", { value: "", text: "start from a classic ramp…" }), ...Object.keys(CLASSIC_RAMPS).map((k) => el("option", { value: k, text: k })));
    classic.id = nextId();
    fs.append(row("Classic ramps", classic, [...p, "classic"]));
    tex.rows.forEach((r, j) => {
      if (r.length > 16) {
        // a long row (a ramp by stops, 256 texels) is shown as the strip it is, not as swatches
        const strip = el("canvas", { width: r.length, height: 1, class: "texel-strip", "aria-label": `texture ${t} row ${j}: ${r.length} texels` });
        const g = strip.getContext("2d");
        const img = g.createImageData(r.length, 1);
        r.forEach((c, i) => img.data.set([c[0], c[1], c[2], 255], i * 4));
        g.putImageData(img, 0, 0);
        strip.id = nextId();
        fs.append(row(`Row ${j} (t = ${j})`, strip, [...p, "rows", j]));
        return;
      }
      const stops = el("span", { class: "stops" });
      r.forEach((c, i) => {
        stops.append(el("input", { type: "color", value: toHex(c), "aria-label": `texture ${t} row ${j} stop ${i}`, "data-loc": locKey([...p, "rows", j, i]),
          on: { input: (e) => { tex.rows[j][i] = [...fromHex(e.target.value), tex.rows[j][i][3]]; changed(); } } }));
      });
      stops.append(button("+", () => { r.push([...r[r.length - 1]]); changed(true); }, { "aria-label": `add a stop to row ${j}` }));
      stops.append(button("−", () => { if (r.length > 1) { r.pop(); changed(true); } }, { "aria-label": `remove the last stop of row ${j}` }));
      stops.id = nextId();
      fs.append(row(`Row ${j} (t = ${j})`, stops, [...p, "rows", j]));
    });
    fs.append(button("Add row", () => { tex.rows.push(tex.rows[tex.rows.length - 1].map((c) => [...c])); changed(true); }));
    if (tex.rows.length > 1) fs.append(button("Remove last row", () => { tex.rows.pop(); changed(true); }));
  } else if (tex.ramp !== undefined) {
    // a ramp by stops: the service makes its rows (scene.json shows them)
    fs.append(el("p", { class: "hint", text: `A ramp by stops (${(tex.ramp.stops || []).length} stops), made into rows by the service.` }));
    fs.append(row("Interpolation", selectInput([...p, "ramp", "interpolation"], ["constant", "linear"], "constant"), [...p, "ramp", "interpolation"]));
    fs.append(row("Size (texels)", numberInput([...p, "ramp", "size"], 256, { int: true, step: 1 }), [...p, "ramp", "size"]));
  } else if (tex.material !== undefined) {
    // each glTF primitive's own texture in this slot (its sampler and uv set)
    fs.append(row("Material slot", selectInput([...p, "material"], ["baseColor", "emissive"], "baseColor"), [...p, "material"]));
  } else if (tex.png !== undefined) {
    fs.append(el("p", { class: "hint", text: "A PNG texture (kept as given)." }));
  } else {
    fs.append(row("Mesh image", numberInput([...p, "mesh_image"], 0, { int: true, step: 1 }), [...p, "mesh_image"]));
  }
  fs.append(row("Filter", selectInput([...p, "filter"], ["nearest", "linear"], "nearest"), [...p, "filter"]));
  fs.append(row("Wrap", selectInput([...p, "wrap"], ["clamp", "repeat", "mirror"], "clamp"), [...p, "wrap"]));
  fs.append(row("Texel rule", selectInput([...p, "texel_rule"], ["seed", "gl"], "seed"), [...p, "texel_rule"]));
  fs.append(el("span", { class: "error", "data-error-for": locKey([...p, "rows"]) }));
  fs.append(el("span", { class: "error", "data-error-for": locKey(p) }));
  fs.append(button(`Remove texture ${t}`, () => { state.scene.textures.splice(t, 1); changed(true); }));
  return fs;
}
