#version 410 core
// render.toon's outline flags, one supersampled pixel of the window, as the numpy
// reference's _toon.shade finds them: an id change marks both of its sides (bit 1, the
// inner lines), one against the background also as silhouette (bit 2); within one
// object a kink or jump of the inverse depth (affine over a plane in screen space),
// relative to itself, marks a fold (bit 1). Only neighbours inside the window count.
// One fragment per S x 1 block of a row (the output's columns, S #defined): the block's
// S pixels share the row's reads, and their flags travel packed, pixel i in channel i,
// so the dilation (toon_dilate.frag) reads a texel per S pixels.

uniform sampler2D surface_tex;  // RGBA8: id, the inverse depth's top 24 bits (toon_geometry.frag)
uniform ivec2 size;  // the window's columns and rows
uniform float depth_edge;  // float32, as numpy makes it

layout(location = 0) out vec4 out_edges;  // channel i: pixel i's bits / 255 (RGBA8: the fast format to fetch)

struct Surface {
    int id;
    float inverse_depth;
};

Surface surface(ivec2 p) {
    uvec4 b = uvec4(texelFetch(surface_tex, p, 0) * 255.0 + 0.5);
    return Surface(int(b.x), uintBitsToFloat((b.y << 8) | (b.z << 16) | (b.w << 24)));
}

// the flags of pixel p from it (c) and its neighbours left, right, down, up (clamped reads)
int flags(ivec2 p, ivec2 hi, Surface c, Surface sl, Surface sr, Surface sd, Surface su) {
    bvec4 inside = bvec4(p.x > 0, p.x < hi.x, p.y > 0, p.y < hi.y);  // neighbours outside do not count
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
    return edges;
}

void main() {
    ivec2 q = ivec2(gl_FragCoord.xy);
    ivec2 hi = size - 1;
    int x0 = q.x * S;
    int y_down = max(q.y - 1, 0), y_up = min(q.y + 1, hi.y);
    Surface row[S + 2];  // the row from the pixel left of the block to the one right of it
    for (int k = 0; k < S + 2; k++) {
        row[k] = surface(ivec2(clamp(x0 - 1 + k, 0, hi.x), q.y));
    }
    vec4 bits = vec4(0.0);
    for (int i = 0; i < S; i++) {
        ivec2 p = ivec2(x0 + i, q.y);
        Surface sd = surface(ivec2(p.x, y_down)), su = surface(ivec2(p.x, y_up));
        bits[i] = float(flags(p, hi, row[i + 1], row[i], row[i + 2], sd, su)) / 255.0;
    }
    out_edges = bits;
}
