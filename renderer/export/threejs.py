"""The three.js exporter: an ES module `toonlit-material.js` whose `createMaterial(THREE)`
returns a ShaderMaterial (GLSL ES 3.00) with the scene's own generated GLSL (renderer.shadergen),
adapted to three's names: its attributes (position, normal, color, uv, uv1), its matrices, and
its skinning and morph chunks, so skinned and morphed meshes pose as three poses them. The ramp
textures ride in the module as DataTextures (nearest, clamp, no mipmaps, no colour-space
conversion: the shader fetches texels itself under the scene's texel rule) and beside it as PNGs.

Lights are kept as the scene gives them (kind, space, position, direction, colour and the
attenuation registers); before each draw the material turns them into the eye-space registers of
semantics.md section 5 for the camera drawing it, as toonlit does for its own camera, so moving a
light (setLight) or the camera needs no recompile."""

from __future__ import annotations

import base64
import json
import re
from typing import Any

from renderer.export import Export, Prepared, readme, texture_pngs

# three's skinning and morph chunks, in the order its own basic material includes them
POSE_PARS = (
    "#include <common>\n#include <morphtarget_pars_vertex>\n#include <skinning_pars_vertex>\n"
)
POSE_MAIN = """    #include <beginnormal_vertex>
    #include <morphinstance_vertex>
    #include <morphnormal_vertex>
    #include <skinbase_vertex>
    #include <skinnormal_vertex>
    #include <begin_vertex>
    #include <morphtarget_vertex>
    #include <skinning_vertex>
    vec3 in_position = transformed; vec3 in_normal = objectNormal;
"""
# a vertex colour attribute as the 8-bit values a pair reads (absent: opaque white)
COLOUR = """#if defined( USE_COLOR_ALPHA )
#define TOONLIT_COLOR ( color * 255.0 )
#elif defined( USE_COLOR )
#define TOONLIT_COLOR vec4( color * 255.0, 255.0 )
#else
#define TOONLIT_COLOR vec4( 255.0 )
#endif
"""


# a glTF material's colour as toonlit makes it (renderer/gltf/materials.material_colors): the
# base colour factor times COLOR_0, sRGB-encoded, rounded to 8 bits; three's GLTFLoader gives
# the factor (linear) as the material's colour and opacity, set into u_base_color
MATERIAL = """uniform vec4 u_base_color;
vec4 toonlit_material() {
    vec4 lin = u_base_color;
#if defined( USE_COLOR_ALPHA )
    lin *= color;
#elif defined( USE_COLOR )
    lin.rgb *= color;
#endif
    vec3 c = clamp(lin.rgb, 0.0, 1.0);
    vec3 enc = mix(1.055 * pow(c, vec3(1.0 / 2.4)) - 0.055, c * 12.92, vec3(lessThanEqual(c, vec3(0.0031308))));
    return floor(clamp(vec4(enc, lin.a), 0.0, 1.0) * 255.0 + 0.5);
}
"""


def vertex_shader(source: str, material_pairs: tuple[int, ...] = ()) -> str:
    """The key's vertex stage with three's inputs in place of toonlit's; `material_pairs`:
    pairs whose colour is the glTF material's (ShaderKey.linear_pairs)."""
    out = source.replace("#version 330 core\n", "")
    out = out.replace(
        "uniform mat4 u_modelview; uniform mat3 u_normal_matrix; uniform mat4 u_projection;\n",
        POSE_PARS + COLOUR + (MATERIAL if material_pairs else ""),
    )
    out = out.replace("in vec3 in_position; in vec3 in_normal;\n", "")
    locals_ = []
    colour = {p: "toonlit_material()" if p in material_pairs else "TOONLIT_COLOR" for p in (0, 1)}
    for name, value in (
        ("in_color0", colour[0]),
        ("in_color1", colour[1]),
        ("in_uv0", "uv"),
        ("in_uv1", "uv1"),
    ):
        decl = re.search(rf"^in (vec\d) {name};\n", out, re.M)
        if decl:
            out = out.replace(decl.group(0), "")
            locals_.append(f"    {decl.group(1)} {name} = {value};\n")
    if "in_position" in out.split("void main() {", 1)[1]:
        body = POSE_MAIN + "".join(locals_)
        out = out.replace("void main() {\n", "void main() {\n" + body, 1)
    out = out.replace("u_modelview", "modelViewMatrix").replace("u_projection", "projectionMatrix")
    return out.replace("u_normal_matrix", "normalMatrix")


