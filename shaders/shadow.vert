#version 330
// Depth-only pass from the light: the same instanced rounded boxes as bodies.vert.
in vec3 in_corner;
in vec3 in_normal;
in vec4 i_model0;
in vec4 i_model1;
in vec4 i_model2;
in vec4 i_model3;
in vec4 i_extent;

uniform mat4 u_light_view_proj;

void main() {
    mat4 model = mat4(i_model0, i_model1, i_model2, i_model3);
    vec3 local = in_corner * max(i_extent.xyz - i_extent.w, 0.0) + i_extent.w * in_normal;
    gl_Position = u_light_view_proj * (model * vec4(local, 1.0));
}
