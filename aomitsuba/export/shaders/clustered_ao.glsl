// The clustered AO formula (the paper's; aomitsuba.model.state), the one source of both hosts:
// ao_vertex.glsl (GLSL 330 core, "aomitsuba export --format glsl") and the three.js chunk of
// aomitsuba-ao.js (GLSL ES 3.00); aomitsuba.export.chunks puts it into each.
// The host defines AO_M (clusters blended per region), AO_D (reduced dims) and, before this
// chunk (the access to its data is all that differs):
//   int ao_blend_cluster(int i)           the cluster of blend slot i (region r: r*AO_M ..)
//   float ao_blend_weight(int i)          its blend weight
//   float ao_blend_y(int i)               reduced coordinate i (AO_D per slot: i = slot*AO_D + j)
//   float ao_cluster_coefficient(int row, int r, int k, int j)
//                                         coefficient j (0..AO_D) of cluster k of the vertex
//                                         whose coefficients are at row, r its region
// and calls ao_blend(row, r).

// AO = clamp(sum_i w_i (c[k_i,0] + sum_j c[k_i,j+1] y_ij), 0, 1) over the AO_M slots i of
// region r: cluster k_i, blend weight w_i, reduced pose coordinates y_i.
float ao_blend(int row, int r) {
    float ao = 0.0;
    for (int s = 0; s < AO_M; ++s) {
        int i = r * AO_M + s;
        int k = ao_blend_cluster(i);
        float a = ao_cluster_coefficient(row, r, k, 0);
        for (int j = 0; j < AO_D; ++j)
            a += ao_cluster_coefficient(row, r, k, j + 1) * ao_blend_y(i * AO_D + j);
        ao += ao_blend_weight(i) * a;
    }
    return clamp(ao, 0.0, 1.0);
}
