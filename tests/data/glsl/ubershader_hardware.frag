#version 330 core

in vec4 v_pair0; in vec4 v_pair1;
in vec2 v_tc0;
uniform sampler2D u_tex0;
uniform vec4 u_konst0;
uniform vec4 u_konst1;
layout(location = 0) out vec4 o_final;
layout(location = 1) out vec4 o_color0;
layout(location = 2) out vec4 o_alpha0;
int wrap_clamp(int i, int n) { return clamp(i, 0, n - 1); }
vec4 sample0(vec2 st) {
    ivec2 size = textureSize(u_tex0, 0);
    vec2 u = st * vec2(size);
    ivec2 i = ivec2(floor(u + 0.5));
    return texelFetch(u_tex0, ivec2(wrap_clamp(i.x, size.x), wrap_clamp(i.y, size.y)), 0);
}

void main() {
    vec2 tc0 = v_tc0;
    vec4 ras0 = floor(v_pair0 + 0.5) / 255.0; vec4 ras1 = floor(v_pair1 + 0.5) / 255.0;
    vec4 prev = vec4(0.0);
    vec4 tex0 = sample0(tc0);
    vec3 s0c = tex0.rgb;
    float s0a = tex0.a;
    prev = vec4(s0c, s0a);
    vec4 tex1 = vec4(0.0);
    vec3 s1c = clamp(1.0 * (vec3(0.0) + (1.0 - vec3(ras0.a)) * prev.rgb + vec3(ras0.a) * u_konst1.rgb + 0.0), 0.0, 1.0);
    s1c = floor(s1c * 255.0 + 0.5) / 255.0;
    float s1a = 1.0;
    prev = vec4(s1c, s1a);
    o_final = prev;
    o_color0 = vec4(ras0.rgb, 1.0);
    o_alpha0 = vec4(vec3(ras0.a), 1.0);
}
