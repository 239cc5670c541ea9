#version 330 core

uniform mat4 u_modelview; uniform mat3 u_normal_matrix; uniform mat4 u_projection;
in vec3 in_position; in vec3 in_normal;
out vec3 v_position; out vec3 v_normal;
void main() {
    vec4 eye = u_modelview * vec4(in_position, 1.0);
    gl_Position = u_projection * eye;
    vec3 n = u_normal_matrix * in_normal; float nn = dot(n, n);
    // semantics.md section 4: a degenerate normal is the zero vector
    vec3 N = nn < 1e-24 ? vec3(0.0) : n * inversesqrt(nn);
    v_position = eye.xyz; v_normal = N;
}
