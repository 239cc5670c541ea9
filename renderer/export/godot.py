"""The Godot exporters (Godot 4 `.gdshader`, Godot 3 `.shader`), both made from the scene's own
generated GLSL (renderer.shadergen) by one translation, so the two engines draw the same code:
`render_mode unshaded`, with the GX light sum done in `vertex()` or `fragment()` (the lighting
rate), so that Godot's per-light `light()` never splits the bands; the ramps as textures read
texel by texel (Godot 4: `filter_nearest, repeat_disable`; Godot 3: import flags off); the final
8-bit colour decoded to linear for ALBEDO, which Godot encodes to sRGB again on output.

A `.tres` ShaderMaterial holds the uniforms, and a script (`toonlit_lights.gd`) turns the
scene's lights into the eye-space registers of the camera drawing them every frame, so moving a
light or the camera needs no new shader."""

from __future__ import annotations

import re

from renderer.export import Export, Prepared, readme, texture_pngs
from renderer.export.threejs import uniforms

LINEAR = """
// the final 8-bit sRGB colour as the linear ALBEDO that Godot encodes back on output
vec3 toonlit_linear(vec3 c) {
    return mix(pow((c + 0.055) / 1.055, vec3(2.4)), c / 12.92, vec3(lessThanEqual(c, vec3(0.04045))));
}
"""


def _split(source: str) -> tuple[list[str], str]:
    """A stage's declarations (one a line, the functions whole) and its main body."""
    head, body = source.split("void main() {\n", 1)
    body = body.rstrip()
    assert body.endswith("}")
    return head.replace("#version 330 core\n", "").splitlines(), body[:-1]


def _attribute(version: int, name: str) -> str:
    return {
        "in_position": "VERTEX",
        "in_normal": "NORMAL",
        "in_color0": "(COLOR * 255.0)",
        "in_color1": "(COLOR * 255.0)",
        "in_uv0": "UV",
        "in_uv1": "UV2",
    }[name]


def _texture_hint(version: int) -> str:
    return " : filter_nearest, repeat_disable" if version == 4 else ""


def shader_text(prepared: Prepared, version: int) -> str:
    """The Godot shader of the scene's key: declarations made once (uniforms, varyings,
    functions), the vertex and fragment bodies in vertex() and fragment()."""
    vsrc = prepared.sources.vertex
    fsrc = prepared.sources.fragment or ""
    vhead, vbody = _split(vsrc)
    fhead, fbody = _split(fsrc)
    cull = {"back": "cull_back", "front": "cull_front", "none": "cull_disabled"}.get(
        prepared.scene.image.cull, "cull_back"
    )
    out = [
        "// toonlit: the look of a scene (README.txt says what is and is not carried)",
        "shader_type spatial;",
        f"render_mode unshaded, {cull}, depth_draw_opaque;",
        "",
    ]
    seen: set[str] = set()
    varyings: list[str] = []
    decls: list[str] = []
    text_lines: list[str] = []
    for line in [*vhead, *fhead]:
        stripped = line.strip()
        if stripped.startswith("uniform mat4 u_modelview"):
            continue  # Godot's own matrices
        if re.match(r"^in (vec\d|float) in_\w+;", stripped):
            continue  # Godot's built-in attributes
        if (
            stripped.startswith("in ")
            or stripped.startswith("out ")
            or stripped.startswith("layout(")
        ):
            for kind, name in re.findall(r"(?:in|out) (vec\d|float) (v_\w+);", stripped):
                if name not in seen:
                    seen.add(name)
                    varyings.append(f"varying {kind} {name};")
            continue
        if stripped.startswith("uniform "):
            for decl in re.findall(r"uniform [^;]+;", stripped):
                name = decl.split()[-1].rstrip(";")
                if name in seen:
                    continue
                seen.add(name)
                if decl.startswith("uniform sampler2D"):
                    decl = decl[:-1] + _texture_hint(version) + ";"
                decls.append(decl)
            continue
        text_lines.append(line)
    # functions: each definition once (the vertex and fragment stages may both hold helpers)
    functions = _dedupe_functions("\n".join(text_lines))
    # a texel by its centre through the nearest sampler, not texelFetch: Godot 3 on Mesa
    # decoded a texelFetch from sRGB whatever the texture's flags (measured: 170 read as 103),
    # as if the sampler's skip-decode state did not reach a fetch; a nearest sample at the
    # centre is the texel itself, with the texture's own state
    fetch = []
    for t in prepared.key.textures:
        i = t.index
        if f"texelFetch(u_tex{i}," in functions:
            fetch.append(
                f"vec4 toonlit_texel{i}(ivec2 i, int lod) {{\n"
                f"    return texture(u_tex{i}, (vec2(i) + 0.5) / vec2(textureSize(u_tex{i}, 0)));\n}}"
            )
            functions = functions.replace(f"texelFetch(u_tex{i},", f"toonlit_texel{i}(")
    if fetch:
        functions = "\n".join(fetch) + "\n" + functions
    out += [*decls, "", *varyings, "", functions, LINEAR]
    normal_matrix = "MODELVIEW_NORMAL_MATRIX" if version == 4 else "mat3(MODELVIEW_MATRIX)"
    vb = vbody.replace("u_modelview", "MODELVIEW_MATRIX").replace("u_normal_matrix", normal_matrix)
    vb = re.sub(r"^\s*gl_Position = .*\n", "", vb, flags=re.M)  # Godot transforms VERTEX itself
    for name in ("in_position", "in_normal", "in_color0", "in_color1", "in_uv0", "in_uv1"):
        vb = re.sub(rf"\b{name}\b", _attribute(version, name), vb)
    # Godot 3 truncates when it encodes the linear ALBEDO back to 8 bits (measured under Xvfb:
    # every level one low without it, all 256 exact with it): half a level first
    half = " + 0.5 / 255.0" if version == 3 else ""
    fb = fbody.replace(
        "o_final = prev;", f"ALBEDO = toonlit_linear(prev.rgb{half}); ALPHA = prev.a;"
    )
    if not any(b.alpha == "blend" for b in prepared.scene.batches):
        # an opaque look stays in Godot's opaque pass (written ALPHA sends a material to the
        # transparent one: no depth writes, sorted by object)
        fb = fb.replace(" ALPHA = prev.a;", "")
    out += ["void vertex() {", vb.rstrip(), "}", "", "void fragment() {", fb.rstrip(), "}", ""]
    return "\n".join(out)


