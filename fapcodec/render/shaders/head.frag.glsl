#version 330
// Colour: texture under a fixed ambient + directional light in the camera frame.
// Geometry: barycentric coordinates (eq. 6), depth z (eq. 9) and the triangle index.
uniform sampler2D albedo;
uniform vec3 light_direction;  // towards the light, camera frame, unit length
uniform vec2 light_mix;        // ambient, diffuse
in vec3 v_normal;
in vec2 v_uv;
in vec3 v_bary;
in float v_depth;
flat in int v_triangle;
layout(location = 0) out vec4 out_colour;
layout(location = 1) out vec4 out_geometry;
void main() {
    vec3 n = normalize(v_normal);
    float lambert = abs(dot(n, light_direction));
    vec3 colour = texture(albedo, v_uv).rgb * (light_mix.x + light_mix.y * lambert);
    out_colour = vec4(colour, 1.0);
    out_geometry = vec4(v_bary.x, v_bary.y, v_depth, float(v_triangle + 1));  // 0 = background
}
