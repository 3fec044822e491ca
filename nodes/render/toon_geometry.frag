#version 410 core
// render.toon's geometry pass, per fragment: the cel colour as the numpy reference's
// _toon.shade makes it from the codes of _toon.code_colours: N.L, the highlight term and
// the id, quantised to 8 bits as the reference's RGBA8 code render quantises them, give
// the tone band by thresholds (in the same float32 arithmetic), and the colour is the
// palette's by id and tone, or for a head with its own colours that colour (texture or
// vertex colours, as pyrender draws them in _toon.CodeRenderer.render_head_colour)
// toned. And, for the outline flags, the id with the inverse depth.

in vec4 v_code;
// PAINT (#defined): 0 the palette only, 1 the head's texture through uv, 2 its vertex colours
#if PAINT == 1
in vec2 v_uv;
uniform sampler2D head_texture;
#elif PAINT == 2
in vec4 v_colour;
#endif
uniform sampler2D palette_tex;  // 4 x 256 RGBA8: (tone slot, id)
uniform int bands;
uniform bool specular;
// float32 constants made by numpy, so comparisons round as the reference's do
uniform float code_scale;  // 2 / 255
uniform float highlight_scale;  // 1 / 255
uniform float shadow_threshold;
uniform float deep_threshold;
uniform float highlight_threshold;  // 1 - specular_width
uniform vec3 tone_factors[4];  // _toon.head_tone_factors

// All RGBA8: llvmpipe fetches that format several times faster than any other.
layout(location = 0) out vec4 out_colour;  // the colour, alpha 1 (0 where nothing is drawn)
// What the outline flags need, in one fetch: the id, and the inverse depth
// (gl_FragCoord.w = 1 / view depth, affine in screen space) as a float32 rounded to its
// top 24 bits (15 mantissa bits: 3e-5 relative, far below the fold threshold).
layout(location = 1) out vec4 out_surface;

const int LIT = 0, SHADOW = 1, DEEP = 2, HIGHLIGHT = 3;
const int HEAD_ID = 1, FIRST_LOCK_ID = 2, SCALP_ID = 255;

void main() {
    // ints, not uints: SIMD CPUs convert and compare signed ints natively
    ivec3 c = ivec3(floor(clamp(v_code.rgb, 0.0, 1.0) * 255.0 + 0.5));
    int id = c.b;
    uint top = (floatBitsToUint(gl_FragCoord.w) + 128u) >> 8;  // rounded (a carry rounds the exponent up)
    out_surface = vec4(uvec4(uint(id), top, top >> 8, top >> 16) & 255u) / 255.0;

    precise float n_dot_l = float(c.r) * code_scale - 1.0;
    int tone = LIT;
    bool shadow = n_dot_l < shadow_threshold;
    if (shadow) {
        tone = SHADOW;
    }
    if (bands >= 3 && n_dot_l < deep_threshold) {
        tone = DEEP;
    }
    if (specular && id >= FIRST_LOCK_ID && !shadow) {
        precise float hl = float(c.g) * highlight_scale;
        if (hl > highlight_threshold) {
            tone = HIGHLIGHT;
        }
    }
    vec3 rgb = floor(texelFetch(palette_tex, ivec2(tone, id), 0).rgb * 255.0 + 0.5);  // 0..255
    // The id is one per triangle, and a 2x2 quad of fragments is one triangle's: the
    // branch is uniform over each quad, so the texture's implicit derivatives (its mip
    // level) are those of the reference's head-only pass, and lock fragments skip it.
#if PAINT != 0
    if (id == HEAD_ID || id == SCALP_ID) {
#if PAINT == 1
        vec4 own = texture(head_texture, v_uv);
#else
        vec4 own = v_colour;
#endif
        if (id == HEAD_ID) {  // (the scalp keeps the hair's shadow tones)
            vec3 hc = floor(clamp(own.rgb, 0.0, 1.0) * 255.0 + 0.5);  // as its RGBA8 render quantises it
            precise vec3 lit = hc * tone_factors[tone];
            rgb = clamp(roundEven(lit), 0.0, 255.0);
        }
    }
#endif
    out_colour = vec4(rgb / 255.0, 1.0);
}
