#version 330
#include "lighting.glsl"

in vec3 v_pos_world;
in vec3 v_normal_world;
in vec4 v_colour;
in vec4 v_material;
in vec4 v_pos_light;

out vec4 f_colour;

void main() {
    vec3 n = normalize(v_normal_world);
    vec3 base = v_colour.rgb * v_colour.rgb;   // display -> linear (gamma 2)
    vec3 lit = shade(base, v_colour.a, v_material.y, n, v_pos_world, v_pos_light);
    lit = mix(lit, base * 2.5, clamp(v_material.x, 0.0, 1.0));
    f_colour = vec4(to_display(lit), 1.0);
}
