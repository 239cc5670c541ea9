#version 330 core

uniform mat4 u_modelview; uniform mat3 u_normal_matrix; uniform mat4 u_projection;
in vec3 in_position; in vec3 in_normal;
out vec3 v_position; out vec3 v_normal;
out vec4 v_pair0; out vec4 v_pair1;
out vec2 v_tc0;
out vec2 v_tc1;
uniform vec3 u_P0; uniform vec3 u_D0; uniform vec3 u_A0; uniform vec3 u_K0; uniform vec4 u_C0;
uniform vec3 u_P1; uniform vec3 u_D1; uniform vec3 u_A1; uniform vec3 u_K1; uniform vec4 u_C1;
uniform vec3 u_P2; uniform vec3 u_D2; uniform vec3 u_A2; uniform vec3 u_K2; uniform vec4 u_C2;
uniform vec3 u_P3; uniform vec3 u_D3; uniform vec3 u_A3; uniform vec3 u_K3; uniform vec4 u_C3;
uniform vec3 u_P4; uniform vec3 u_D4; uniform vec3 u_A4; uniform vec3 u_K4; uniform vec4 u_C4;
uniform vec3 u_P5; uniform vec3 u_D5; uniform vec3 u_A5; uniform vec3 u_K5; uniform vec4 u_C5;
uniform vec3 u_P6; uniform vec3 u_D6; uniform vec3 u_A6; uniform vec3 u_K6; uniform vec4 u_C6;
uniform vec3 u_P7; uniform vec3 u_D7; uniform vec3 u_A7; uniform vec3 u_K7; uniform vec4 u_C7;
uniform vec4 u_material0; uniform vec4 u_ambient0;
uniform vec4 u_material1; uniform vec4 u_ambient1;

float safe_div(float num, float den) {
    // semantics.md section 4: |den| < 1e-20 gives 1 where the numerator is positive, else 0
    return abs(den) < 1e-20 ? (num > 0.0 ? 1.0 : 0.0) : num / den;
}


vec3 channel3(vec3 M, vec3 A, vec3 total) {
    return M / 255.0 * clamp(A / 255.0 + clamp(total, -1.0, 1.0), 0.0, 1.0);
}
float channel1(float M, float A, float total) {
    return M / 255.0 * clamp(A / 255.0 + clamp(total, -1.0, 1.0), 0.0, 1.0);
}

