#version 330
// Colour: the model's texture times the shading baked on the neutral surface, or the
// person's photo (frame 0 projected onto the surface; it carries its own light).
// Geometry: barycentric coordinates (eq. 6), depth z (eq. 9) and the triangle index.
uniform sampler2D albedo;
uniform sampler2D photo;
uniform bool use_photo;
centroid in float v_shade;
centroid in vec2 v_uv;
in vec2 v_photo_uv;
in vec3 v_bary;
in float v_depth;
flat in int v_triangle;
layout(location = 0) out vec4 out_colour;
layout(location = 1) out vec4 out_geometry;
void main() {
    // outside frame 0's picture the photo's nearest edge (clamped) is the best guess
    vec3 colour = use_photo ? texture(photo, v_photo_uv).rgb : texture(albedo, v_uv).rgb * v_shade;
    out_colour = vec4(colour, 1.0);
    out_geometry = vec4(v_bary.x, v_bary.y, v_depth, float(v_triangle + 1));  // 0 = background
}
