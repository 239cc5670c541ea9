"""Shader generation: scene state -> canonical key -> GLSL.

The key holds only what changes the generated code (Dolphin's UID pass, design/architecture.md):
a field that cannot change the code is zeroed, so equal programs share a key, and continuous
values (colours, registers, coefficients, positions, matrices) are uniforms, so moving a light or
recolouring a ramp never recompiles. GLSL is generated from the key alone and holds code only for
the enabled channels, the lights in their masks, the texgens in use and the stages present.

No GL import here.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import asdict, dataclass

from renderer.scene import CHANNELS, Light, Scene, sampled_texgens

IMAGES = ("final", "color0", "alpha0", "color1", "alpha1", "texcoord0", "texel0")


@dataclass(frozen=True)
class ChannelKey:
    lighting: bool
    material_source: str
    ambient_source: str = ""  # zeroed when lighting is off
    lights: tuple[int, ...] = ()
    diffuse: str = ""
    attenuation: str = ""


@dataclass(frozen=True)
class TextureKey:
    index: int
    filter: str
    wrap: str
    texel_rule: str  # zeroed in fast accuracy, which uses the GPU sampler


@dataclass(frozen=True)
class StageKey:
    texgen: int  # -1: samples no texture
    texture: int
    raster: str
    color: tuple[str, str, str, str, float, float]
    alpha: tuple[str, str, str, str, float, float]


@dataclass(frozen=True)
class ShadowKey:
    light: int
    lens: str  # "ortho" (a directional or specular light) or "perspective" (point, spot)
    pcf: int  # the kernel's side: 1, 3 or 5


@dataclass(frozen=True)
class ShaderKey:
    channels: tuple[ChannelKey, ChannelKey, ChannelKey, ChannelKey]
    texgens: tuple[str, ...]
    textures: tuple[TextureKey, ...]
    stages: tuple[StageKey, ...]
    accuracy: str
    lighting_rate: str
    attributes: tuple[str, ...]  # vertex attributes the code reads beyond position and normal
    images: tuple[str, ...]
    alpha_test: bool = False  # glTF alphaMode MASK: discard below u_alpha_cutoff
    outline: bool = False  # the final image's pass draws the inverted hull after the scene
    linear_pairs: tuple[int, ...] = ()  # pairs interpolated in linear light (glTF colour)
    shadows: tuple[ShadowKey, ...] = ()  # lit lights with a depth map (pixel rate only)

    @functools.lru_cache(maxsize=256)  # noqa: B019 - keys are small, frozen and few
    def canonical(self) -> str:
        fields = asdict(self)
        for name in ("alpha_test", "outline", "linear_pairs", "shadows"):
            if not fields[name]:
                del fields[name]  # keys without them read as they always have
        return json.dumps(fields, sort_keys=True, separators=(",", ":"))

    def digest(self) -> str:
        return hashlib.sha256(self.canonical().encode()).hexdigest()[:16]

    @property
    def lights(self) -> tuple[int, ...]:
        """Every light some lit channel uses, ascending."""
        return tuple(sorted({i for c in self.channels if c.lighting for i in c.lights}))

    @property
    def uber(self) -> bool:
        return self.channels[0] == UBER


UBER = ChannelKey(False, "uber")


def make_key(
    scene: Scene,
    images: tuple[str, ...] | None = None,
    *,
    uber: bool = False,
    capture: bool = False,
) -> ShaderKey:
    """The canonical key of the scene's program. `uber` (a host setting) asks for the
    ubershader's key instead: every channel field becomes a run-time uniform. `capture` asks
    for the vertex-rate program whose transform feedback fills the dump (pixel rate too): no
    images, and every texgen, since the dump holds all their coordinates."""
    if capture:
        images, rate = (), "vertex"
    else:
        rate = scene.lighting_rate
    channels = []
    for ch in scene.channels:
        if uber:
            channels.append(UBER)
        elif ch.lighting:
            channels.append(
                ChannelKey(
                    True,
                    ch.material_source,
                    ch.ambient_source,
                    ch.lights,
                    ch.diffuse,
                    ch.attenuation,
                )
            )
        else:
            channels.append(ChannelKey(False, ch.material_source))
    fast = scene.accuracy == "fast"
    sampled = sorted({s.texture for s in scene.stages if s.texture is not None})
    textures = tuple(
        TextureKey(
            t,
            # "+srgb": a glTF material texture, sampled by the GPU from an sRGB texture with
            # mipmaps (renderer.scene.Texture.min_filter)
            scene.textures[t].filter + ("+srgb" if scene.textures[t].min_filter else ""),
            # "s" or, where t wraps otherwise (a glTF sampler's wrapT), "s,t"
            ",".join(dict.fromkeys(scene.textures[t].wraps)),
            "" if fast else scene.textures[t].texel_rule,
        )
        for t in sampled
    )
    stages = tuple(
        StageKey(
            -1 if s.texgen is None else s.texgen,
            -1 if s.texture is None else s.texture,
            s.raster,
            (s.color.a, s.color.b, s.color.c, s.color.d, s.color.bias, s.color.scale),
            (s.alpha.a, s.alpha.b, s.alpha.c, s.alpha.d, s.alpha.bias, s.alpha.scale),
        )
        for s in scene.stages
    )
    wanted = scene.outputs.images if images is None else images
    wanted = tuple(i for i in IMAGES if i in wanted)
    # a texgen no stage samples through, and no image shows, cannot change the image: its
    # source is zeroed, so it costs no code and no recompile (the capture program keeps all)
    in_use = set(sampled_texgens(scene))
    if "texcoord0" in wanted:
        in_use.add(0)
    sources = [t.source if capture or k in in_use else "" for k, t in enumerate(scene.texgens)]
    while sources and not sources[-1]:
        sources.pop()  # trailing unused texgens: no index to keep
    texgens = tuple(sources)
    mesh = scene.mesh
    attributes = []
    vertex_pairs = {
        c // 2
        for c, ch in enumerate(channels)
        if ch.material_source == "vertex" or ch.ambient_source == "vertex"
    }
    if uber:
        vertex_pairs = {0, 1}  # the ubershader reads vertex colours whenever they exist
    if scene.accuracy != "reference":
        # pair 0 reads COLOR_0; pair 1 reads COLOR_1 if present, else COLOR_0 (semantics.md 2)
        if 0 in vertex_pairs and mesh.colors0 is not None:
            attributes.append("color0")
        if (
            1 in vertex_pairs
            and (mesh.colors1 if mesh.colors1 is not None else mesh.colors0) is not None
        ):
            attributes.append("color1")
        if "uv0" in texgens and mesh.uv0 is not None:
            attributes.append("uv0")
        if "uv1" in texgens and mesh.uv1 is not None:
            attributes.append("uv1")
    lit = {i for c in channels if c.lighting for i in c.lights}
    shadows = tuple(
        ShadowKey(i, shadow_lens(light), light.shadows.pcf)
        for i, light in enumerate(scene.lights)
        if light.shadows is not None and i in lit
    )
    if rate != "pixel" or uber or scene.accuracy == "reference":
        # a shadow is a per-pixel term; the reference tier reads the map on the CPU
        shadows = ()
    return ShaderKey(
        channels=(channels[0], channels[1], channels[2], channels[3]),
        texgens=texgens,
        textures=textures,
        stages=stages,
        accuracy=scene.accuracy,
        lighting_rate=rate,
        attributes=tuple(attributes),
        images=wanted,
        # the vertex rate interpolates the lit pair, the pixel rate the material colour that
        # each fragment is lit with
        linear_pairs=scene.linear_pairs if not uber else (),
        shadows=shadows,
        alpha_test=scene.alpha_cutoff is not None and bool(wanted),
        # the hull writes the final image only: it is drawn in that image's own pass
        outline=(
            scene.outline is not None
            and wanted == ("final",)
            and not (scene.accuracy == "reference" and scene.lighting_rate == "pixel")
        ),
    )


def shadow_lens(light: Light) -> str:
    """A far light (directional, specular) casts along parallel rays: an orthographic map; a
    point or spot light from its position: a perspective one."""
    return "ortho" if light.kind in ("directional", "specular") else "perspective"


def used_texgens(key: ShaderKey) -> list[int]:
    """The texgens the key's program computes (the others were zeroed by make_key)."""
    return [k for k, src in enumerate(key.texgens) if src]


