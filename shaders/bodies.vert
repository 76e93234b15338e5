#version 330
// Instanced rounded boxes: every bone, hand, foot, joint sphere, target, piece and laser beam.
in vec3 in_corner;      // inner corner sign, [-1, 1]^3
in vec3 in_normal;      // unit normal of the rounded surface
in vec4 i_model0;       // rigid model matrix (rotation + translation), columns
in vec4 i_model1;
in vec4 i_model2;
in vec4 i_model3;
in vec4 i_extent;       // half extents (xyz, metres), edge radius (w)
in vec4 i_colour;       // base colour (rgb), metalness (a)
in vec4 i_material;     // emission (x), shininess (y)

uniform mat4 u_view_proj;
uniform mat4 u_light_view_proj;

out vec3 v_pos_world;
out vec3 v_normal_world;
out vec4 v_colour;
out vec4 v_material;
out vec4 v_pos_light;

void main() {
    mat4 model = mat4(i_model0, i_model1, i_model2, i_model3);
    vec3 local = in_corner * max(i_extent.xyz - i_extent.w, 0.0) + i_extent.w * in_normal;
    vec4 world = model * vec4(local, 1.0);
    v_pos_world = world.xyz;
    v_normal_world = mat3(model) * in_normal;   // rigid: the rotation part is orthonormal
    v_colour = i_colour;
    v_material = i_material;
    v_pos_light = u_light_view_proj * world;
    gl_Position = u_view_proj * world;
}
