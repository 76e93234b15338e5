#version 330
// Multiplied onto the floor (blend ZERO, SRC_COLOR): 1 where lit, the shadow tone where the
// shadow map says the sun is blocked. Sampling only inside this small patch keeps the cost of
// shadows proportional to the shadow's size on screen, not to the whole floor.
#include "lighting.glsl"

in vec4 v_pos_light;
uniform float u_shadow_tone;   // floor brightness left in full shadow (display space)
out vec4 f_colour;

void main() {
    float vis = light_visibility(v_pos_light, 1.0);
    f_colour = vec4(vec3(mix(u_shadow_tone, 1.0, vis)), 1.0);
}
