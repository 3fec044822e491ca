#version 410 core
// render.toon's geometry pass (_toon_gl.ToonGL): the locks (world space, uploaded per
// drawing) and the head (head space, posed here) with their per-vertex codes, as
// _toon.code_colours makes them for the numpy reference, and the same pinhole as
// pyrender's IntrinsicsCamera (P * V * position, float32 uniforms).

layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec3 tangent;  // locks: unit root-to-tip direction; head: zero
layout(location = 3) in float object_id;  // 0 background, 1 head, 2 + k lock k, 255 scalp
layout(location = 4) in vec2 uv;
layout(location = 5) in vec4 colour;

uniform mat4 P;
uniform mat4 V;
uniform mat4 head_pose;  // head space -> world
uniform mat3 head_normal_m;  // inverse transpose of head_pose's linear part
uniform vec3 to_light;  // world, unit
uniform vec3 cam_pos;  // world

out vec4 v_code;  // N.L code, highlight code, id / 255, 1
// PAINT (#defined): 0 the palette only (every lock draw), 1 the head's texture through
// uv, 2 its vertex colours; only what the variant uses is interpolated
#if PAINT == 1
out vec2 v_uv;
#elif PAINT == 2
out vec4 v_colour;
#endif

vec3 unit(vec3 v) {
    float n = length(v);
    return n > 1e-12 ? v / n : v;
}

void main() {
    bool head = object_id < 1.5 || object_id > 254.5;
    vec3 p = head ? (head_pose * vec4(position, 1.0)).xyz : position;
    vec3 n = head ? unit(head_normal_m * normal) : normal;
    float n_dot_l = dot(n, to_light);
    float hl = 0.0;
    if (!head) {
        // Kajiya-Kay: 1 - |T.H|, bright where the lock runs across the half vector
        vec3 h = unit(to_light + unit(cam_pos - p));
        hl = 1.0 - abs(dot(tangent, h));
    }
    v_code = vec4(clamp(0.5 * (n_dot_l + 1.0), 0.0, 1.0), clamp(hl, 0.0, 1.0), object_id / 255.0, 1.0);
#if PAINT == 1
    v_uv = uv;
#elif PAINT == 2
    v_colour = colour;
#endif
    gl_Position = P * V * vec4(p, 1.0);
}
