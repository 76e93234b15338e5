#version 330
in vec2 v_uv;
uniform sampler2D u_texture;
out vec4 f_colour;

void main() {
    // Texture rows are stored top row first, so v grows downward like the screen rectangle.
    f_colour = texture(u_texture, v_uv);
}