# ----------------------------------------------------------------------------------- GLSL pieces

HEADER = "#version 330 core\n"

HELPERS = """
float safe_div(float num, float den) {
    // semantics.md section 4: |den| < 1e-20 gives 1 where the numerator is positive, else 0
    return abs(den) < 1e-20 ? (num > 0.0 ? 1.0 : 0.0) : num / den;
}
"""

HARDWARE_CHANNEL = """
// semantics.md section 3: T is the light sum in units of 1/255 (never divided first),
// S8 = floor(clamp(T, -255, 255) + 0.5), Lq = clamp(A + S8), (M*(Lq+(Lq>>7)))>>8.
// In float, exactly: M, A and Lq are whole numbers, M*(Lq+1) <= 65280 < 2^24, Lq >> 7 is
// step(128, Lq) and >> 8 is floor(x / 256) (a power of two). Float keeps the compile short.
vec3 channel3(vec3 M, vec3 A, vec3 total) {
    vec3 Lq = clamp(A + floor(clamp(total, -255.0, 255.0) + 0.5), 0.0, 255.0);
    return floor(M * (Lq + step(128.0, Lq)) / 256.0);
}
float channel1(float M, float A, float total) {
    float Lq = clamp(A + floor(clamp(total, -255.0, 255.0) + 0.5), 0.0, 255.0);
    return floor(M * (Lq + step(128.0, Lq)) / 256.0);
}
"""

FAST_CHANNEL = """
vec3 channel3(vec3 M, vec3 A, vec3 total) {
    return M / 255.0 * clamp(A / 255.0 + clamp(total, -1.0, 1.0), 0.0, 1.0);
}
float channel1(float M, float A, float total) {
    return M / 255.0 * clamp(A / 255.0 + clamp(total, -1.0, 1.0), 0.0, 1.0);
}
"""

