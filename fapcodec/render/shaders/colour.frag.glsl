#version 330
// The model's texture times the shading baked on the neutral surface, or the person's
// photo (frame 0 projected onto the surface; it carries its own light). With the photo,
// a point of the mouth's interior (v_interior: 1 + its object's index) shows the photo
// only where frame 0 showed that object at the point's projection (the photo's alpha,
// the same index), elsewhere the model's own colour brought to the person's: there the
// photo holds only what covered the point, the lips (fapcodec/render/appearance.py),
// lit by the share of the light the lips' opening lets in (interior_light).
uniform sampler2D albedo;
uniform sampler2D photo;
uniform bool use_photo;
uniform float interior_gain;
uniform float interior_light;
centroid in float v_shade;
centroid in vec2 v_uv;
in vec2 v_photo_uv;
flat in int v_interior;
out vec4 out_colour;
void main() {
    vec3 own = texture(albedo, v_uv).rgb * v_shade;
    vec3 colour = own;
    if (use_photo) {
        // outside frame 0's picture the photo's nearest edge (clamped) is the best guess
        colour = texture(photo, v_photo_uv).rgb;
        if (v_interior > 0) {
            // the nearest pixel, unfiltered: an object's index does not blend
            ivec2 size = textureSize(photo, 0);
            ivec2 pixel = clamp(ivec2(floor(v_photo_uv * vec2(size))), ivec2(0), size - 1);
            int seen = int(round(texelFetch(photo, pixel, 0).a * 255.0));
            if (seen != v_interior) {
                colour = own * (interior_gain * interior_light);
            }
        }
    }
    out_colour = vec4(colour, 1.0);
}
