#version 330
// Camera-frame positions (x to the image's left, y up, z depth) projected by eq. (2);
// clip coordinates are chosen so that GL's rasteriser reproduces X = X0 - fx x / z exactly.
uniform vec4 intrinsics;   // fx, fy, X0, Y0
uniform vec2 image_size;   // width, height
uniform vec2 depth_range;  // near, far (mm)
in vec3 in_position;
in vec2 in_uv;
in float in_shade;
in vec2 in_photo_uv;
in float in_interior;
centroid out float v_shade;
centroid out vec2 v_uv;
out vec2 v_photo_uv;
flat out int v_interior;  // 1 + the object index on the mouth's interior, else 0
out vec3 v_bary;
out float v_depth;
flat out int v_triangle;
void main() {
    float z = in_position.z;
    float n = depth_range.x, f = depth_range.y;
    gl_Position = vec4(
        (2.0 * (intrinsics.z + 0.5) / image_size.x - 1.0) * z - 2.0 * intrinsics.x / image_size.x * in_position.x,
        (1.0 - 2.0 * (intrinsics.w + 0.5) / image_size.y) * z + 2.0 * intrinsics.y / image_size.y * in_position.y,
        (f + n) / (f - n) * z - 2.0 * f * n / (f - n),
        z);
    // for the geometry pass, drawn one corner a vertex (the colour pass, drawn indexed,
    // must not read v_bary or v_triangle; drawn with the geometry's corners, it may)
    int corner = gl_VertexID % 3;
    v_bary = vec3(corner == 0, corner == 1, corner == 2);
    v_triangle = gl_VertexID / 3;
    v_shade = in_shade;
    v_uv = in_uv;
    v_photo_uv = in_photo_uv;
    v_interior = int(in_interior + 0.5);
    v_depth = z;
}
