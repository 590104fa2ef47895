#version 330 core
// Precomputed ambient occlusion of a skinned character (aomitsuba; Kirk & Arikan 2006).
// Per vertex:  AO = clamp(sum_i w_i (c[k_i,v,0] + sum_j c[k_i,v,j+1] y_ij), 0, 1)
// over the AO_M active pose clusters k_i of this frame in the vertex's region r, with blend
// weights w_i and reduced pose coordinates y_i from the CPU (aomitsuba.export.glsl.frame_uniforms).
// Each of the AO_R regions has its own clusters, weights and coordinates: its AO_M slots are
// r * AO_M ... r * AO_M + AO_M - 1 of the uniform arrays (AO_R = 1: a ClusteredAO).
//
// Per-vertex data lives in texture buffers indexed by gl_VertexID:
//   ao_region (R8UI, only if AO_R > 1)  the vertex's region r
//   ao_slot   (R32I)  slot of the vertex's coefficients, or -1 for a static vertex
//   ao_static (R32F)  a static vertex's value
//   ao_coef   (R32F | R16F | R8UI)  coefficients, texel ((slot * AO_K + k) * (AO_D + 1) + j)
//   ao_scale, ao_offset  (8-bit only) dequantization c = q * scale + offset, one pair per
//     coefficient column of a region ((r * AO_K + k) * (AO_D + 1) + j; r = 0 when
//     AO_COLUMN_R = 1: columns shared), or per vertex slot and cluster (slot * AO_K + k)
//
// AO_FORMAT: 0 float32, 1 float16, 2 8-bit.  AO_U8_SCHEME: 0 per column, 1 per vertex-cluster.
// The formula (the blend: ao_blend) is the chunk aomitsuba/export/shaders/clustered_ao.glsl, put
// in after the host functions below by aomitsuba.export.chunks (the same text three.js gets in
// aomitsuba-ao.js).
// @DEFINES@

#if AO_R > 1
uniform usamplerBuffer ao_region;
#endif
uniform isamplerBuffer ao_slot;
uniform samplerBuffer ao_static;
#if AO_FORMAT == 2
uniform usamplerBuffer ao_coef;
uniform samplerBuffer ao_scale;
uniform samplerBuffer ao_offset;
#else
uniform samplerBuffer ao_coef;
#endif

uniform int ao_cluster[AO_R * AO_M];         // active clusters of this frame, per region
uniform float ao_weight[AO_R * AO_M];        // their blend weights (sum 1 per region)
#if AO_D > 0
uniform float ao_y[AO_R * AO_M * AO_D];      // reduced coordinates, AO_D per active cluster
#endif

uniform mat4 ao_mvp;
in vec3 in_position;
out float v_ao;

// What the formula reads, from this shader's buffers and uniforms (the chunk's host functions)
int ao_blend_cluster(int i) { return ao_cluster[i]; }
float ao_blend_weight(int i) { return ao_weight[i]; }
float ao_blend_y(int i) {
#if AO_D > 0
    return ao_y[i];
#else
    return 0.0;   // never read: no reduced coordinates
#endif
}

// coefficient j of cluster k of the vertex whose coefficients are in slot "slot", its region "region"
float ao_cluster_coefficient(int slot, int region, int k, int j) {
    int t = (slot * AO_K + k) * (AO_D + 1) + j;
#if AO_FORMAT == 2
    float q = float(texelFetch(ao_coef, t).r);
#if AO_U8_SCHEME == 0 && AO_COLUMN_R > 1
    int p = (region * AO_K + k) * (AO_D + 1) + j;
#elif AO_U8_SCHEME == 0
    int p = k * (AO_D + 1) + j;
#else
    int p = slot * AO_K + k;
#endif
    return q * texelFetch(ao_scale, p).r + texelFetch(ao_offset, p).r;
#else
    return texelFetch(ao_coef, t).r;
#endif
}

// @CLUSTERED_AO@

float ao_value(int vertex) {
    int slot = texelFetch(ao_slot, vertex).r;
    if (slot < 0)
        return clamp(texelFetch(ao_static, vertex).r, 0.0, 1.0);
#if AO_R > 1
    int r = int(texelFetch(ao_region, vertex).r);
#else
    int r = 0;
#endif
    return ao_blend(slot, r);
}

void main() {
    v_ao = ao_value(gl_VertexID);
    gl_Position = ao_mvp * vec4(in_position, 1.0);
}
