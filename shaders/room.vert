#version 330
// The static room. It is flat and lit by a directional light, so everything but the grid is
// constant per face: the vertex shader does all the lighting and the display conversion,
// keeping the full-screen fragment work (the dominant cost on a software rasteriser) small.
// The avatar's shadow is multiplied on afterwards (shadow_overlay.frag), only where it falls.
in vec3 in_pos;
in vec3 in_normal;
in vec3 in_colour;
in float in_grid;   // > 0: grid line weight, < 0: the front screen (self-lit)

uniform mat4 u_view_proj;
uniform vec3 u_light_dir_world;
uniform vec3 u_light_colour;
uniform vec3 u_sky_colour;
uniform vec3 u_ground_colour;

out vec2 v_plane;
out vec3 v_display;
out float v_grid;

vec3 to_display(vec3 linear) {
    return sqrt(clamp(linear / (1.0 + 0.3 * linear), 0.0, 1.0));
}

void main() {
    vec3 base = in_colour * in_colour;   // display -> linear (gamma 2)
    vec3 n = in_normal;
    vec3 ambient = base * mix(u_ground_colour, u_sky_colour, 0.5 + 0.5 * n.z);
    if (n.z < -0.5) {
        ambient = base * u_sky_colour * 1.6;   // the ceiling: glowing light panels
    }
    vec3 direct = base * u_light_colour * max(dot(n, u_light_dir_world), 0.0);
    if (in_grid < 0.0) {
        // The screen: a dark self-lit panel, brighter toward its top edge.
        v_display = to_display(ambient * mix(1.2, 4.0, clamp((in_pos.z - 0.7) / 1.9, 0.0, 1.0)));
    } else {
        v_display = to_display(ambient + direct);
    }
    v_grid = max(in_grid, 0.0);
    v_plane = abs(n.z) > 0.5 ? in_pos.xy : (abs(n.x) > 0.5 ? in_pos.yz : in_pos.xz);
    gl_Position = u_view_proj * vec4(in_pos, 1.0);
}
