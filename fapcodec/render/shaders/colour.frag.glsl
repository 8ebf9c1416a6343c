#version 330
// The model's texture times the shading baked on the neutral surface, or the person's
// photo (frame 0 projected onto the surface; it carries its own light).
uniform sampler2D albedo;
uniform sampler2D photo;
uniform bool use_photo;
centroid in float v_shade;
centroid in vec2 v_uv;
in vec2 v_photo_uv;
out vec4 out_colour;
void main() {
    // outside frame 0's picture the photo's nearest edge (clamped) is the best guess
    vec3 colour = use_photo ? texture(photo, v_photo_uv).rgb : texture(albedo, v_uv).rgb * v_shade;
    out_colour = vec4(colour, 1.0);
}
