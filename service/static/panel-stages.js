// Combine stages, op by op (semantics.md section 8).

import { COLOUR_ONLY_INPUTS, FROM_PRESET, PRESETS, STAGE_INPUTS, deleteAt, getAt, locKey, setAt, state } from "./state.js";
import { button, changed, colourInput, el, numberInput, row, selectInput } from "./dom.js";

export function buildStages() {
  const panel = document.getElementById("stages-panel");
  panel.replaceChildren();
  state.scene.stages = state.scene.stages || [];
  state.scene.stages.forEach((st, s) => {
    const p = ["stages", s];
    const fs = el("fieldset", {}, el("legend", { text: `Stage ${s}` }));
    fs.append(row("Preset", selectInput([...p, "preset"], PRESETS, "modulate", true), [...p, "preset"]));
    fs.append(row("Texgen", numberInput([...p, "texgen"], 0, { int: true, step: 1 }), [...p, "texgen"]));
    fs.append(row("Texture", numberInput([...p, "texture"], 0, { int: true, step: 1 }), [...p, "texture"]));
    fs.append(row("Raster", selectInput([...p, "raster"], ["pair0", "pair1", "none"], "pair0"), [...p, "raster"]));
    fs.append(opEditor(p, "color"), opEditor(p, "alpha"));
    fs.append(colourInput([...p, "konst"], [255, 255, 255, 255], "Konst"));
    fs.append(el("span", { class: "error", "data-error-for": locKey(p) }));
    fs.append(button(`Remove stage ${s}`, () => { state.scene.stages.splice(s, 1); changed(true); }));
    panel.append(fs);
  });
  panel.append(el("p", { class: "hint", text: "Each op: out = clamp(scale × (d + (1−c)·a + c·b + bias), 0, 1). A field at (preset) takes the preset's value." }));
  panel.append(button("Add stage", () => { state.scene.stages.push({ preset: "modulate" }); changed(true); }, { disabled: state.scene.stages.length >= 8 }));
  panel.append(el("span", { class: "error", "data-error-for": "stages" }));
}

/** One field of a stage op: "(preset)" leaves it to the preset (an explicit op overrides the
 * preset field by field), and an op with no field left is dropped. */
function opField(path, options, label) {
  const v = getAt(state.scene, path);
  const shown = v === undefined || v === null ? FROM_PRESET : String(v);
  const numeric = typeof options[0] === "number";
  // name the preset's value beside "(preset)": ["stages", s, "color", field]
  const stage = getAt(state.scene, path.slice(0, 2)) || {};
  const given = getAt(state.presets, [stage.preset || "modulate", path[2], path[3]]);
  const fromPreset = given === undefined ? FROM_PRESET : `(preset: ${given})`;
  const sel = el("select", { "data-loc": locKey(path), on: { change: (e) => {
    if (e.target.value === FROM_PRESET) {
      deleteAt(state.scene, path);
      const op = getAt(state.scene, path.slice(0, -1));
      if (op && Object.keys(op).length === 0) deleteAt(state.scene, path.slice(0, -1));
    } else {
      setAt(state.scene, path, numeric ? Number(e.target.value) : e.target.value);
    }
    changed(true);
  } } }, el("option", { value: FROM_PRESET, text: fromPreset, selected: shown === FROM_PRESET }),
  ...options.map((o) => el("option", { value: String(o), text: String(o), selected: String(o) === shown })));
  return row(label, sel, path);
}

function opEditor(p, which) {
  const name = which === "color" ? "Colour" : "Alpha";
  const op = getAt(state.scene, [...p, which]);
  const box = el("details", { class: "op", open: op ? true : undefined },
    el("summary", { text: `${name} op${op ? "" : " (the preset's)"}` }));
  const inputs = which === "color" ? [...STAGE_INPUTS, ...COLOUR_ONLY_INPUTS] : STAGE_INPUTS;
  for (const f of ["a", "b", "c", "d"]) box.append(opField([...p, which, f], inputs, `${name} ${f}`));
  box.append(opField([...p, which, "bias"], [0, 0.5, -0.5], `${name} bias`));
  box.append(opField([...p, which, "scale"], [0.5, 1, 2, 4], `${name} scale`));
  box.append(el("span", { class: "error", "data-error-for": locKey([...p, which]) }));
  return box;
}
