#version 330 core

in vec4 v_pair0; in vec4 v_pair1;
uniform vec4 u_konst0;
layout(location = 0) out vec4 o_final;
void main() {
    vec4 ras0 = floor(v_pair0 + 0.5) / 255.0; vec4 ras1 = floor(v_pair1 + 0.5) / 255.0;
    vec4 prev = vec4(0.0);
    vec4 tex0 = vec4(0.0);
    vec3 s0c = ras0.rgb;
    float s0a = ras0.a;
    prev = vec4(s0c, s0a);
    o_final = prev;
}
