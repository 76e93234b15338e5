// Shared lighting for the lit shaders (textually included by imumocap.render.scene).
// Everything is in world coordinates (Z up); one directional light plus a sky/ground ambient.
uniform vec3 u_light_dir_world;   // unit vector pointing TO the light
uniform vec3 u_light_colour;
uniform vec3 u_sky_colour;
uniform vec3 u_ground_colour;
uniform vec3 u_eye_world;
uniform sampler2DShadow u_shadow_map;
uniform float u_shadow_on;        // 0 = no shadow map bound
uniform float u_shadow_texel;     // 1 / shadow map side

// Fraction of the directional light that reaches a point (1 = fully lit).
float light_visibility(vec4 pos_light, float n_dot_l) {
    if (u_shadow_on < 0.5) {
        return 1.0;
    }
    vec3 uvz = pos_light.xyz / pos_light.w * 0.5 + 0.5;
    if (any(lessThan(uvz.xy, vec2(0.0))) || any(greaterThan(uvz.xy, vec2(1.0))) || uvz.z > 1.0) {
        return 1.0;
    }
    // Slope-scaled bias against acne; one bilinear-compare tap (2x2 texels, hardware PCF)
    // keeps the edge soft at the cost of a single texture fetch.
    float bias = (1.5 + 3.0 * (1.0 - clamp(n_dot_l, 0.0, 1.0))) * u_shadow_texel;
    return texture(u_shadow_map, vec3(uvz.xy, uvz.z - bias));
}

// Blinn-Phong with a metallic term: metals tint their highlight and reflect a fake environment
// (sky above the horizon, floor below), which is what makes brushed-steel read as metal.
vec3 shade(vec3 base, float metal, float shininess, vec3 n, vec3 p_world, vec4 pos_light) {
    vec3 v = normalize(u_eye_world - p_world);
    if (dot(n, v) < 0.0) {
        n = -n;   // back faces (walls seen from outside) shade like their front
    }
    vec3 l = u_light_dir_world;
    float n_dot_l = dot(n, l);
#ifdef SELF_SHADOW
    float vis = light_visibility(pos_light, n_dot_l);
#else
    float vis = 1.0;
#endif
    vec3 h = normalize(l + v);
    float diffuse = max(n_dot_l, 0.0) * vis;
    // Schlick's rational stand-in for pow(n.h, shininess) (no exp/log per pixel).
    float nh = max(dot(n, h), 0.0);
    float spec = nh / (shininess - shininess * nh + nh) * (shininess + 8.0) / 25.0 * vis;
    vec3 f0 = mix(vec3(0.04), base, metal);
    float fv = 1.0 - max(dot(n, v), 0.0);
    float fv2 = fv * fv;
    float fresnel = fv2 * fv2 * fv;
    vec3 ambient = mix(u_ground_colour, u_sky_colour, 0.5 + 0.5 * n.z);
    vec3 r = reflect(-v, n);
    vec3 env = mix(u_ground_colour, u_sky_colour * 1.6, smoothstep(-0.25, 0.35, r.z));
    vec3 colour = base * (1.0 - 0.55 * metal) * (ambient + u_light_colour * diffuse);
    colour += u_light_colour * spec * f0;
    colour += env * mix(f0, vec3(1.0), fresnel) * (0.25 + 0.55 * metal);
    return colour;
}

vec3 to_display(vec3 linear) {
    // Soft roll-off of highlights, then gamma 2 (sqrt is much cheaper than pow on a software
    // rasteriser and indistinguishable here).
    return sqrt(clamp(linear / (1.0 + 0.3 * linear), 0.0, 1.0));
}
