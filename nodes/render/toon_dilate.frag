#version 410 core
// render.toon's outline pass 1 of 2: the horizontal half of the round dilations
// (_toon._disk) of the inner and the silhouette flags. One fragment per supersampled row
// and S x 1 block of it (the output's columns): for each of the block's S pixels, how
// far along the row the nearest flag of each kind lies, up to that line's radius (255:
// none that near; radii stay under 255). A disk is exactly {|dx| <= half_width(dy)} over
// its rows, so the vertical half (toon_resolve.frag) finishes it from these distances.
// S, R_INNER, R_SILHOUETTE and R_MAX (the larger) are #defined.

uniform sampler2D edges_tex;  // RGBA8, per S x 1 block: channel i, pixel i's flag bits (toon_edges.frag)
uniform ivec2 size;  // the window, supersampled pixels

// inner, silhouette distance of the block's pixels 0, 1 (and 2, 3 where S > 2), / 255
layout(location = 0) out vec4 out_near;
layout(location = 1) out vec4 out_far;

// The row's pixels x0 .. x0 + S + 2 R_MAX - 1 (x0 = q.x S - R_MAX) lie in the blocks from
// q.x - BEFORE on; pixel k of them is channel (k + SKIP) % S of block (k + SKIP) / S.
const int BEFORE = (R_MAX + S - 1) / S;
const int SKIP = BEFORE * S - R_MAX;
const int BLOCKS = (S + 2 * R_MAX + SKIP + S - 1) / S;

void main() {
    ivec2 q = ivec2(gl_FragCoord.xy);
    int x0 = q.x * S - R_MAX;
    int flags[S + 2 * R_MAX];  // the row's flags the block's pixels reach, read once
    for (int j = 0; j < BLOCKS; j++) {  // constant bounds: unrolled, the indices below constants
        int block = q.x - BEFORE + j;
        ivec4 e = ivec4(texelFetch(edges_tex, ivec2(clamp(block, 0, size.x / S - 1), q.y), 0) * 255.0 + 0.5);
        for (int i = 0; i < S; i++) {
            int k = j * S + i - SKIP;
            if (k >= 0 && k < S + 2 * R_MAX) {
                int x = x0 + k;
                flags[k] = (x >= 0 && x < size.x) ? e[i] : 0;
            }
        }
    }
    float d[8] = float[8](255.0, 255.0, 255.0, 255.0, 255.0, 255.0, 255.0, 255.0);
    for (int i = 0; i < S; i++) {
        int d_in = 255, d_sil = 255;
        for (int dx = -R_MAX; dx <= R_MAX; dx++) {
            int e = flags[i + R_MAX + dx];
            int a = abs(dx);
            if (a <= R_INNER && (e & 1) != 0) {
                d_in = min(d_in, a);
            }
            if (a <= R_SILHOUETTE && (e & 2) != 0) {
                d_sil = min(d_sil, a);
            }
        }
        d[2 * i] = float(d_in);
        d[2 * i + 1] = float(d_sil);
    }
    out_near = vec4(d[0], d[1], d[2], d[3]) / 255.0;
    out_far = vec4(d[4], d[5], d[6], d[7]) / 255.0;
}
