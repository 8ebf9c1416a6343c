#version 330
// What the analysis needs of the visible surface point: barycentric coordinates (eq. 6),
// depth z (eq. 9) and the triangle index. No texture is read (with the colour's
// shader the pass took 10.7 instead of 7.8 ms at CIF, `python -m benchmarks.draws`).
in vec3 v_bary;
in float v_depth;
flat in int v_triangle;
out vec4 out_geometry;
void main() {
    out_geometry = vec4(v_bary.x, v_bary.y, v_depth, float(v_triangle + 1));  // 0 = background
}
