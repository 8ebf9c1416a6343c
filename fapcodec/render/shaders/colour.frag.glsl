#version 330
// The model's texture times the shading baked on the neutral surface, or the person's
// photo (frame 0 projected onto the surface; it carries its own light). With the photo,
// a point of the mouth's interior (v_interior: 1 + its object's index) shows the photo
// only where frame 0 showed that object at the point's projection (the photo's alpha,
// the same index), elsewhere the model's own colour brought to the person's: there the
// photo holds only what covered the point, the lips (fapcodec/render/appearance.py),
// lit by the share of the light the lips' opening lets in (interior_light); or, once the
// stream has sent pictures of the open mouth (use_mouth), the colour they painted the
// point with (fapcodec/render/appearance.py, InteriorTexture): the object's layer of the
// mouth atlas at the photo's texture coordinate, painted where its alpha is. Alpha tells
// the renderer what a pixel shows (fapcodec/render/renderer.py, INTERIOR_ALPHA): drawn
// single-sampled, the interior's own colour and its outline are smoothed afterwards.
uniform sampler2D albedo;
uniform sampler2D photo;
uniform sampler2D mouth;  // the layers stacked from the top, premultiplied by alpha
uniform int mouth_layers;  // one per interior object
uniform bool use_photo;
uniform bool use_mouth;
uniform float interior_gain;
uniform float interior_light;
uniform float own_alpha;  // INTERIOR_ALPHA's
uniform float painted_alpha;
centroid in float v_shade;
centroid in vec2 v_uv;
in vec2 v_photo_uv;
flat in int v_interior;
layout(location = 0) out vec4 out_colour;
#ifdef WITH_GEOMETRY
// drawn with the geometry pass's corners: its output too (geometry.frag.glsl's)
in vec3 v_bary;
in float v_depth;
flat in int v_triangle;
layout(location = 1) out vec4 out_geometry;
#endif
// the interior object a picture's alpha names at its nearest pixel, unfiltered: an
// object's index does not blend
int seen_in(sampler2D picture, vec2 uv) {
    ivec2 size = textureSize(picture, 0);
    ivec2 pixel = clamp(ivec2(floor(uv * vec2(size))), ivec2(0), size - 1);
    return int(round(texelFetch(picture, pixel, 0).a * 255.0));
}
// outside frame 0's picture, the picture mirrored about its edge pixels (as the surround
// shows it, fapcodec/render/surround.py): hair and walls continue, where the nearest edge
// repeated draws streaks, a band across a head that moved in from beyond the picture
vec2 mirrored(vec2 uv, vec2 size) {
    vec2 pixel = uv * size - 0.5;  // pixel centres on integers
    vec2 last = size - 1.0;
    pixel = last - abs(last - mod(pixel, 2.0 * last));  // reflected again and again
    return (clamp(pixel, vec2(0.0), last) + 0.5) / size;
}
void main() {
    vec3 own = texture(albedo, v_uv).rgb * v_shade;
    vec3 colour = own;
    float alpha = 1.0;
    if (use_photo) {
        colour = texture(photo, mirrored(v_photo_uv, vec2(textureSize(photo, 0)))).rgb;
        if (v_interior > 0 && seen_in(photo, v_photo_uv) != v_interior) {
            colour = own * (interior_gain * interior_light);
            alpha = own_alpha;
            if (use_mouth) {
                // in the object's own layer (stacked from the top): where its nearest texel
                // is painted, the bilinear mean of the painted texels (premultiplied)
                vec2 size = vec2(textureSize(photo, 0));
                vec2 uv = clamp(v_photo_uv, 0.5 / size, 1.0 - 0.5 / size);
                uv.y = (uv.y + float(v_interior - 1)) / float(mouth_layers);
                ivec2 atlas = textureSize(mouth, 0);
                ivec2 texel = clamp(ivec2(floor(uv * vec2(atlas))), ivec2(0), atlas - 1);
                if (texelFetch(mouth, texel, 0).a > 0.5) {
                    vec4 painted = textureLod(mouth, uv, 0.0);
                    colour = painted.rgb / painted.a;
                    alpha = painted_alpha;
                }
            }
        }
    }
    out_colour = vec4(colour, alpha);
#ifdef WITH_GEOMETRY
    out_geometry = vec4(v_bary.x, v_bary.y, v_depth, float(v_triangle + 1));  // 0 = background
#endif
}
