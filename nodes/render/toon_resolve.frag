#version 410 core
// render.toon's last pass, one output pixel: the colours of its S x S supersampled
// pixels (toon_geometry.frag's, the background where nothing was drawn), the ink where
// the outline flags' round dilation reaches (its vertical half here, from
// toon_dilate.frag's row distances, one texel a row for the whole block), and the box
// filter over the block with the numpy reference's integer rounding,
// (sum + S*S/2) / (S*S). S, R_MAX and the two disks as half widths per row offset
// (HALF_INNER, HALF_SILHOUETTE: int[2 R_MAX + 1], -1 outside the disk) are #defined.

uniform sampler2D colour_tex;  // RGBA8: the cel colours, alpha 0 where nothing was drawn
// RGBA8, per row: the inner, silhouette distances of the block's pixels 0, 1 (near) and
// 2, 3 (far, where S > 2), / 255
uniform sampler2D near_tex;
uniform sampler2D far_tex;
uniform sampler2D background_tex;  // the output-sized background, row 0 at the top

uniform ivec2 size;  // the window, supersampled pixels
uniform ivec2 origin;  // the window's top left (column, row) in the output frame
uniform vec3 ink;  // 0..255

layout(location = 0) out vec4 out_colour;

const int half_inner[2 * R_MAX + 1] = HALF_INNER;
const int half_silhouette[2 * R_MAX + 1] = HALF_SILHOUETTE;

vec3 shaded(ivec2 p, vec3 background) {
    vec4 c = texelFetch(colour_tex, p, 0);
    return c.a > 0.5 ? floor(c.rgb * 255.0 + 0.5) : background;
}

void main() {
    ivec2 q = ivec2(gl_FragCoord.xy);
    int top = size.y / S - 1 - q.y;  // output rows from the window's top
    vec3 background = floor(texelFetch(background_tex, origin + ivec2(q.x, top), 0).rgb * 255.0 + 0.5);
    uint line[S];  // per column of the block, bit j: its row j is inked
    for (int i = 0; i < S; i++) {
        line[i] = 0u;
    }
    for (int k = -R_MAX; k < S + R_MAX; k++) {  // the rows the block's disks reach
        int y = q.y * S + k;
        ivec2 at = ivec2(q.x, clamp(y, 0, size.y - 1));
        bool row_in = y >= 0 && y < size.y;
        ivec4 near = row_in ? ivec4(texelFetch(near_tex, at, 0) * 255.0 + 0.5) : ivec4(255);
        ivec4 far = S > 2 && row_in ? ivec4(texelFetch(far_tex, at, 0) * 255.0 + 0.5) : ivec4(255);
        for (int i = 0; i < S; i++) {
            ivec2 d = i == 0 ? near.xy : i == 1 ? near.zw : i == 2 ? far.xy : far.zw;  // (inner, silhouette)
            int d_in = d.x, d_sil = d.y;
            for (int j = 0; j < S; j++) {
                int dy = k - j;
                if (dy >= -R_MAX && dy <= R_MAX
                    && (d_in <= half_inner[dy + R_MAX] || d_sil <= half_silhouette[dy + R_MAX])) {
                    line[i] |= 1u << uint(j);
                }
            }
        }
    }
    uvec3 acc = uvec3(0u);
    for (int i = 0; i < S; i++) {
        for (int j = 0; j < S; j++) {
            ivec2 p = q * S + ivec2(i, j);
            vec3 rgb = (line[i] & (1u << uint(j))) != 0u ? ink : shaded(p, background);
            acc += uvec3(rgb);
        }
    }
    const uint n = uint(S * S);
    out_colour = vec4(vec3((acc + n / 2u) / n) / 255.0, 1.0);
}
