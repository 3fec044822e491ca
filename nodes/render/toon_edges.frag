#version 410 core
// render.toon's outline flags, one supersampled pixel of the window, as the numpy
// reference's _toon.shade finds them: an id change marks both of its sides (bit 1, the
// inner lines), one against the background also as silhouette (bit 2); within one
// object a kink or jump of the inverse depth (affine over a plane in screen space),
// relative to itself, marks a fold (bit 1). Only neighbours inside the window count.

uniform sampler2D surface_tex;  // RGBA8: id, the inverse depth's top 24 bits (toon_geometry.frag)
uniform ivec2 size;  // the window's columns and rows
uniform float depth_edge;  // float32, as numpy makes it

layout(location = 0) out vec4 out_edges;  // R: the bits / 255 (RGBA8: the fast format to fetch)

struct Surface {
    int id;
    float inverse_depth;
};

Surface surface(ivec2 p) {
    uvec4 b = uvec4(texelFetch(surface_tex, p, 0) * 255.0 + 0.5);
    return Surface(int(b.x), uintBitsToFloat((b.y << 8) | (b.z << 16) | (b.w << 24)));
}

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    ivec2 hi = size - 1;
    // neighbours: left, right, down, up (clamped reads; those outside the window do not count)
    ivec2 l = ivec2(max(p.x - 1, 0), p.y), r = ivec2(min(p.x + 1, hi.x), p.y);
    ivec2 d = ivec2(p.x, max(p.y - 1, 0)), u = ivec2(p.x, min(p.y + 1, hi.y));
    bvec4 inside = bvec4(p.x > 0, p.x < hi.x, p.y > 0, p.y < hi.y);
    Surface c = surface(p), sl = surface(l), sr = surface(r), sd = surface(d), su = surface(u);
    int id = c.id;
    ivec4 n_id = ivec4(sl.id, sr.id, sd.id, su.id);
    bvec4 differ = bvec4(ivec4(inside) * ivec4(notEqual(n_id, ivec4(id))));
    bool against_bg = id == 0 ? any(differ) : any(bvec4(ivec4(differ) * ivec4(equal(n_id, ivec4(0)))));
    int edges = (any(differ) ? 1 : 0) | (against_bg ? 2 : 0);
    if (id != 0 && edges == 0) {
        // every neighbour inside the window is this object: a fold where the second
        // difference along the row or the column is large
        float inv = c.inverse_depth;
        precise float limit = depth_edge * inv;
        precise float lap_x = abs(sl.inverse_depth + sr.inverse_depth - 2.0 * inv);
        precise float lap_y = abs(sd.inverse_depth + su.inverse_depth - 2.0 * inv);
        if ((inside.x && inside.y && lap_x > limit) || (inside.z && inside.w && lap_y > limit)) {
            edges = 1;
        }
    }
    out_edges = vec4(float(edges) / 255.0, 0.0, 0.0, 1.0);
}
