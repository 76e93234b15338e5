#version 330
// The floor patch that receives the avatar's shadow: a quad on the floor (world z = 0) around
// the shadow's footprint, drawn over the already-lit floor.
in vec3 in_pos;
uniform mat4 u_view_proj;
uniform mat4 u_light_view_proj;
out vec4 v_pos_light;

void main() {
    v_pos_light = u_light_view_proj * vec4(in_pos, 1.0);
    gl_Position = u_view_proj * vec4(in_pos, 1.0);
}