WRAP_HELPERS = {
    "imod": "int imod(int a, int n) { return a - n * int(floor(float(a) / float(n))); }",
    "clamp": "int wrap_clamp(int i, int n) { return clamp(i, 0, n - 1); }",
    "repeat": "int wrap_repeat(int i, int n) { return imod(i, n); }",
    "mirror": "int wrap_mirror(int i, int n) { int p = imod(i, 2 * n); return p < n ? p : 2 * n - 1 - p; }",
}


def _wrap_helpers(key: ShaderKey) -> list[str]:
    """Only the wrap functions the key's textures use (semantics.md section 7)."""
    used = {w for t in key.textures for w in wraps(t)}
    names = (["imod"] if used & {"repeat", "mirror"} else []) + [
        w for w in ("clamp", "repeat", "mirror") if w in used
    ]
    return [WRAP_HELPERS[n] for n in names]


def _f(x: float) -> str:
    s = repr(float(x))
    return s if ("." in s or "e" in s) else s + ".0"


def _light_uniforms(lights: tuple[int, ...]) -> list[str]:
    out: list[str] = []
    for i in lights:
        out.append(
            f"uniform vec3 u_P{i}; uniform vec3 u_D{i}; uniform vec3 u_A{i}; uniform vec3 u_K{i}; uniform vec4 u_C{i};"
        )
    return out


def _attenuation(i: int, fn: str) -> tuple[str, str]:
    """(attenuation, x) expressions for spot or specular attenuation of light i."""
    if fn == "spot":
        x = f"max(dot(L{i}, u_D{i}), 0.0)"
        den = f"u_K{i}.x + u_K{i}.y * d{i} + u_K{i}.z * d{i} * d{i}"
    else:  # specular: the same quadratic in x above and below; distance unused
        x = f"(NL{i} > 0.0 ? max(dot(N, u_D{i}), 0.0) : 0.0)"
        den = f"u_K{i}.x + u_K{i}.y * x + u_K{i}.z * x * x"
    return f"safe_div(max(u_A{i}.x + u_A{i}.y * x + u_A{i}.z * x * x, 0.0), {den})", x


def lighting_function(key: ShaderKey) -> str:
    """`void lighting(v, N, vc0, vc1, out pair0, out pair1)`: semantics.md sections 3-4 for the
    enabled channels only. Pairs are 8-bit values (hardware) or floats in [0, 1] (fast)."""
    hw = key.accuracy != "fast"
    lines = [
        "void lighting(vec3 v, vec3 N, vec4 vc0, vec4 vc1, out vec4 pair0, out vec4 pair1) {",
    ]
    for i in key.lights:
        # semantics.md section 4: a vertex on the light uses the normal, with d = 0
        lines += [
            f"    vec3 Lr{i} = u_P{i} - v; float sq{i} = dot(Lr{i}, Lr{i}); bool on{i} = sq{i} < 1e-24;",
            f"    float d{i} = on{i} ? 0.0 : sqrt(sq{i});",
            f"    vec3 L{i} = on{i} ? N : Lr{i} / d{i};",
            f"    float NL{i} = dot(N, L{i});",
        ]
    shadowed = {sk.light for sk in key.shadows}
    for i in key.lights:
        if i in shadowed:
            lines.append(f"    float sh{i} = shadow{i}(v, NL{i});")
    for c, ch in enumerate(key.channels):
        name = CHANNELS[c]
        pair = c // 2
        alpha = c % 2 == 1
        sw = ".a" if alpha else ".rgb"
        typ = "float" if alpha else "vec3"
        msrc = f"vc{pair}{sw}" if ch.material_source == "vertex" else f"u_material{pair}{sw}"
        target = f"pair{pair}{sw}"
        if not ch.lighting:
            # the material passes through untouched (seed [0075])
            lines.append(f"    // {name.upper()}: lighting off")
            lines.append(f"    {target} = {msrc}{' / 255.0' if not hw else ''};")
            continue
        asrc = f"vc{pair}{sw}" if ch.ambient_source == "vertex" else f"u_ambient{pair}{sw}"
        lines.append(
            f"    // {name.upper()}: lights {list(ch.lights)}, diffuse {ch.diffuse}, attenuation {ch.attenuation}"
        )
        lines.append(f"    {typ} sum_{name} = {typ}(0.0);")
        for i in ch.lights:
            dif = {"none": "1.0", "signed": f"NL{i}", "clamp": f"max(NL{i}, 0.0)"}[ch.diffuse]
            if i in shadowed:
                dif = f"({dif} * sh{i})"  # the light's diffuse term times its shadow term
            if ch.attenuation == "none":
                att_lines = ["float att = 1.0;"]
            else:
                att, x = _attenuation(i, ch.attenuation)
                att_lines = [f"float x = {x};", f"float att = {att};"]
            lines.append(
                "    { "
                + " ".join(att_lines)
                + f" sum_{name} += att * {dif} * u_C{i}{sw}{'' if hw else ' / 255.0'}; }}"
            )
        fn = "channel1" if alpha else "channel3"
        lines.append(f"    {target} = {fn}({msrc}, {asrc}, sum_{name});")
    lines.append("}")
    return "\n".join(lines) + "\n"


