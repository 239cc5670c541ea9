#version 330 core

in vec4 v_pair0; in vec4 v_pair1;
in vec2 v_tc0;
in vec2 v_tc1;
uniform sampler2D u_tex0;
uniform sampler2D u_tex1;
uniform vec4 u_konst0;
uniform vec4 u_konst1;
uniform vec4 u_konst2;
layout(location = 0) out vec4 o_final;
layout(location = 1) out vec4 o_color0;
layout(location = 2) out vec4 o_alpha0;
layout(location = 3) out vec4 o_color1;
layout(location = 4) out vec4 o_alpha1;
vec4 sample0(vec2 st) { return texture(u_tex0, 1.0 - abs(mod(st, 2.0) - 1.0)); }

vec4 sample1(vec2 st) { return texture(u_tex1, st); }

void main() {
    vec2 tc0 = v_tc0;
    vec2 tc1 = v_tc1;
    vec4 ras0 = v_pair0; vec4 ras1 = v_pair1;
    vec4 prev = vec4(0.0);
    vec4 tex0 = sample0(tc0);
    vec3 s0c = tex0.rgb;
    float s0a = tex0.a;
    prev = vec4(s0c, s0a);
    vec4 tex1 = sample1(tc1);
    vec3 s1c = clamp(1.0 * (vec3(0.0) + (1.0 - vec3(0.5)) * prev.rgb + vec3(0.5) * tex1.rgb + 0.0), 0.0, 1.0);
    float s1a = clamp(1.0 * (0.0 + (1.0 - ras0.a) * 0.0 + ras0.a * tex1.a + 0.0), 0.0, 1.0);
    prev = vec4(s1c, s1a);
    vec4 tex2 = tex0;
    vec3 s2c = clamp(1.0 * (vec3(0.0) + (1.0 - vec3(ras0.a)) * prev.rgb + vec3(ras0.a) * u_konst2.rgb + 0.0), 0.0, 1.0);
    float s2a = clamp(1.0 * (1.0 + (1.0 - ras0.a) * 0.0 + ras0.a * tex2.a + 0.0), 0.0, 1.0);
    prev = vec4(s2c, s2a);
    o_final = prev;
    o_color0 = vec4(ras0.rgb, 1.0);
    o_alpha0 = vec4(vec3(ras0.a), 1.0);
    o_color1 = vec4(ras1.rgb, 1.0);
    o_alpha1 = vec4(vec3(ras1.a), 1.0);
}
