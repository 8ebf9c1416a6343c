#version 330
// Colour: texture times the shading baked on the neutral surface.
// Geometry: barycentric coordinates (eq. 6), depth z (eq. 9) and the triangle index.
uniform sampler2D albedo;
in float v_shade;
in vec2 v_uv;
in vec3 v_bary;
in float v_depth;
flat in int v_triangle;
layout(location = 0) out vec4 out_colour;
layout(location = 1) out vec4 out_geometry;
void main() {
    vec3 colour = texture(albedo, v_uv).rgb * v_shade;
    out_colour = vec4(colour, 1.0);
    out_geometry = vec4(v_bary.x, v_bary.y, v_depth, float(v_triangle + 1));  // 0 = background
}
