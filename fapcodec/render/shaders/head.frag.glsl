#version 330
// Colour: the model's texture times the shading baked on the neutral surface, or the
// person's photo where frame 0 saw this surface point (the photo carries its own light):
// seen when the point's depth in frame 0 is not behind the depth frame 0 saw there.
// Geometry: barycentric coordinates (eq. 6), depth z (eq. 9) and the triangle index.
uniform sampler2D albedo;
uniform sampler2D photo;
uniform sampler2D photo_depth;
uniform bool use_photo;
uniform float depth_tolerance;
uniform float interior_shade;
centroid in float v_shade;
centroid in vec2 v_uv;
in vec2 v_photo_uv;
in float v_photo_depth;
in float v_interior;
in vec3 v_bary;
in float v_depth;
flat in int v_triangle;
layout(location = 0) out vec4 out_colour;
layout(location = 1) out vec4 out_geometry;
void main() {
    vec3 colour = texture(albedo, v_uv).rgb * v_shade;
    if (use_photo) {
        bool outside = any(lessThan(v_photo_uv, vec2(0.0))) || any(greaterThan(v_photo_uv, vec2(1.0)));
        float seen = texture(photo_depth, v_photo_uv).r;
        // outside frame 0's picture the nearest edge of the photo is the best guess
        if (outside || (seen > 0.0 && v_photo_depth <= seen + depth_tolerance)) {
            colour = texture(photo, v_photo_uv).rgb;
        } else if (v_interior > 0.5) {
            colour *= interior_shade;  // a real mouth's inside is lit through the lips only
        }
    }
    out_colour = vec4(colour, 1.0);
    out_geometry = vec4(v_bary.x, v_bary.y, v_depth, float(v_triangle + 1));  // 0 = background
}