def _dedupe_functions(text: str) -> str:
    """The text with every top-level function kept once, comments kept with the first."""
    out: list[str] = []
    names: set[str] = set()
    depth = 0
    skipping = False
    for line in text.splitlines():
        match = re.match(r"^(?:vec\d|float|int|void|bool|ivec\d) (\w+)\(", line)
        if depth == 0 and match:
            skipping = match.group(1) in names
            names.add(match.group(1))
        depth += line.count("{") - line.count("}")
        if not skipping:
            out.append(line)
        if depth == 0:
            skipping = False
    return "\n".join(out)


def _value(v: list[float], version: int) -> str:
    """A uniform's value in a resource: a vec3 a Vector3; a vec4 a Vector4 (Godot 4) or a
    Plane (Godot 3, whose Plane (x, y, z, d) carries four floats as given)."""
    kind = "Vector3" if len(v) == 3 else ("Vector4" if version == 4 else "Plane")
    body = ", ".join(repr(float(x)) for x in v)
    return f"{kind}({body})" if version == 4 else f"{kind}( {body} )"


def _ext(version: int, kind: str, path: str, n: int) -> str:
    """An ext_resource line, in the version's own order and quoting."""
    if version == 4:
        return f'[ext_resource type="{kind}" path="res://{path}" id="{n}"]'
    return f'[ext_resource path="res://{path}" type="{kind}" id={n}]'


def material_tres(prepared: Prepared, version: int, shader_path: str) -> str:
    """The ShaderMaterial resource: the shader, every uniform's value, the ramps."""
    key = prepared.key
    textures = [t.index for t in key.textures]
    values = uniforms(prepared)
    for i in key.lights:
        light = prepared.lights[i]
        values[f"u_A{i}"], values[f"u_K{i}"] = list(light.a), list(light.k)
        values[f"u_C{i}"] = [float(c) for c in light.color]
    param = "shader_parameter" if version == 4 else "shader_param"
    texture = "Texture2D" if version == 4 else "Texture"

    def ref(n: int) -> str:
        return f'ExtResource("{n}")' if version == 4 else f"ExtResource( {n} )"

    lines = [
        f'[gd_resource type="ShaderMaterial" load_steps={2 + len(textures)} format={version - 1}]',
        "",
        _ext(version, "Shader", shader_path, 1),
        *(
            _ext(version, texture, f"textures/texture_{t}.png", n + 2)
            for n, t in enumerate(textures)
        ),
        "",
        "[resource]",
        f"shader = {ref(1)}",
        *(f"{param}/{name} = {_value(v, version)}" for name, v in values.items()),
        *(f"{param}/u_tex{t} = {ref(n + 2)}" for n, t in enumerate(textures)),
    ]
    return "\n".join(lines) + "\n"


# Godot 3's importer: no filter, no mipmaps, no repeat, lossless, no sRGB: the texels as given
IMPORT3 = """[remap]

importer="texture"
type="StreamTexture"

[params]

compress/mode=0
flags/repeat=0
flags/filter=false
flags/mipmaps=false
flags/srgb=0
process/fix_alpha_border=false
detect_3d=false
"""


