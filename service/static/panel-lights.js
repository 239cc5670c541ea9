// Lights, channels and registers (semantics.md sections 3-5).

import { CHANNELS, DIST_FNS, KINDS, SPOT_FNS, deleteAt, getAt, locKey, setAt, state } from "./state.js";
import { button, changed, checkbox, colourInput, el, nextId, numberInput, row, selectInput, vec3Input } from "./dom.js";

function defaultLight() {
  return { kind: "point", color: [255, 255, 255, 255], position: [1.5, 1.5, 2] };
}

export function buildLights() {
  const panel = document.getElementById("lights-panel");
  panel.replaceChildren();
  if (!state.scene.lights) state.scene.lights = [{ kind: "directional", direction: [-1, -1, -1] }];
  const lights = state.scene.lights;
  lights.forEach((light, i) => {
    const p = ["lights", i];
    const fs = el("fieldset", { class: "light" }, el("legend", { text: `Light ${i}` }));
    fs.append(row("Kind", selectInput([...p, "kind"], KINDS, "point", true), [...p, "kind"]));
    fs.append(row("Space", selectInput([...p, "space"], ["world", "view"], "world"), [...p, "space"]));
    fs.append(colourInput([...p, "color"], [255, 255, 255, 255], "Colour"));
    const kind = light.kind || "point";
    if (kind === "point" || kind === "spot") {
      if (!light.position) light.position = [1.5, 1.5, 2];
      fs.append(vec3Input([...p, "position"], [1.5, 1.5, 2], "Position"));
    }
    if (kind !== "point") {
      if (!light.direction) light.direction = [-1, -1, -1];
      fs.append(vec3Input([...p, "direction"], [-1, -1, -1], "Direction"));
    }
    if (kind === "spot") {
      fs.append(row("Spot cutoff (°)", numberInput([...p, "spot", "cutoff"], 30), [...p, "spot", "cutoff"]));
      fs.append(row("Spot function", selectInput([...p, "spot", "fn"], SPOT_FNS, "off"), [...p, "spot", "fn"]));
    }
    if (kind === "spot" || kind === "point") {
      fs.append(row("Reference distance", numberInput([...p, "distance", "ref_distance"], 1), [...p, "distance", "ref_distance"]));
      fs.append(row("Reference brightness", numberInput([...p, "distance", "ref_brightness"], 0.5), [...p, "distance", "ref_brightness"]));
      fs.append(row("Distance function", selectInput([...p, "distance", "fn"], DIST_FNS, "off"), [...p, "distance", "fn"]));
    }
    if (kind === "specular") fs.append(row("Shininess", numberInput([...p, "shininess"], 16), [...p, "shininess"]));
    fs.append(el("span", { class: "error", "data-error-for": locKey(p) }));
    fs.append(button(`Remove light ${i}`, () => { removeLight(i); }));
    panel.append(fs);
  });
  panel.append(button("Add light", () => {
    lights.push(defaultLight());
    // the lit channels with a mask take the new light too: otherwise it lights nothing
    const added = lights.length - 1;
    for (const name of CHANNELS) {
      const ch = state.scene.channels?.[name];
      if (ch && ch.lighting && Array.isArray(ch.lights) && !ch.lights.includes(added)) ch.lights.push(added);
    }
    changed(true);
  }, { disabled: lights.length >= 8 }));
  panel.append(rampHint());
  panel.append(el("span", { class: "error", "data-error-for": "lights" }));
}

function removeLight(i) {
  state.scene.lights.splice(i, 1);
  for (const name of CHANNELS) {
    const ch = state.scene.channels?.[name];
    if (ch && Array.isArray(ch.lights)) ch.lights = ch.lights.filter((k) => k !== i).map((k) => (k > i ? k - 1 : k));
  }
  changed(true);
}

export function buildChannels() {
  const panel = document.getElementById("channels-panel");
  panel.replaceChildren();
  state.scene.channels = state.scene.channels || {};
  const n = (state.scene.lights || []).length;
  for (const name of CHANNELS) {
    const p = ["channels", name];
    const ch = getAt(state.scene, p) || {};
    const fs = el("fieldset", { class: "channel" }, el("legend", { text: name.toUpperCase() }));
    fs.append(row("Lighting", checkbox([...p, "lighting"], name === "color0", true), [...p, "lighting"]));
    fs.append(row("Material source", selectInput([...p, "material_source"], ["register", "vertex", "gltf"], "register"), [...p, "material_source"]));
    if ((ch.lighting ?? name === "color0")) {
      fs.append(row("Ambient source", selectInput([...p, "ambient_source"], ["register", "vertex"], "register"), [...p, "ambient_source"]));
      fs.append(row("Diffuse", selectInput([...p, "diffuse"], ["clamp", "signed", "none"], "clamp"), [...p, "diffuse"]));
      fs.append(row("Attenuation", selectInput([...p, "attenuation"], ["spot", "specular", "none"], "spot"), [...p, "attenuation"]));
      const all = !Array.isArray(ch.lights);
      const mask = el("span", { class: "mask" });
      mask.append(el("label", {}, el("input", { type: "checkbox", checked: all, on: { change: (e) => {
        if (e.target.checked) deleteAt(state.scene, [...p, "lights"]); else setAt(state.scene, [...p, "lights"], [...Array(n).keys()]);
        changed(true);
      } } }), " all"));
      for (let i = 0; i < n; i++) {
        const on = all || ch.lights.includes(i);
        mask.append(el("label", {}, el("input", { type: "checkbox", checked: on, disabled: all, "aria-label": `${name} uses light ${i}`, on: { change: (e) => {
          const cur = new Set(getAt(state.scene, [...p, "lights"]) || []);
          if (e.target.checked) cur.add(i); else cur.delete(i);
          setAt(state.scene, [...p, "lights"], [...cur].sort((a, b) => a - b));
          changed();
        } } }), ` ${i}`));
      }
      mask.id = nextId();
      fs.append(row("Lights", mask, [...p, "lights"]));
    }
    panel.append(fs);
  }
}

export function buildRegisters() {
  const panel = document.getElementById("registers-panel");
  panel.replaceChildren();
  const defaults = { material0: [255, 255, 255, 255], ambient0: [0, 0, 0, 255], material1: [255, 255, 255, 255], ambient1: [0, 0, 0, 255] };
  for (const [name, d] of Object.entries(defaults)) panel.append(colourInput(["registers", name], d, name));
}

/** One line on what drives each colour texgen's ramp coordinate (semantics.md section 6:
 * s = R/255 and t = G/255 of the pair's lit COLOR), and which lights reach it. */
export function rampHint() {
  const parts = (state.scene.texgens || []).map((tg, k) => {
    const src = tg.source || "color0";
    if (!src.startsWith("color")) return null;
    const channel = src; // COLOR0 or COLOR1
    const ch = (state.scene.channels || {})[channel] || {};
    if (ch.lighting === false) return `texgen ${k}: ${channel.toUpperCase()} is unlit, so its material's red and green alone pick the texel`;
    const lights = Array.isArray(ch.lights) ? ch.lights : (state.scene.lights || []).map((_, i) => i);
    const which = lights.length ? `light${lights.length > 1 ? "s" : ""} ${lights.join(", ")}` : "no light";
    return `texgen ${k}: s is ${channel.toUpperCase()}'s red, t its green, lit by ${which}: a light's red moves the bands, its blue does not`;
  }).filter(Boolean);
  return el("p", { class: "hint ramp-hint", text: parts.length ? parts.join("; ") + "." : "" });
}
