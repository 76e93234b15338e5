#version 330
// A HUD panel: a screen-space rectangle in pixels (origin top-left) showing one texture.
in vec2 in_uv;
uniform vec4 u_rect_px;       // x, y (top-left), width, height
uniform vec2 u_viewport_px;

out vec2 v_uv;

void main() {
    vec2 p = u_rect_px.xy + in_uv * u_rect_px.zw;
    vec2 ndc = vec2(p.x / u_viewport_px.x * 2.0 - 1.0, 1.0 - p.y / u_viewport_px.y * 2.0);
    v_uv = in_uv;
    gl_Position = vec4(ndc, 0.0, 1.0);
}
