#version 330
// Multisample resolve as a draw: the average of each pixel's samples. On a software rasteriser
// this runs on every raster thread and is several times cheaper than glBlitFramebuffer.
uniform sampler2DMS u_colour;
uniform int u_samples;
out vec4 f_colour;

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    vec4 sum = vec4(0.0);
    for (int i = 0; i < u_samples; ++i) {
        sum += texelFetch(u_colour, p, i);
    }
    f_colour = sum / float(u_samples);
}
