// The proxy-sphere AO formula (aomitsuba.model.spheres), the one source of both hosts:
// ao_proxy_vertex.glsl (GLSL 330 core, "aomitsuba export --format glsl") and the three.js
// chunk of aomitsuba-ao.js (GLSL ES 3.00); aomitsuba.export.chunks puts it into each.
// The host defines, before this chunk (the access to its data is all that differs):
//   int ao_list_length(int bone)          how many spheres the bone's list holds
//   int ao_list_sphere(int bone, int i)   its i-th sphere
//   int ao_sphere_group(int bone, int s)  the group of sphere s for the bone (7: not seen,
//                                         6: adjacent, 0..5: body parts)
//   vec4 ao_sphere(int s)                 posed centre (the frame of p), radius^2
//   int ao_parent_bone(int bone)          bone_parent
//   mat3 ao_bend_rotation(int par, int bone)     R_p^T R_b in the rig's (Z-up) frame
//   float ao_coefficient(int v, int i, int bone) coefficient i (0..20) of vertex v, bone its
//                                         dominant bone (the 8-bit grid's row)
// and calls ao_proxy(v, bone, p, n) with the skinned position p and unit normal n.

const float AO_PI = 3.14159265358979;

// Cosine-weighted share of the hemisphere (normal n) a sphere covers: c = cos of the angle
// between n and the direction to its centre, s = sin^2 of its angular radius (< 1).
float ao_sphere_occlusion(float c, float s) {
    if (c * c > s) return s * max(c, 0.0);
    float sin_t = sqrt(max(1.0 - c * c, 1e-12));
    float x = sqrt(1.0 / s - 1.0);
    float y = clamp(-x * c / sin_t, -1.0, 1.0);
    float st = sin_t * sqrt(max(1.0 - y * y, 0.0));
    return max(((c * acos(y) - x * st) * s + atan(st / x)) / AO_PI, 0.0);
}

// AO = clamp(c0 + c1..c7 . g + c8 (g0 + .. + g5)^2 + c9..c11 . h + c12..c20 . B, 0, 1): g the
// occlusion of the bone's listed spheres summed per group, h = (h_in, h_near, h_adj) the
// penetration sums (q = |c - p|^2 / r^2: max(0, 1 - q) and max(0, 1 - q/4) over the body part
// groups, max(0, 1 - q) over the adjacent one), B = R_p^T R_b - I the dominant bone's bend.
float ao_proxy(int v, int bone, vec3 p, vec3 n) {
    float g[7] = float[7](0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    vec3 h = vec3(0.0);
    int listed = ao_list_length(bone);
    for (int i = 0; i < listed; ++i) {
        int s = ao_list_sphere(bone, i);
        int grp = ao_sphere_group(bone, s);
        if (grp < 7) {
            vec4 sphere = ao_sphere(s);
            vec3 d = sphere.xyz - p;
            float dd = max(dot(d, d), 1e-12);
            g[grp] += ao_sphere_occlusion(dot(d, n) * inversesqrt(dd), min(sphere.w / dd, 0.999));
            float q = dot(d, d) / sphere.w;
            if (grp == 6) h.z += max(1.0 - q, 0.0);
            else h.xy += max(vec2(1.0) - vec2(q, 0.25 * q), vec2(0.0));
        }
    }
    mat3 bend = ao_bend_rotation(ao_parent_bone(bone), bone);  // entry (row i, column k): bend[k][i]
    float t = g[0] + g[1] + g[2] + g[3] + g[4] + g[5];
    float ao = ao_coefficient(v, 0, bone) + ao_coefficient(v, 8, bone) * t * t;
    for (int i = 0; i < 7; ++i) ao += ao_coefficient(v, i + 1, bone) * g[i];
    for (int i = 0; i < 3; ++i) ao += ao_coefficient(v, 9 + i, bone) * h[i];
    for (int i = 0; i < 3; ++i)
        for (int k = 0; k < 3; ++k)
            ao += ao_coefficient(v, 12 + 3 * i + k, bone) * (bend[k][i] - (i == k ? 1.0 : 0.0));
    return clamp(ao, 0.0, 1.0);
}
