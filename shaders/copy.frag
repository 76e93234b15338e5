#version 330
// Copy a single-sampled image to the window (same size, texel for pixel).
uniform sampler2D u_colour;
out vec4 f_colour;

void main() {
    f_colour = texelFetch(u_colour, ivec2(gl_FragCoord.xy), 0);
}