UBER_LIGHTING = """
// Ubershader: all 8 lights in all 4 channels, chosen at run time from uniforms.
uniform int u_lighting[4]; uniform int u_mask[4]; uniform int u_diffuse[4]; uniform int u_atten[4];
uniform int u_matsrc[4]; uniform int u_ambsrc[4];
uniform vec3 u_LP[8]; uniform vec3 u_LD[8]; uniform vec3 u_LA[8]; uniform vec3 u_LK[8];
uniform vec4 u_LC[8];
vec4 light_sum(int c, vec3 v, vec3 N) {
    vec4 total = vec4(0.0);
    for (int i = 0; i < 8; i++) {
        if (((u_mask[c] >> i) & 1) == 0) continue;
        vec3 Lr = u_LP[i] - v; float sq = dot(Lr, Lr); bool on = sq < 1e-24;
        float d = on ? 0.0 : sqrt(sq);
        vec3 L = on ? N : Lr / d;
        float NL = dot(N, L);
        float dif = u_diffuse[c] == 0 ? 1.0 : (u_diffuse[c] == 1 ? NL : max(NL, 0.0));
        float att = 1.0;
        if (u_atten[c] == 1) {
            float x = max(dot(L, u_LD[i]), 0.0);
            att = safe_div(max(u_LA[i].x + u_LA[i].y * x + u_LA[i].z * x * x, 0.0),
                           u_LK[i].x + u_LK[i].y * d + u_LK[i].z * d * d);
        } else if (u_atten[c] == 2) {
            float x = (NL > 0.0 ? max(dot(N, u_LD[i]), 0.0) : 0.0);
            att = safe_div(max(u_LA[i].x + u_LA[i].y * x + u_LA[i].z * x * x, 0.0),
                           u_LK[i].x + u_LK[i].y * x + u_LK[i].z * x * x);
        }
        total += att * dif * u_LC[i] TSCALE;
    }
    return total;
}
void lighting(vec3 v, vec3 N, vec4 vc0, vec4 vc1, out vec4 pair0, out vec4 pair1) {
    vec4 out_[2];
    for (int c = 0; c < 4; c++) {
        int p = c / 2;
        vec4 vc = p == 0 ? vc0 : vc1;
        vec4 M = u_matsrc[c] == 1 ? vc : (p == 0 ? u_material0 : u_material1);
        vec4 A = u_ambsrc[c] == 1 ? vc : (p == 0 ? u_ambient0 : u_ambient1);
        vec4 res;
        if (u_lighting[c] == 0) {
            res = M SCALE;
        } else {
            vec4 total = light_sum(c, v, N);
            res = vec4(channel3(M.rgb, A.rgb, total.rgb), channel1(M.a, A.a, total.a));
        }
        if (c % 2 == 0) out_[p].rgb = res.rgb; else out_[p].a = res.a;
    }
    pair0 = out_[0]; pair1 = out_[1];
}
"""


def shadow_function(sk: ShadowKey) -> str:
    """`float shadow<i>(v, NL)`: the share of the PCF kernel's taps of light i's depth map that
    see the light at eye-space v (renderer/gl/shadows.py holds the rule and its numpy twin)."""
    i, r = sk.light, sk.pcf // 2
    lines = [
        f"uniform sampler2D u_shadow{i}; uniform mat4 u_shadow_frame{i}; uniform vec3 u_shadow_lens{i};",
        f"uniform vec2 u_shadow_depth{i};",
        f"float shadow{i}_depth(ivec2 t) {{  // the stored window depth as a depth along the rays",
        f"    float w = texelFetch(u_shadow{i}, t, 0).r;",
        f"    return {'w * u_shadow_depth' + str(i) + '.x' if sk.lens == 'ortho' else f'u_shadow_depth{i}.y / (2.0 * w - 1.0 - u_shadow_depth{i}.x)'};",
        "}",
        f"float shadow{i}(vec3 v, float NL) {{",
        f"    vec4 q = u_shadow_frame{i} * vec4(v, 1.0);  // the light's frame: depth along z",
    ]
    if sk.lens == "ortho":
        lines.append(
            f"    vec2 uv = q.xy * u_shadow_lens{i}.x + 0.5; float texel = u_shadow_lens{i}.y;"
        )
    else:
        lines.append("    if (q.z <= 0.0) return 1.0;  // behind the light: outside its map")
        lines.append(
            f"    vec2 uv = q.xy / q.z * u_shadow_lens{i}.x + 0.5; float texel = q.z * u_shadow_lens{i}.y;"
        )
    lines += [
        "    float c = clamp(abs(NL), 0.1, 1.0);",
        f"    float depth = q.z - texel * (u_shadow_lens{i}.z + {_f(r + 0.5)} * (sqrt(1.0 - c * c) / c));",
        f"    ivec2 size = textureSize(u_shadow{i}, 0);",
        "    ivec2 t0 = ivec2(floor(clamp(uv, -1.0, 2.0) * vec2(size)));",
        "    float lit = 0.0;",
        f"    for (int dy = -{r}; dy <= {r}; dy++) {{",
        f"        for (int dx = -{r}; dx <= {r}; dx++) {{",
        "            ivec2 t = t0 + ivec2(dx, dy);",
        "            bool inside = all(greaterThanEqual(t, ivec2(0))) && all(lessThan(t, size));",
        f"            lit += (!inside || depth <= shadow{i}_depth(t)) ? 1.0 : 0.0;",
        "        }",
        "    }",
        f"    return lit / {_f(float(sk.pcf * sk.pcf))};",
        "}",
    ]
    return "\n".join(lines) + "\n"