void lighting(vec3 v, vec3 N, vec4 vc0, vec4 vc1, out vec4 pair0, out vec4 pair1) {
    vec3 Lr0 = u_P0 - v; float sq0 = dot(Lr0, Lr0); bool on0 = sq0 < 1e-24;
    float d0 = on0 ? 0.0 : sqrt(sq0);
    vec3 L0 = on0 ? N : Lr0 / d0;
    float NL0 = dot(N, L0);
    vec3 Lr1 = u_P1 - v; float sq1 = dot(Lr1, Lr1); bool on1 = sq1 < 1e-24;
    float d1 = on1 ? 0.0 : sqrt(sq1);
    vec3 L1 = on1 ? N : Lr1 / d1;
    float NL1 = dot(N, L1);
    vec3 Lr2 = u_P2 - v; float sq2 = dot(Lr2, Lr2); bool on2 = sq2 < 1e-24;
    float d2 = on2 ? 0.0 : sqrt(sq2);
    vec3 L2 = on2 ? N : Lr2 / d2;
    float NL2 = dot(N, L2);
    vec3 Lr3 = u_P3 - v; float sq3 = dot(Lr3, Lr3); bool on3 = sq3 < 1e-24;
    float d3 = on3 ? 0.0 : sqrt(sq3);
    vec3 L3 = on3 ? N : Lr3 / d3;
    float NL3 = dot(N, L3);
    vec3 Lr4 = u_P4 - v; float sq4 = dot(Lr4, Lr4); bool on4 = sq4 < 1e-24;
    float d4 = on4 ? 0.0 : sqrt(sq4);
    vec3 L4 = on4 ? N : Lr4 / d4;
    float NL4 = dot(N, L4);
    vec3 Lr5 = u_P5 - v; float sq5 = dot(Lr5, Lr5); bool on5 = sq5 < 1e-24;
    float d5 = on5 ? 0.0 : sqrt(sq5);
    vec3 L5 = on5 ? N : Lr5 / d5;
    float NL5 = dot(N, L5);
    vec3 Lr6 = u_P6 - v; float sq6 = dot(Lr6, Lr6); bool on6 = sq6 < 1e-24;
    float d6 = on6 ? 0.0 : sqrt(sq6);
    vec3 L6 = on6 ? N : Lr6 / d6;
    float NL6 = dot(N, L6);
    vec3 Lr7 = u_P7 - v; float sq7 = dot(Lr7, Lr7); bool on7 = sq7 < 1e-24;
    float d7 = on7 ? 0.0 : sqrt(sq7);
    vec3 L7 = on7 ? N : Lr7 / d7;
    float NL7 = dot(N, L7);
    // COLOR0: lights [0, 1, 2, 3, 7], diffuse clamp, attenuation spot
    vec3 sum_color0 = vec3(0.0);
    { float x = max(dot(L0, u_D0), 0.0); float att = safe_div(max(u_A0.x + u_A0.y * x + u_A0.z * x * x, 0.0), u_K0.x + u_K0.y * d0 + u_K0.z * d0 * d0); sum_color0 += att * max(NL0, 0.0) * u_C0.rgb / 255.0; }
    { float x = max(dot(L1, u_D1), 0.0); float att = safe_div(max(u_A1.x + u_A1.y * x + u_A1.z * x * x, 0.0), u_K1.x + u_K1.y * d1 + u_K1.z * d1 * d1); sum_color0 += att * max(NL1, 0.0) * u_C1.rgb / 255.0; }
    { float x = max(dot(L2, u_D2), 0.0); float att = safe_div(max(u_A2.x + u_A2.y * x + u_A2.z * x * x, 0.0), u_K2.x + u_K2.y * d2 + u_K2.z * d2 * d2); sum_color0 += att * max(NL2, 0.0) * u_C2.rgb / 255.0; }
    { float x = max(dot(L3, u_D3), 0.0); float att = safe_div(max(u_A3.x + u_A3.y * x + u_A3.z * x * x, 0.0), u_K3.x + u_K3.y * d3 + u_K3.z * d3 * d3); sum_color0 += att * max(NL3, 0.0) * u_C3.rgb / 255.0; }
    { float x = max(dot(L7, u_D7), 0.0); float att = safe_div(max(u_A7.x + u_A7.y * x + u_A7.z * x * x, 0.0), u_K7.x + u_K7.y * d7 + u_K7.z * d7 * d7); sum_color0 += att * max(NL7, 0.0) * u_C7.rgb / 255.0; }
    pair0.rgb = channel3(u_material0.rgb, u_ambient0.rgb, sum_color0);
    // ALPHA0: lights [6], diffuse none, attenuation specular
    float sum_alpha0 = float(0.0);
    { float x = (NL6 > 0.0 ? max(dot(N, u_D6), 0.0) : 0.0); float att = safe_div(max(u_A6.x + u_A6.y * x + u_A6.z * x * x, 0.0), u_K6.x + u_K6.y * x + u_K6.z * x * x); sum_alpha0 += att * 1.0 * u_C6.a / 255.0; }
    pair0.a = channel1(u_material0.a, u_ambient0.a, sum_alpha0);
    // COLOR1: lights [4, 5], diffuse clamp, attenuation spot
    vec3 sum_color1 = vec3(0.0);
    { float x = max(dot(L4, u_D4), 0.0); float att = safe_div(max(u_A4.x + u_A4.y * x + u_A4.z * x * x, 0.0), u_K4.x + u_K4.y * d4 + u_K4.z * d4 * d4); sum_color1 += att * max(NL4, 0.0) * u_C4.rgb / 255.0; }
    { float x = max(dot(L5, u_D5), 0.0); float att = safe_div(max(u_A5.x + u_A5.y * x + u_A5.z * x * x, 0.0), u_K5.x + u_K5.y * d5 + u_K5.z * d5 * d5); sum_color1 += att * max(NL5, 0.0) * u_C5.rgb / 255.0; }
    pair1.rgb = channel3(u_material1.rgb, u_ambient1.rgb, sum_color1);
    // ALPHA1: lights [0, 1, 2, 3, 4, 5, 6, 7], diffuse signed, attenuation none
    float sum_alpha1 = float(0.0);
    { float att = 1.0; sum_alpha1 += att * NL0 * u_C0.a / 255.0; }
    { float att = 1.0; sum_alpha1 += att * NL1 * u_C1.a / 255.0; }
    { float att = 1.0; sum_alpha1 += att * NL2 * u_C2.a / 255.0; }
    { float att = 1.0; sum_alpha1 += att * NL3 * u_C3.a / 255.0; }
    { float att = 1.0; sum_alpha1 += att * NL4 * u_C4.a / 255.0; }
    { float att = 1.0; sum_alpha1 += att * NL5 * u_C5.a / 255.0; }
    { float att = 1.0; sum_alpha1 += att * NL6 * u_C6.a / 255.0; }
    { float att = 1.0; sum_alpha1 += att * NL7 * u_C7.a / 255.0; }
    pair1.a = channel1(u_material1.a, u_ambient1.a, sum_alpha1);
}

void main() {
    vec4 eye = u_modelview * vec4(in_position, 1.0);
    gl_Position = u_projection * eye;
    vec3 n = u_normal_matrix * in_normal; float nn = dot(n, n);
    // semantics.md section 4: a degenerate normal is the zero vector
    vec3 N = nn < 1e-24 ? vec3(0.0) : n * inversesqrt(nn);
    v_position = eye.xyz; v_normal = N;
    lighting(eye.xyz, N, vec4(255.0), vec4(255.0), v_pair0, v_pair1);
    v_tc0 = v_pair0.rg;
    v_tc1 = v_pair1.rg;
}
