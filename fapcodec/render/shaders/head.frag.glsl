#version 330
// Colour: the model's texture times the shading baked on the neutral surface, blended with
// the person's photo where the first frame saw the surface (the photo carries its own light).
// Geometry: barycentric coordinates (eq. 6), depth z (eq. 9) and the triangle index.
uniform sampler2D albedo;
uniform sampler2D photo;
in float v_shade;
in vec2 v_uv;
in vec2 v_photo_uv;
in float v_photo_weight;
in vec3 v_bary;
in float v_depth;
flat in int v_triangle;
layout(location = 0) out vec4 out_colour;
layout(location = 1) out vec4 out_geometry;
void main() {
    vec3 model_colour = texture(albedo, v_uv).rgb * v_shade;
    vec3 colour = mix(model_colour, texture(photo, v_photo_uv).rgb, v_photo_weight);
    out_colour = vec4(colour, 1.0);
    out_geometry = vec4(v_bary.x, v_bary.y, v_depth, float(v_triangle + 1));  // 0 = background
}
