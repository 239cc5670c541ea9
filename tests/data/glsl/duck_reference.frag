#version 330 core

in vec4 v_pair0; in vec4 v_pair1;
in vec2 v_tc0;
in vec2 v_tc1;
uniform sampler2D u_tex0;
uniform sampler2D u_tex1;
uniform vec4 u_konst0;
uniform vec4 u_konst1;
layout(location = 0) out vec4 o_final;
layout(location = 1) out vec4 o_color1;
layout(location = 2) out vec4 o_texcoord0;
int imod(int a, int n) { return a - n * int(floor(float(a) / float(n))); }
int wrap_clamp(int i, int n) { return clamp(i, 0, n - 1); }
int wrap_repeat(int i, int n) { return imod(i, n); }
vec4 sample0(vec2 st) {
    ivec2 size = textureSize(u_tex0, 0);
    vec2 u = st * vec2(size);
    vec2 up = u - 0.5; vec2 f0 = floor(up); vec2 f = up - f0; ivec2 i = ivec2(f0);
    vec4 t00 = floor(texelFetch(u_tex0, ivec2(wrap_repeat(i.x, size.x), wrap_repeat(i.y, size.y)), 0) * 255.0 + 0.5);
    vec4 t10 = floor(texelFetch(u_tex0, ivec2(wrap_repeat(i.x + 1, size.x), wrap_repeat(i.y, size.y)), 0) * 255.0 + 0.5);
    vec4 t01 = floor(texelFetch(u_tex0, ivec2(wrap_repeat(i.x, size.x), wrap_repeat(i.y + 1, size.y)), 0) * 255.0 + 0.5);
    vec4 t11 = floor(texelFetch(u_tex0, ivec2(wrap_repeat(i.x + 1, size.x), wrap_repeat(i.y + 1, size.y)), 0) * 255.0 + 0.5);
    vec4 c = mix(mix(t00, t10, f.x), mix(t01, t11, f.x), f.y);
    return floor(c + 0.5) / 255.0;  // rounded to 8 bits
}

vec4 sample1(vec2 st) {
    ivec2 size = textureSize(u_tex1, 0);
    vec2 u = st * vec2(size);
    ivec2 i = ivec2(floor(u + 0.5));
    return texelFetch(u_tex1, ivec2(wrap_clamp(i.x, size.x), wrap_clamp(i.y, size.y)), 0);
}

void main() {
    vec2 tc0 = v_tc0;
    vec2 tc1 = v_tc1;
    vec4 ras0 = floor(v_pair0 + 0.5) / 255.0; vec4 ras1 = floor(v_pair1 + 0.5) / 255.0;
    vec4 prev = vec4(0.0);
    vec4 tex0 = sample0(tc0);
    vec3 s0c = tex0.rgb;
    float s0a = tex0.a;
    prev = vec4(s0c, s0a);
    vec4 tex1 = sample1(tc1);
    vec3 s1c = clamp(1.0 * (vec3(0.0) + (1.0 - tex1.rgb) * vec3(0.0) + tex1.rgb * prev.rgb + 0.0), 0.0, 1.0);
    s1c = floor(s1c * 255.0 + 0.5) / 255.0;
    float s1a = prev.a;
    prev = vec4(s1c, s1a);
    o_final = prev;
    o_color1 = vec4(ras1.rgb, 1.0);
    o_texcoord0 = vec4(tc0, 0.0, 1.0);
}
