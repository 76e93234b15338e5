#version 330
// FLOOR (defined for the floor's draw): 0.5 m lines with stronger 2 m lines. Walls and ceiling
// get the 1 m lines only, which saves work on the pixels that cover most of the screen.
in vec2 v_plane;
in vec3 v_display;
in float v_grid;

out vec4 f_colour;

// Anti-aliased lines every 1 / `per_m` metres given the plane coordinates' screen derivative.
float lines_at(float per_m, vec2 fw) {
    vec2 d = abs(fract(v_plane * per_m - 0.5) - 0.5) / (fw * per_m);
    return 1.0 - clamp(min(d.x, d.y), 0.0, 1.0);
}

void main() {
    vec2 fw = max(fwidth(v_plane), vec2(1e-5));
#ifdef FLOOR
    float lines = max(0.6 * lines_at(2.0, fw), lines_at(0.5, fw));
#else
    float lines = lines_at(1.0, fw);
#endif
    f_colour = vec4(v_display * (1.0 - 0.35 * lines * v_grid), 1.0);
}
