#version 330
in vec2 v_plane;
in vec3 v_display;
in float v_grid;

out vec4 f_colour;

void main() {
    // Anti-aliased grid lines every 0.5 m, stronger every 2 m; one derivative for both.
    vec2 fw = max(fwidth(v_plane), vec2(1e-5));
    vec2 d1 = abs(fract(v_plane * 2.0 - 0.5) - 0.5) / (fw * 2.0);
    vec2 d2 = abs(fract(v_plane * 0.5 - 0.5) - 0.5) / (fw * 0.5);
    float lines = max(0.6 * (1.0 - clamp(min(d1.x, d1.y), 0.0, 1.0)),
                      1.0 - clamp(min(d2.x, d2.y), 0.0, 1.0));
    f_colour = vec4(v_display * (1.0 - 0.35 * lines * v_grid), 1.0);
}
