#version 330
in vec3 in_pos;
in vec3 in_normal;
in vec3 in_colour;
in float in_grid;   // > 0: grid line weight, < 0: the front screen (self-lit)

uniform mat4 u_view_proj;
uniform mat4 u_light_view_proj;

out vec3 v_pos_world;
out vec3 v_normal_world;
out vec3 v_colour;
out float v_grid;
out vec4 v_pos_light;

void main() {
    v_pos_world = in_pos;
    v_normal_world = in_normal;
    v_colour = in_colour;
    v_grid = in_grid;
    v_pos_light = u_light_view_proj * vec4(in_pos, 1.0);
    gl_Position = u_view_proj * vec4(in_pos, 1.0);
}
