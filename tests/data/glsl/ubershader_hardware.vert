#version 330 core

uniform mat4 u_modelview; uniform mat3 u_normal_matrix; uniform mat4 u_projection;
in vec3 in_position; in vec3 in_normal;
out vec3 v_position; out vec3 v_normal;
out vec4 v_pair0; out vec4 v_pair1;
out vec2 v_tc0;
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
        total += att * dif * u_LC[i] ;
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
            res = M ;
        } else {
            vec4 total = light_sum(c, v, N);
            res = vec4(channel3(M.rgb, A.rgb, total.rgb), channel1(M.a, A.a, total.a));
        }
        if (c % 2 == 0) out_[p].rgb = res.rgb; else out_[p].a = res.a;
    }
    pair0 = out_[0]; pair1 = out_[1];
}

void main() {
    vec4 eye = u_modelview * vec4(in_position, 1.0);
    gl_Position = u_projection * eye;
    vec3 n = u_normal_matrix * in_normal; float nn = dot(n, n);
    // semantics.md section 4: a degenerate normal is the zero vector
    vec3 N = nn < 1e-24 ? vec3(0.0) : n * inversesqrt(nn);
    v_position = eye.xyz; v_normal = N;
    lighting(eye.xyz, N, vec4(255.0), vec4(255.0), v_pair0, v_pair1);
    v_tc0 = v_pair0.rg / 255.0;
}