def fragment_shader(source: str) -> str:
    return source.replace("#version 330 core\n", "")


def _f32(v: Any) -> list[float]:
    return [float(x) for x in v]


def uniforms(prepared: Prepared) -> dict[str, Any]:
    """The uniforms' starting values (the lights' eye-space registers are set before each
    draw): registers, texgen matrices, konst colours, light colours and coefficients."""
    scene, key = prepared.scene, prepared.key
    out: dict[str, Any] = {}
    for p in (0, 1):
        out[f"u_material{p}"] = _f32(scene.material[p])
        out[f"u_ambient{p}"] = _f32(scene.ambient[p])
    for k, tg in enumerate(scene.texgens):
        if k < len(key.texgens) and key.texgens[k] in ("uv0", "uv1", "normal"):
            out[f"u_tm{k}_s"], out[f"u_tm{k}_t"] = _f32(tg.matrix[0]), _f32(tg.matrix[1])
    for s, stage in enumerate(scene.stages):
        out[f"u_konst{s}"] = [c / 255.0 for c in stage.konst]
    return out


MODULE = """// toonlit-material.js: the look of a toonlit scene as a three.js ShaderMaterial.
// Generated by toonlit from the scene in SCENE (README.txt says what is and is not carried).
// import * as THREE from "three"; import { createMaterial } from "./toonlit-material.js";
// mesh.material = createMaterial(THREE);

export const SCENE = __SCENE__;
export const KEY = __KEY__;
export const LIGHTS = __LIGHTS__;  // as the scene gives them: space "world" or "view"
const USED_LIGHTS = __USED__;
const TEXTURES = __TEXTURES__;  // {index: {width, height, rgba: base64}}, row t = 0 first
const START = __UNIFORMS__;
const SIDE = __SIDE__;
const OUTLINE = __OUTLINE__;  // the scene's outline ({width, color}), or null
const POSE = __POSE__;
const MAPS = __MAPS__;  // samplers that take a glTF material's base-colour texture
const VERTEX = __VERTEX__;
const FRAGMENT = __FRAGMENT__;
const LARGE = -(2 ** 20); // a far light's distance (libogc's, semantics.md section 5)

function bytes(b64) {
  const s = atob(b64);
  const out = new Uint8Array(s.length);
  for (let i = 0; i < s.length; i++) out[i] = s.charCodeAt(i);
  return out;
}

/** A ramp as a DataTexture the shader fetches texel by texel: nearest, clamped, no mipmaps,
 * no colour-space conversion, row 0 first. */
export function rampTexture(THREE, t) {
  const tex = new THREE.DataTexture(bytes(t.rgba), t.width, t.height, THREE.RGBAFormat, THREE.UnsignedByteType);
  tex.magFilter = tex.minFilter = THREE.NearestFilter;
  tex.wrapS = tex.wrapT = THREE.ClampToEdgeWrapping;
  tex.generateMipmaps = false;
  tex.flipY = false;
  tex.unpackAlignment = 1;
  tex.colorSpace = THREE.NoColorSpace;
  tex.needsUpdate = true;
  return tex;
}

function unit(v) {
  const n = Math.hypot(v[0], v[1], v[2]);
  return n > 0 ? [v[0] / n, v[1] / n, v[2] / n] : [0, 0, 0];
}

/** A light's P and D registers in the eye space of `view` (a Matrix4, world -> eye), as
 * toonlit's presets make them (semantics.md section 5). */
export function lightRegisters(light, view) {
  const e = view.elements; // column-major
  const point = (p) => [e[0] * p[0] + e[4] * p[1] + e[8] * p[2] + e[12], e[1] * p[0] + e[5] * p[1] + e[9] * p[2] + e[13], e[2] * p[0] + e[6] * p[1] + e[10] * p[2] + e[14]];
  const vector = (d) => [e[0] * d[0] + e[4] * d[1] + e[8] * d[2], e[1] * d[0] + e[5] * d[1] + e[9] * d[2], e[2] * d[0] + e[6] * d[1] + e[10] * d[2]];
  const world = light.space === "world";
  const p = light.position ? (world ? point(light.position) : light.position) : null;
  const d = light.direction ? (world ? vector(light.direction) : light.direction) : null;
  if (light.kind === "point") return { P: p, D: [0, 0, 0] };
  const n = unit(d);
  const reverse = [-n[0], -n[1], -n[2]];
  if (light.kind === "spot") return { P: p, D: reverse };
  const far = [LARGE * n[0], LARGE * n[1], LARGE * n[2]];
  if (light.kind === "directional") return { P: far, D: reverse };
  const h = [-n[0], -n[1], 1 - n[2]]; // specular: the half-angle vector, viewer on +z
  const hn = Math.hypot(h[0], h[1], h[2]);
  return { P: far, D: hn > 1e-12 ? [h[0] / hn, h[1] / hn, h[2] / hn] : [0, 0, 0] };
}

/** The material: the scene's channels, lights, texgens and stages in its tier's arithmetic.
 * options.lights: light specs in place of the scene's (as LIGHTS holds them). */
export function createMaterial(THREE, options = {}) {
  const uniforms = {};
  for (const [name, v] of Object.entries(START)) {
    uniforms[name] = { value: v.length === 4 ? new THREE.Vector4(...v) : new THREE.Vector3(...v) };
  }
  for (const [index, t] of Object.entries(TEXTURES)) uniforms[`u_tex${index}`] = { value: rampTexture(THREE, t) };
  // a glTF material (three's GLTFLoader's): its base colour, opacity and base-colour map
  const from = options.material || null;
  const white = () => rampTexture(THREE, { width: 1, height: 1, rgba: "/////w==" });
  for (const index of MAPS) uniforms[`u_tex${index}`] = { value: (from && from.map) || white() };
  const base = from ? [from.color.r, from.color.g, from.color.b, from.opacity ?? 1] : [1, 1, 1, 1];
  uniforms.u_base_color = { value: new THREE.Vector4(...base) };
  const lights = JSON.parse(JSON.stringify(options.lights || LIGHTS));
  for (const i of USED_LIGHTS) {
    const l = lights[i];
    uniforms[`u_P${i}`] = { value: new THREE.Vector3() };
    uniforms[`u_D${i}`] = { value: new THREE.Vector3() };
    uniforms[`u_A${i}`] = { value: new THREE.Vector3(...l.a) };
    uniforms[`u_K${i}`] = { value: new THREE.Vector3(...l.k) };
    uniforms[`u_C${i}`] = { value: new THREE.Vector4(...l.color) };
  }
  const material = new THREE.ShaderMaterial({
    glslVersion: THREE.GLSL3,
    vertexShader: VERTEX,
    fragmentShader: FRAGMENT,
    uniforms,
    side: from ? from.side : SIDE === "none" ? THREE.DoubleSide : SIDE === "front" ? THREE.BackSide : THREE.FrontSide,
    vertexColors: !!(options.vertexColors ?? (from && from.vertexColors)),
  });
  material.name = "toonlit";
  material.userData.toonlit = { lights };
  // the eye-space registers of the camera drawing it, before every draw
  material.onBeforeRender = (renderer, scene, camera) => updateLights(material, camera.matrixWorldInverse);
  return material;
}

/** Every mesh under `object` (a loaded glTF scene) drawn with the look, each material its
 * own copy with its glTF base colour and texture; returns how many meshes. */
export function applyTo(THREE, object, options = {}) {
  let n = 0;
  object.traverse((o) => {
    if (!o.isMesh) return;
    const one = (m) => createMaterial(THREE, { ...options, material: m, vertexColors: m.vertexColors });
    o.material = Array.isArray(o.material) ? o.material.map(one) : one(o.material);
    n++;
  });
  return n;
}

/** Set the material's light registers for a world -> eye matrix (onBeforeRender does). */
export function updateLights(material, view) {
  const { lights } = material.userData.toonlit;
  for (const i of USED_LIGHTS) {
    const { P, D } = lightRegisters(lights[i], view);
    material.uniforms[`u_P${i}`].value.set(...P);
    material.uniforms[`u_D${i}`].value.set(...D);
  }
}

/** Move or recolour light i at run time: {position, direction, color, space}, as the scene's
 * lights[i] fields. */
export function setLight(material, i, fields) {
  const light = material.userData.toonlit.lights[i];
  Object.assign(light, JSON.parse(JSON.stringify(fields)));
  if (fields.color && material.uniforms[`u_C${i}`]) material.uniforms[`u_C${i}`].value.set(...fields.color);
}

// the inverted hull (renderer/gl/outline/hull.py): back faces pushed out along their normals
// in clip space by the outline's width in pixels, drawn in the ink colour
const OUTLINE_VS = `#include <common>
#include <morphtarget_pars_vertex>
#include <skinning_pars_vertex>
uniform vec2 u_px;
void main() {
${POSE}
    vec4 clip = projectionMatrix * (modelViewMatrix * vec4(transformed, 1.0));
    vec2 dir = (projectionMatrix * vec4(normalMatrix * objectNormal, 0.0)).xy;
    float len = length(dir);
    if (len > 1e-12) clip.xy += dir / len * u_px * clip.w;
    gl_Position = clip;
}`;
const OUTLINE_FS = `uniform vec4 u_ink;
layout(location = 0) out vec4 o_ink;
void main() { o_ink = u_ink; }`;

/** The look's outline as an inverted-hull material (null when the scene has none and
 * options give no width): `{width, color}` override the scene's. A hard-edged mesh wants
 * smooth normals for its hull (toonlit welds them by position), or the hull opens at edges. */
export function createOutline(THREE, options = {}) {
  const o = { ...(OUTLINE || {}), ...options };
  if (!o.width) return null;
  const px = new THREE.Vector2();
  const material = new THREE.ShaderMaterial({
    glslVersion: THREE.GLSL3,
    vertexShader: OUTLINE_VS,
    fragmentShader: OUTLINE_FS,
    side: THREE.BackSide,
    uniforms: { u_px: { value: px }, u_ink: { value: new THREE.Vector4(...o.color.map((c) => c / 255)) } },
  });
  material.name = "toonlit outline";
  const size = new THREE.Vector2();
  material.onBeforeRender = (renderer) => {
    renderer.getDrawingBufferSize(size);
    px.set((2 * o.width) / size.x, (2 * o.width) / size.y);
  };
  return material;
}

/** Every mesh under `object` gets an outline: a copy of it (sharing its geometry and, when
 * skinned, its skeleton) drawn with createOutline's material; returns how many. */
export function applyOutline(THREE, object, options = {}) {
  const meshes = [];
  object.traverse((o) => { if (o.isMesh && o.material && o.material.name !== "toonlit outline") meshes.push(o); });
  for (const mesh of meshes) {
    const material = createOutline(THREE, options);
    if (!material) return 0;
    const hull = mesh.clone();
    hull.material = material;
    hull.name = `${mesh.name} outline`;
    mesh.parent.add(hull);
    hull.position.copy(mesh.position);
    hull.quaternion.copy(mesh.quaternion);
    hull.scale.copy(mesh.scale);
  }
  return meshes.length;
}

function byte(c, intensity) {
  // three's colours are linear; a GX light colour is the 8-bit value (sRGB)
  const hex = c.clone().multiplyScalar(Math.min(1, intensity)).getHex();
  return [(hex >> 16) & 255, (hex >> 8) & 255, hex & 255, 255];
}

/** Fill the material's lights from three's own: the scene's DirectionalLight, PointLight and
 * SpotLight objects in order, into the scene's light slots (kind, world position and
 * direction, colour x intensity; spots as a cos cone at their angle, no distance fall-off). */
export function fromThreeLights(material, scene) {
  const found = [];
  scene.updateMatrixWorld(true);
  scene.traverse((o) => { if (o.isDirectionalLight || o.isPointLight || o.isSpotLight) found.push(o); });
  const lights = material.userData.toonlit.lights;
  found.slice(0, lights.length).forEach((o, i) => {
    const pos = o.getWorldPosition(new o.position.constructor());
    const spec = { space: "world", color: byte(o.color, o.intensity) };
    if (o.isDirectionalLight || o.isSpotLight) {
      const target = o.target.getWorldPosition(new o.position.constructor());
      spec.direction = [target.x - pos.x, target.y - pos.y, target.z - pos.z];
    }
    if (!o.isDirectionalLight) spec.position = [pos.x, pos.y, pos.z];
    if (o.isSpotLight) {
      const cr = Math.cos(o.angle);
      spec.a = [-cr / (1 - cr), 1 / (1 - cr), 0]; // the cos preset at the cone's angle
    }
    setLight(material, i, spec);
    if (spec.a && material.uniforms[`u_A${i}`]) material.uniforms[`u_A${i}`].value.set(...spec.a);
  });
  return found.length;
}
"""