def lighting_source(key: ShaderKey) -> str:
    if key.uber:
        # hardware and reference sum T in units of 1/255 (semantics.md section 3); fast in 0-1
        scale = "" if key.accuracy != "fast" else "/ 255.0"
        return UBER_LIGHTING.replace("TSCALE", scale).replace("SCALE", scale)
    return lighting_function(key)


def lighting_declarations(key: ShaderKey) -> list[str]:
    """Uniforms, helpers and the lighting function: what the stage that lights needs (the
    vertex stage at the vertex rate, the fragment stage at the pixel rate)."""
    return [
        *_light_uniforms(key.lights),
        *_register_uniforms(key),
        *_uv_uniforms(key),
        HELPERS,
        HARDWARE_CHANNEL if key.accuracy == "hardware" else FAST_CHANNEL,
        *(shadow_function(sk) for sk in key.shadows),
        lighting_source(key),
    ]


def _texgen_expr(key: ShaderKey, k: int, pairs: tuple[str, str], uv: dict[str, str]) -> str:
    src = key.texgens[k]
    if src in ("color0", "color1"):
        p = pairs[0 if src == "color0" else 1]
        # semantics.md section 6: s = R/255, t = G/255 of the lit colour; no matrix
        return f"{p}.rg / 255.0" if key.accuracy != "fast" else f"{p}.rg"
    if src == "normal":  # the eye-space unit normal N (zero where degenerate), its 2x3 matrix
        return f"vec2(dot(u_tm{k}_s, N), dot(u_tm{k}_t, N))"
    base = uv.get(src, "vec2(0.0)")
    return f"vec2(dot(u_tm{k}_s, vec3({base}, 1.0)), dot(u_tm{k}_t, vec3({base}, 1.0)))"


def _uv_uniforms(key: ShaderKey) -> list[str]:
    return [
        f"uniform vec3 u_tm{k}_s; uniform vec3 u_tm{k}_t;"
        for k, src in enumerate(key.texgens)
        if src in ("uv0", "uv1", "normal")
    ]


