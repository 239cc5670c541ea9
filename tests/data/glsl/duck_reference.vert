#version 330 core

uniform mat4 u_modelview; uniform mat3 u_normal_matrix; uniform mat4 u_projection;
in vec3 in_position; in vec4 in_pair0; in vec4 in_pair1;
in vec2 in_tc0;
in vec2 in_tc1;
out vec4 v_pair0; out vec4 v_pair1;
out vec2 v_tc0;
out vec2 v_tc1;
void main() {
    gl_Position = u_projection * (u_modelview * vec4(in_position, 1.0));
    v_pair0 = in_pair0; v_pair1 = in_pair1;
    v_tc0 = in_tc0;
    v_tc1 = in_tc1;
}