LIGHTS_GD = """# toonlit_lights.gd: set the toonlit material's light registers for the camera drawing it,
# every frame (semantics.md section 5), so lights and the camera move freely.
# Attach to the MeshInstance that uses the material; edit `lights` to move them.
extends MeshInstance__EXTENDS__

const LARGE = -1048576.0
var lights = __LIGHTS__
var used = __USED__

func _registers(light, view):
	var world = light["space"] == "world"
	var p = null
	var d = null
	if light["position"] != null:
		p = Vector3(light["position"][0], light["position"][1], light["position"][2])
		if world:
			p = view __XFORM__ p
	if light["direction"] != null:
		d = Vector3(light["direction"][0], light["direction"][1], light["direction"][2])
		if world:
			d = view.basis __XFORM__ d
	if light["kind"] == "point":
		return [p, Vector3.ZERO]
	var n = d.normalized()
	if light["kind"] == "spot":
		return [p, -n]
	if light["kind"] == "directional":
		return [n * LARGE, -n]
	var h = Vector3(-n.x, -n.y, 1.0 - n.z)
	return [n * LARGE, h.normalized() if h.length() > 1e-12 else Vector3.ZERO]

func _process(_delta):
	var camera = get_viewport().get_camera__CAMERA__()
	if camera == null:
		return
	var view = camera.global_transform.affine_inverse()
	var material = __MATERIAL__
	for i in used:
		var r = _registers(lights[i], view)
		material.set_shader__PARAM__("u_P%d" % i, r[0])
		material.set_shader__PARAM__("u_D%d" % i, r[1])
"""


def lights_script(prepared: Prepared, version: int) -> str:
    import json

    lights = [
        {
            "kind": s.kind,
            "space": s.space,
            "position": list(s.position) if s.position else None,
            "direction": list(s.direction) if s.direction else None,
        }
        for s in prepared.lights
    ]
    text = LIGHTS_GD.replace("__LIGHTS__", json.dumps(lights))
    text = text.replace("__USED__", json.dumps(list(prepared.key.lights)))
    if version == 4:
        text = (
            text.replace("__EXTENDS__", "3D").replace("__XFORM__", "*").replace("__CAMERA__", "_3d")
        )
        text = text.replace("__MATERIAL__", "get_active_material(0)").replace(
            "__PARAM__", "_parameter"
        )
    else:
        text = (
            text.replace("__EXTENDS__", "").replace("__XFORM__", "xform").replace("__CAMERA__", "")
        )
        text = text.replace("view xform p", "view.xform(p)").replace(
            "view.basis xform d", "view.basis.xform(d)"
        )
        # Godot 3.2 has no get_active_material: the override, else the surface's own
        material = "material_override if material_override else get_surface_material(0)"
        text = text.replace("__MATERIAL__", material).replace("__PARAM__", "_param")
    return text


USAGE4 = """
Godot 4: copy the folder into your project. Give a MeshInstance3D the material
`toonlit.tres` (which uses `toonlit.gdshader` and the ramps in textures/), and attach
`toonlit_lights.gd` to it: it sets the light registers for the camera every frame. Move a
light by editing the script's `lights` (kind, space, position, direction as the scene's).
"""

USAGE3 = """
Godot 3: copy the folder into your project (the textures/*.png.import files keep the ramps
unfiltered, unrepeated and without mipmaps). Give a MeshInstance the material
`toonlit.godot3.tres` (which uses `toonlit.shader`), and attach `toonlit_lights.godot3.gd`.
"""


def export(prepared: Prepared, version: int) -> Export:
    out = Export(warnings=list(prepared.warnings))
    if version == 4:
        shader = "toonlit.gdshader"
        out.files[shader] = shader_text(prepared, 4).encode()
        out.files["toonlit.tres"] = material_tres(prepared, 4, shader).encode()
        out.files["toonlit_lights.gd"] = lights_script(prepared, 4).encode()
        usage = USAGE4
    else:
        shader = "toonlit.shader"
        out.files[shader] = shader_text(prepared, 3).encode()
        out.files["toonlit.godot3.tres"] = material_tres(prepared, 3, shader).encode()
        out.files["toonlit_lights.godot3.gd"] = lights_script(prepared, 3).encode()
        usage = USAGE3
    for index, png in texture_pngs(prepared.scene, prepared.key).items():
        out.files[f"textures/texture_{index}.png"] = png
        if version == 3:
            out.files[f"textures/texture_{index}.png.import"] = IMPORT3.encode()
    carried = [
        "skinned and morphed meshes: Godot poses VERTEX and NORMAL before vertex() runs",
        "lights moved at run time (toonlit_lights.gd sets their registers each frame)",
    ]
    out.files["README.txt"] = readme(prepared, f"Godot {version}", carried, usage)
    return out
