#version 330 core

uniform mat4 u_modelview; uniform mat3 u_normal_matrix; uniform mat4 u_projection;
in vec3 in_position; in vec3 in_normal;
out vec3 v_position; out vec3 v_normal;
out vec4 v_pair0; out vec4 v_pair1;
uniform vec3 u_P0; uniform vec3 u_D0; uniform vec3 u_A0; uniform vec3 u_K0; uniform vec4 u_C0;
uniform vec4 u_material0; uniform vec4 u_ambient0;
uniform vec4 u_material1; uniform vec4 u_ambient1;

float safe_div(float num, float den) {
    // semantics.md section 4: |den| < 1e-20 gives 1 where the numerator is positive, else 0
    return abs(den) < 1e-20 ? (num > 0.0 ? 1.0 : 0.0) : num / den;
}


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

void lighting(vec3 v, vec3 N, vec4 vc0, vec4 vc1, out vec4 pair0, out vec4 pair1) {
    vec3 Lr0 = u_P0 - v; float sq0 = dot(Lr0, Lr0); bool on0 = sq0 < 1e-24;
    float d0 = on0 ? 0.0 : sqrt(sq0);
    vec3 L0 = on0 ? N : Lr0 / d0;
    float NL0 = dot(N, L0);
    // COLOR0: lights [0], diffuse clamp, attenuation spot
    vec3 sum_color0 = vec3(0.0);
    { float x = max(dot(L0, u_D0), 0.0); float att = safe_div(max(u_A0.x + u_A0.y * x + u_A0.z * x * x, 0.0), u_K0.x + u_K0.y * d0 + u_K0.z * d0 * d0); sum_color0 += att * max(NL0, 0.0) * u_C0.rgb; }
    pair0.rgb = channel3(u_material0.rgb, u_ambient0.rgb, sum_color0);
    // ALPHA0: lighting off
    pair0.a = u_material0.a;
    // COLOR1: lighting off
    pair1.rgb = u_material1.rgb;
    // ALPHA1: lighting off
    pair1.a = u_material1.a;
}

void main() {
    vec4 eye = u_modelview * vec4(in_position, 1.0);
    gl_Position = u_projection * eye;
    vec3 n = u_normal_matrix * in_normal; float nn = dot(n, n);
    // semantics.md section 4: a degenerate normal is the zero vector
    vec3 N = nn < 1e-24 ? vec3(0.0) : n * inversesqrt(nn);
    v_position = eye.xyz; v_normal = N;
    lighting(eye.xyz, N, vec4(255.0), vec4(255.0), v_pair0, v_pair1);
}