def _register_uniforms(key: ShaderKey) -> list[str]:
    pairs = sorted({c // 2 for c in range(4)})
    out = []
    for p in pairs:
        out.append(f"uniform vec4 u_material{p}; uniform vec4 u_ambient{p};")
    return out


def _vertex_colour_exprs(key: ShaderKey, source: str) -> tuple[str, str]:
    """vc0 / vc1 expressions: the attribute, or opaque white when the mesh has none. At the
    pixel rate (`v_` inputs) the interpolated colours are rounded back to 8-bit values first in
    the rounding tiers, as the integer rules need (and as the reference's pixel path does)."""

    def expr(name: str) -> str:
        if name not in key.attributes:
            return "vec4(255.0)"
        if source == "v_" and int(name[-1]) in key.linear_pairs:
            # glTF colour at the pixel rate: the material colour was interpolated in linear
            # light (vertex_source); each fragment is lit with its sRGB encoding, rounded to
            # 8 bits in the rounding tiers
            enc = f"srgb_encode(vec4({source}{name}.rgb, 1.0)).rgb * 255.0"
            if key.accuracy != "fast":
                return f"vec4(floor({enc} + 0.5), floor({source}{name}.a + 0.5))"
            return f"vec4({enc}, {source}{name}.a)"
        if source == "v_" and key.accuracy != "fast":
            return f"floor({source}{name} + 0.5)"
        return f"{source}{name}"

    return expr("color0"), expr("color1")


def capture_varyings(key: ShaderKey) -> list[str]:
    """Outputs that transform feedback captures, in buffer order."""
    return ["v_position", "v_normal", "v_pair0", "v_pair1"] + [
        f"v_tc{k}" for k in used_texgens(key)
    ]


def vertex_source(key: ShaderKey) -> str:
    lines = [HEADER]
    lines.append(
        "uniform mat4 u_modelview; uniform mat3 u_normal_matrix; uniform mat4 u_projection;"
    )
    tgs = used_texgens(key)
    if key.accuracy == "reference":
        # the CPU reference's per-vertex values, rasterised as they are
        lines.append("in vec3 in_position; in vec4 in_pair0; in vec4 in_pair1;")
        lines += [f"in vec2 in_tc{k};" for k in tgs]
        lines.append("out vec4 v_pair0; out vec4 v_pair1;")
        lines += [f"out vec2 v_tc{k};" for k in tgs]
        lines += _linear_out(key)
        lines.append("void main() {")
        lines.append("    gl_Position = u_projection * (u_modelview * vec4(in_position, 1.0));")
        lines.append("    v_pair0 = in_pair0; v_pair1 = in_pair1;")
        lines += [f"    v_tc{k} = in_tc{k};" for k in tgs]
        lines += _linear_assign(key)
        lines.append("}")
        return "\n".join(lines) + "\n"
    lines.append("in vec3 in_position; in vec3 in_normal;")
    for a in key.attributes:
        lines.append(f"in {'vec4' if a.startswith('color') else 'vec2'} in_{a};")
    lines.append("out vec3 v_position; out vec3 v_normal;")
    pixel = key.lighting_rate == "pixel"
    if pixel:
        for a in key.attributes:
            lines.append(f"out {'vec4' if a.startswith('color') else 'vec2'} v_{a};")
        if _pixel_linear(key):
            lines.append(SRGB_DECODE)
    else:
        lines.append("out vec4 v_pair0; out vec4 v_pair1;")
        lines += [f"out vec2 v_tc{k};" for k in tgs]
        lines += _linear_out(key)
        lines += lighting_declarations(key)
    lines.append("void main() {")
    lines.append("    vec4 eye = u_modelview * vec4(in_position, 1.0);")
    lines.append("    gl_Position = u_projection * eye;")
    lines.append("    vec3 n = u_normal_matrix * in_normal; float nn = dot(n, n);")
    lines.append("    // semantics.md section 4: a degenerate normal is the zero vector")
    lines.append("    vec3 N = nn < 1e-24 ? vec3(0.0) : n * inversesqrt(nn);")
    lines.append("    v_position = eye.xyz; v_normal = N;")
    if pixel:
        for a in key.attributes:
            if a in _pixel_linear(key):
                # glTF colour: the material colour is interpolated in linear light
                lines.append(f"    v_{a} = vec4(srgb_decode(in_{a}.rgb / 255.0), in_{a}.a);")
            else:
                lines.append(f"    v_{a} = in_{a};")
    else:
        vc0, vc1 = _vertex_colour_exprs(key, "in_")
        lines.append(f"    lighting(eye.xyz, N, {vc0}, {vc1}, v_pair0, v_pair1);")
        uv = {a: f"in_{a}" for a in key.attributes if a.startswith("uv")}
        for k in tgs:
            lines.append(f"    v_tc{k} = {_texgen_expr(key, k, ('v_pair0', 'v_pair1'), uv)};")
        lines += _linear_assign(key)
    lines.append("}")
    return "\n".join(lines) + "\n"


def _pixel_linear(key: ShaderKey) -> list[str]:
    """At the pixel rate, the vertex colour attributes that carry a glTF material colour."""
    if key.lighting_rate != "pixel":
        return []
    return [f"color{p}" for p in key.linear_pairs if f"color{p}" in key.attributes]


def _linear_out(key: ShaderKey) -> list[str]:
    """The linear-light copies of the glTF-coloured pairs (ShaderKey.linear_pairs), at the
    vertex rate."""
    if not key.linear_pairs or key.lighting_rate == "pixel":
        return []
    return [SRGB_DECODE] + [f"out vec3 v_lin{p};" for p in key.linear_pairs]


def _linear_assign(key: ShaderKey) -> list[str]:
    if key.lighting_rate == "pixel":
        return []
    scale = " / 255.0" if key.accuracy != "fast" else ""
    return [f"    v_lin{p} = srgb_decode(v_pair{p}.rgb{scale});" for p in key.linear_pairs]


def wraps(t: TextureKey) -> tuple[str, str]:
    """(s's wrap, t's wrap) of a key's texture ("s" or "s,t")."""
    parts = t.wrap.split(",")
    return parts[0], parts[-1]


def _folded(t: TextureKey) -> str:
    """The coordinate a GPU sampler reads: mirror wraps folded onto a clamped sampler."""
    ws, wt = wraps(t)
    if ws == wt == "mirror":
        return "1.0 - abs(mod(st, 2.0) - 1.0)"
    fold = "1.0 - abs(mod(st.{0}, 2.0) - 1.0)"
    sx = fold.format("x") if ws == "mirror" else "st.x"
    sy = fold.format("y") if wt == "mirror" else "st.y"
    return "st" if "mirror" not in (ws, wt) else f"vec2({sx}, {sy})"


SRGB_DECODE = """
// glTF colour: a pair's 8-bit colour is sRGB-encoded; it is interpolated in linear light
vec3 srgb_decode(vec3 c) {
    return mix(pow((c + 0.055) / 1.055, vec3(2.4)), c / 12.92, vec3(lessThanEqual(c, vec3(0.04045))));
}
"""

SRGB_ENCODE = """
// glTF colour: a material texture is decoded from sRGB (the sRGB texture format, before the
// sampler filters and mipmaps it) and the 8-bit value a stage sees is its sRGB encoding
vec4 srgb_encode(vec4 c) {
    vec3 lo = c.rgb * 12.92;
    vec3 hi = 1.055 * pow(max(c.rgb, vec3(0.0)), vec3(1.0 / 2.4)) - 0.055;
    return vec4(mix(hi, lo, vec3(lessThanEqual(c.rgb, vec3(0.0031308)))), c.a);
}
"""


def _sample_function(key: ShaderKey, t: TextureKey) -> str:
    name = f"sample{t.index}"
    if t.filter.endswith("+srgb"):
        got = f"srgb_encode(texture(u_tex{t.index}, {_folded(t)}))"
        if key.accuracy == "fast":
            return f"vec4 {name}(vec2 st) {{ return {got}; }}\n"
        return f"vec4 {name}(vec2 st) {{ return floor({got} * 255.0 + 0.5) / 255.0; }}  // 8 bits\n"
    if key.accuracy == "fast":
        # the GPU's own sampler (filter and wrap set on the sampler object)
        # moderngl has no mirrored wrap: fold the coordinate and clamp. Without mipmaps that is
        # GL's mirrored repeat exactly, linear filtering included, as both repeat the edge
        # texel at a fold (tests/test_gl.py::test_fast_mirror_wrap_is_gls_mirrored_repeat)
        return f"vec4 {name}(vec2 st) {{ return texture(u_tex{t.index}, {_folded(t)}); }}\n"
    ws, wt = wraps(t)
    lines = [
        f"vec4 {name}(vec2 st) {{",
        f"    ivec2 size = textureSize(u_tex{t.index}, 0);",
        "    vec2 u = st * vec2(size);",
    ]
    fetch = f"texelFetch(u_tex{t.index}, ivec2(wrap_{ws}(%s, size.x), wrap_{wt}(%s, size.y)), 0) * 255.0"
    if t.filter == "nearest":
        # semantics.md section 7: seed i = floor(u + 0.5); gl i = floor(u)
        idx = "floor(u + 0.5)" if t.texel_rule == "seed" else "floor(u)"
        # texelFetch under our own texel rule and wrap: no driver sampler convention leaks in.
        # An RGBA8 texel reads back as exactly k/255, so it needs no rounding.
        lines.append(f"    ivec2 i = ivec2({idx});")
        lines.append("    return " + fetch.replace(" * 255.0", "") % ("i.x", "i.y") + ";")
    else:
        lines.append(
            "    vec2 up = u - 0.5; vec2 f0 = floor(up); vec2 f = up - f0; ivec2 i = ivec2(f0);"
        )
        lines.append("    vec4 t00 = floor(" + fetch % ("i.x", "i.y") + " + 0.5);")
        lines.append("    vec4 t10 = floor(" + fetch % ("i.x + 1", "i.y") + " + 0.5);")
        lines.append("    vec4 t01 = floor(" + fetch % ("i.x", "i.y + 1") + " + 0.5);")
        lines.append("    vec4 t11 = floor(" + fetch % ("i.x + 1", "i.y + 1") + " + 0.5);")
        lines.append("    vec4 c = mix(mix(t00, t10, f.x), mix(t01, t11, f.x), f.y);")
        lines.append("    return floor(c + 0.5) / 255.0;  // rounded to 8 bits")
    lines.append("}")
    return "\n".join(lines) + "\n"


# stage inputs whose values are 8-bit levels k/255 in every accuracy that rounds (the raster
# colours are rounded, texels and konst are RGBA8, prev was rounded); `half` is not (127.5)
EXACT_INPUTS = frozenset(
    {
        "prev",
        "texture",
        "raster",
        "konst",
        "one",
        "zero",
        "prev_alpha",
        "texture_alpha",
        "raster_alpha",
        "konst_alpha",
    }
)


def _stage_input(name: str, alpha: bool, s: int, tex: str, ras: str) -> str:
    if name in ("one", "half", "zero"):
        v = {"one": "1.0", "half": "0.5", "zero": "0.0"}[name]
        return v if alpha else f"vec3({v})"
    base, _, suffix = name.partition("_")
    src = {"prev": "prev", "texture": tex, "raster": ras, "konst": f"u_konst{s}"}[base]
    if alpha:
        return f"{src}.a"
    return f"vec3({src}.a)" if suffix == "alpha" else f"{src}.rgb"


def fragment_source(key: ShaderKey) -> str:
    hw = key.accuracy != "fast"
    pixel = key.lighting_rate == "pixel"
    tgs = used_texgens(key)
    lines = [HEADER]
    if pixel:
        lines.append("in vec3 v_position; in vec3 v_normal;")
        for a in key.attributes:
            lines.append(f"in {'vec4' if a.startswith('color') else 'vec2'} v_{a};")
        lines += lighting_declarations(key)
    else:
        lines.append("in vec4 v_pair0; in vec4 v_pair1;")
        lines += [f"in vec2 v_tc{k};" for k in tgs]
        lines += [f"in vec3 v_lin{p};" for p in key.linear_pairs]
    for t in key.textures:
        lines.append(f"uniform sampler2D u_tex{t.index};")
    for s in range(len(key.stages)):
        lines.append(f"uniform vec4 u_konst{s};")
    if key.alpha_test:
        lines.append("uniform float u_alpha_cutoff;")
    for loc, img in enumerate(key.images):
        lines.append(f"layout(location = {loc}) out vec4 o_{img};")
    if hw and key.textures:
        lines += _wrap_helpers(key)
    if key.linear_pairs or any(t.filter.endswith("+srgb") for t in key.textures):
        lines.append(SRGB_ENCODE)
    for t in key.textures:
        lines.append(_sample_function(key, t))
    lines.append("void main() {")
    if pixel:
        # semantics.md section 10: sections 3-6 per fragment, from the interpolated eye-space
        # position and the re-normalised normal
        lines.append("    float nn = dot(v_normal, v_normal);")
        lines.append("    vec3 N = nn < 1e-24 ? vec3(0.0) : v_normal * inversesqrt(nn);")
        lines.append("    vec4 pair0; vec4 pair1;")
        vc0, vc1 = _vertex_colour_exprs(key, "v_")
        lines.append(f"    lighting(v_position, N, {vc0}, {vc1}, pair0, pair1);")
        uv = {a: f"v_{a}" for a in key.attributes if a.startswith("uv")}
        for k in tgs:
            lines.append(f"    vec2 tc{k} = {_texgen_expr(key, k, ('pair0', 'pair1'), uv)};")
        p0, p1 = "pair0", "pair1"
    else:
        for k in tgs:
            lines.append(f"    vec2 tc{k} = v_tc{k};")
        p0, p1 = "v_pair0", "v_pair1"
    if hw:
        # semantics.md section 8: interpolated channel colours are rounded to 8 bits
        lines.append(
            f"    vec4 ras0 = floor({p0} + 0.5) / 255.0; vec4 ras1 = floor({p1} + 0.5) / 255.0;"
        )
    else:
        lines.append(f"    vec4 ras0 = {p0}; vec4 ras1 = {p1};")
    for p in key.linear_pairs if not pixel else ():
        # glTF colour: the pair interpolated in linear light, encoded again (8 bits if exact)
        enc = f"srgb_encode(vec4(v_lin{p}, 1.0)).rgb"
        lines.append(
            f"    ras{p}.rgb = floor({enc} * 255.0 + 0.5) / 255.0;"
            if hw
            else f"    ras{p}.rgb = {enc};"
        )
    lines.append("    vec4 prev = vec4(0.0);")
    sampled: dict[
        tuple[int, int], str
    ] = {}  # stages sampling the same texture and texgen share one fetch
    for s, st in enumerate(key.stages):
        tex = f"tex{s}"
        if st.texture >= 0 and (st.texture, st.texgen) in sampled:
            lines.append(f"    vec4 {tex} = {sampled[(st.texture, st.texgen)]};")
        elif st.texture >= 0:
            lines.append(f"    vec4 {tex} = sample{st.texture}(tc{st.texgen});")
            sampled[(st.texture, st.texgen)] = tex
        else:
            lines.append(f"    vec4 {tex} = vec4(0.0);")
        ras = {"pair0": "ras0", "pair1": "ras1", "none": "vec4(0.0)"}[st.raster]
        for alpha, op in ((False, st.color), (True, st.alpha)):
            a, b, c, d, bias, scale = op
            ins = [_stage_input(x, alpha, s, tex, ras) for x in (a, b, c, d)]
            var = f"s{s}{'a' if alpha else 'c'}"
            typ = "float" if alpha else "vec3"
            if (a, b, c, bias, scale) == ("zero", "zero", "zero", 0.0, 1.0) and d in EXACT_INPUTS:
                # out = d: already in [0, 1] and on the 8-bit grid, so clamping and rounding
                # are the identity (replace, passclr)
                lines.append(f"    {typ} {var} = {ins[3]};")
                continue
            expr = f"clamp({_f(scale)} * ({ins[3]} + (1.0 - {ins[2]}) * {ins[0]} + {ins[2]} * {ins[1]} + {_f(bias)}), 0.0, 1.0)"
            lines.append(f"    {typ} {var} = {expr};")
            if hw:
                lines.append(f"    {var} = floor({var} * 255.0 + 0.5) / 255.0;")
        lines.append(f"    prev = vec4(s{s}c, s{s}a);")
    outs = {
        "final": "prev",
        "color0": "vec4(ras0.rgb, 1.0)",
        "alpha0": "vec4(vec3(ras0.a), 1.0)",
        "color1": "vec4(ras1.rgb, 1.0)",
        "alpha1": "vec4(vec3(ras1.a), 1.0)",
        "texcoord0": "vec4(tc0, 0.0, 1.0)" if 0 in tgs else "vec4(0.0, 0.0, 0.0, 1.0)",
        "texel0": "tex0"
        if key.stages and key.stages[0].texture >= 0
        else "vec4(0.0, 0.0, 0.0, 1.0)",
    }
    if key.alpha_test:
        # glTF alphaMode MASK (the console's alpha compare): below the cutoff, no fragment
        lines.append("    if (prev.a < u_alpha_cutoff) discard;")
    for img in key.images:
        lines.append(f"    o_{img} = {outs[img]};")
    lines.append("}")
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Sources:
    vertex: str
    fragment: str | None
    varyings: tuple[str, ...]


def generate(key: ShaderKey) -> Sources:
    """The program of a key: vertex + fragment when it draws images; vertex only, with the
    transform-feedback varyings, for the capture key (no images). A draw program declares no
    varyings, so the linker drops vertex outputs its fragment stage does not read."""
    capture = key.accuracy != "reference" and key.lighting_rate == "vertex" and not key.images
    return Sources(
        vertex_source(key),
        fragment_source(key) if key.images else None,
        tuple(capture_varyings(key)) if capture else (),
    )