def module(prepared: Prepared) -> str:
    scene, key = prepared.scene, prepared.key
    textures = {
        t.index: {
            "width": scene.textures[t.index].width,
            "height": scene.textures[t.index].height,
            "rgba": base64.b64encode(scene.textures[t.index].texels.tobytes()).decode(),
        }
        for t in key.textures
        if not t.filter.endswith("+srgb")
    }
    # the glTF material's base-colour texture: the engine's own (its loader's map)
    material_maps = [t.index for t in key.textures if t.filter.endswith("+srgb")]
    lights = [
        {
            "kind": spec.kind,
            "space": spec.space,
            "position": list(spec.position) if spec.position else None,
            "direction": list(spec.direction) if spec.direction else None,
            "color": list(spec.color),
            "a": list(spec.a),
            "k": list(spec.k),
        }
        for spec in prepared.lights
    ]
    parts = {
        "__SCENE__": json.dumps(prepared.document),
        "__KEY__": json.dumps(json.loads(key.canonical())),
        "__LIGHTS__": json.dumps(lights),
        "__USED__": json.dumps(list(key.lights)),
        "__TEXTURES__": json.dumps(textures),
        "__UNIFORMS__": json.dumps(uniforms(prepared)),
        "__SIDE__": json.dumps(scene.image.cull),
        "__OUTLINE__": json.dumps(
            {"width": scene.outline.width, "color": list(scene.outline.color)}
            if scene.outline is not None
            else None
        ),
        "__POSE__": json.dumps(
            POSE_MAIN.replace(
                "    vec3 in_position = transformed; vec3 in_normal = objectNormal;\n", ""
            )
        ),
        "__MAPS__": json.dumps(material_maps),
        "__VERTEX__": json.dumps(vertex_shader(prepared.sources.vertex, key.linear_pairs)),
        "__FRAGMENT__": json.dumps(fragment_shader(prepared.sources.fragment or "")),
    }
    text = MODULE
    for name, value in parts.items():
        text = text.replace(name, value)
    return text


USAGE = """
three.js (r150 or later; tested with r187):

    import * as THREE from "three";
    import { applyTo, createMaterial, fromThreeLights, setLight } from "./toonlit-material.js";
    const material = createMaterial(THREE);
    mesh.material = material;          // a SkinnedMesh poses as three poses it
    fromThreeLights(material, scene);  // or setLight(material, 0, {direction: [1, -1, -1]})
    applyTo(THREE, gltf.scene);        // a loaded glTF: each material's own colour and map
    applyOutline(THREE, gltf.scene);   // the look's outline, as an inverted hull

The ramps are in the module as DataTextures and beside it as textures/*.png.
"""


def export(prepared: Prepared) -> Export:
    out = Export(warnings=list(prepared.warnings))
    out.files["toonlit-material.js"] = module(prepared).encode()
    for index, png in texture_pngs(prepared.scene, prepared.key).items():
        out.files[f"textures/texture_{index}.png"] = png
    carried = [
        "skinning and morph targets (three's own chunks)",
        "lights moved at run time",
        "the outline as an inverted hull (createOutline, applyOutline), whatever method the "
        "scene names",
    ]
    out.files["README.txt"] = readme(prepared, "three.js", carried, USAGE)
    return out
