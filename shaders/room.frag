#version 330
#include "lighting.glsl"

in vec3 v_pos_world;
in vec3 v_normal_world;
in vec3 v_colour;
in float v_grid;
in vec4 v_pos_light;

out vec4 f_colour;

// Anti-aliased grid lines every `spacing` metres in the plane coordinates `uv`.
float grid_lines(vec2 uv, float spacing, float width_px) {
    vec2 g = uv / spacing;
    vec2 d = abs(fract(g - 0.5) - 0.5) / max(fwidth(g), vec2(1e-5));
    return 1.0 - clamp(min(d.x, d.y) / width_px, 0.0, 1.0);
}

void main() {
    vec3 n = normalize(v_normal_world);
    vec3 base = pow(v_colour, vec3(2.2));
    if (v_grid < 0.0) {
        // The screen: a dark self-lit panel with a soft vertical gradient and faint scan lines.
        float t = clamp((v_pos_world.z - 0.7) / 1.9, 0.0, 1.0);
        vec3 c = mix(base * 0.6, base * 1.8, t);
        c *= 0.9 + 0.1 * grid_lines(v_pos_world.xz, 0.1, 1.0);
        f_colour = vec4(to_display(c), 1.0);
        return;
    }
    vec2 uv = abs(n.z) > 0.5 ? v_pos_world.xy : (abs(n.x) > 0.5 ? v_pos_world.yz : v_pos_world.xz);
    float lines = max(grid_lines(uv, 0.5, 1.0) * 0.6, grid_lines(uv, 2.0, 1.5));
    base = mix(base, base * 0.45, lines * v_grid);
    vec3 lit = shade(base, 0.0, 24.0, n, v_pos_world, v_pos_light);
    f_colour = vec4(to_display(lit), 1.0);
}
