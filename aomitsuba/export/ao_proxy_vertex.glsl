#version 330 core
// Proxy-sphere ambient occlusion of a skinned character (aomitsuba.model.proxy).
// Per vertex: skin the rest position and normal with 4 bone influences, sum the analytic
// occlusion of the proxy spheres its dominant bone b lists (ao_count[b] of them, indices
// ao_list[b * AO_L + i]; the fitted model cuts each bone's list to the spheres that matter)
// in 7 groups (the group of sphere s for bone b: ao_group[b * AO_S + s]; 7 = not seen; 6 =
// adjacent) and 3 penetration sums (q = |c - p|^2 / r^2: h_in += max(0, 1 - q) and h_near +=
// max(0, 1 - q/4) over the body part groups, h_adj += max(0, 1 - q) over the adjacent one),
// the bend B = R_p^T R_b - I of the dominant bone b (p = ao_parent[b], R the rotation part of
// the bone matrices), then
//   AO = clamp(c0 + c1..c7 . g + c8 (g0 + .. + g5)^2 + c9..c11 . h + c12..c20 . B, 0, 1).
// Per frame (uniforms): the AO_J skinning matrices (3 rows each, relative to the root bone,
// as aomitsuba.model.spheres.skin_inputs) and the spheres (xyz centre in the same frame,
// w radius^2; aomitsuba.export.proxy.frame_uniforms).
// Per vertex (texture buffers by gl_VertexID): ao_rest, ao_normal (R32F, 3 per vertex),
// ao_joint (R32I, 4), ao_weight (R32F, 4), ao_bone (R8UI), per bone ao_count (R8UI) and
// ao_list (R8UI, AO_L per bone), ao_parent (R8UI), ao_coef (AO_C = 21 per vertex: R32F,
// R16F or R8UI), ao_scale/ao_offset (8-bit: c = q * scale + offset, per dominant bone and
// coefficient: texel bone * AO_C + i).
// AO_FORMAT: 0 float32, 1 float16, 2 8-bit.
// The formula (ao_sphere_occlusion, the sums, the linear combination: ao_proxy) is the chunk
// aomitsuba/export/shaders/proxy_ao.glsl, put in after the host functions below by
// aomitsuba.export.chunks (the same text three.js gets in aomitsuba-ao.js).
// @DEFINES@

uniform samplerBuffer ao_rest;
uniform samplerBuffer ao_normal;
uniform isamplerBuffer ao_joint;
uniform samplerBuffer ao_weight;
uniform usamplerBuffer ao_bone;
uniform usamplerBuffer ao_group;
uniform usamplerBuffer ao_count;
uniform usamplerBuffer ao_list;
uniform usamplerBuffer ao_parent;
#if AO_FORMAT == 2
uniform usamplerBuffer ao_coef;
uniform samplerBuffer ao_scale;
uniform samplerBuffer ao_offset;
#else
uniform samplerBuffer ao_coef;
#endif

uniform vec4 ao_bones[AO_J * 3];
uniform vec4 ao_spheres[AO_S];
uniform mat4 ao_mvp;

out float v_ao;

vec3 fetch3(samplerBuffer b, int v) {
    return vec3(texelFetch(b, 3 * v).r, texelFetch(b, 3 * v + 1).r, texelFetch(b, 3 * v + 2).r);
}

// What the formula reads, from this shader's buffers and uniforms (the chunk's host functions)
int ao_list_length(int bone) { return int(texelFetch(ao_count, bone).r); }
int ao_list_sphere(int bone, int i) { return int(texelFetch(ao_list, bone * AO_L + i).r); }
int ao_sphere_group(int bone, int s) { return int(texelFetch(ao_group, bone * AO_S + s).r); }
vec4 ao_sphere(int s) { return ao_spheres[s]; }
int ao_parent_bone(int bone) { return int(texelFetch(ao_parent, bone).r); }

mat3 ao_bend_rotation(int par, int bone) {
    // mat3() takes columns, so these are R_b^T and R_p^T (the uniforms hold the matrix rows)
    mat3 rbt = mat3(ao_bones[3 * bone].xyz, ao_bones[3 * bone + 1].xyz, ao_bones[3 * bone + 2].xyz);
    mat3 rpt = mat3(ao_bones[3 * par].xyz, ao_bones[3 * par + 1].xyz, ao_bones[3 * par + 2].xyz);
    return rpt * transpose(rbt);  // R_p^T R_b
}

float ao_coefficient(int v, int i, int bone) {
#if AO_FORMAT == 2
    return float(texelFetch(ao_coef, v * AO_C + i).r) * texelFetch(ao_scale, bone * AO_C + i).r
        + texelFetch(ao_offset, bone * AO_C + i).r;
#else
    return texelFetch(ao_coef, v * AO_C + i).r;
#endif
}

// @PROXY_AO@

void main() {
    int v = gl_VertexID;
    vec4 p0 = vec4(fetch3(ao_rest, v), 1.0);
    vec3 n0 = fetch3(ao_normal, v);
    vec4 r0 = vec4(0.0), r1 = vec4(0.0), r2 = vec4(0.0);
    for (int k = 0; k < 4; ++k) {
        int j = texelFetch(ao_joint, 4 * v + k).r;
        float w = texelFetch(ao_weight, 4 * v + k).r;
        r0 += w * ao_bones[3 * j];
        r1 += w * ao_bones[3 * j + 1];
        r2 += w * ao_bones[3 * j + 2];
    }
    vec3 p = vec3(dot(r0, p0), dot(r1, p0), dot(r2, p0));
    vec3 n = normalize(vec3(dot(r0.xyz, n0), dot(r1.xyz, n0), dot(r2.xyz, n0)));
    int bone = int(texelFetch(ao_bone, v).r);
    v_ao = ao_proxy(v, bone, p, n);
    gl_Position = ao_mvp * vec4(p, 1.0);
}
