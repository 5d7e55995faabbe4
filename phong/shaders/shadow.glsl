// The shadow-map test of phong/shadowmap.py: per light one view (orthographic or
// perspective) or six (a cube of 90° views, chosen by the major axis of p − light),
// each a layer of that light's depth texture; percentage-closer filtering over
// lg_pcf × lg_pcf texels, off-map texels and points outside the frustum lit.

uniform int lg_shadow_kind[LG_LIGHTS];  // 0: no map (lit), 1: perspective, 2: orthographic, 3: cube
uniform vec3 lg_cube_origin[LG_LIGHTS];  // world
uniform mat4 lg_view_from_world[LG_VIEWS];  // light i's views at 6i … 6i + 5
uniform vec4 lg_view_frustum[LG_VIEWS];  // half extents (ortho) or tangents, near, far
uniform int lg_shadow_size;
uniform int lg_pcf;

float lg_view_lit(sampler2DArray map, int layer, int view, bool ortho, vec3 p_world) {
    vec3 p = (lg_view_from_world[view] * vec4(p_world, 1.0)).xyz;
    vec4 fr = lg_view_frustum[view];
    float lam = -p.z;
    float n = fr.z, f = fr.w;
    vec2 ndc = ortho ? p.xy / fr.xy : p.xy / ((lam > 0.0 ? lam : 1.0) * fr.xy);
    if (!(lam >= n && lam <= f && abs(ndc.x) <= 1.0 && abs(ndc.y) <= 1.0))
        return 1.0;
    float z = ortho ? (lam - n) / (f - n) : f / (f - n) - f * n / ((f - n) * max(lam, 1e-30));
    int S = lg_shadow_size;
    int col = int(floor((ndc.x + 1.0) * 0.5 * float(S)));
    int row = int(floor((1.0 - ndc.y) * 0.5 * float(S)));  // from the top, as phong's maps are stored
    int lo = -((lg_pcf - 1) / 2);
    float lit = 0.0;
    for (int dr = lo; dr < lo + lg_pcf; ++dr) {
        for (int dc = lo; dc < lo + lg_pcf; ++dc) {
            int r = row + dr, c = col + dc;
            if (r < 0 || r >= S || c < 0 || c >= S)
                lit += 1.0;
            else
                lit += z <= texelFetch(map, ivec3(c, S - 1 - r, layer), 0).r ? 1.0 : 0.0;
        }
    }
    return lit / float(lg_pcf * lg_pcf);
}

float lg_shadow(sampler2DArray map, int i, vec3 p_world) {
    int kind = lg_shadow_kind[i];
    if (kind == 0)
        return 1.0;
    if (kind != 3)
        return lg_view_lit(map, 0, 6 * i, kind == 2, p_world);
    vec3 d = p_world - lg_cube_origin[i];
    vec3 a = abs(d);
    int axis = (a.x >= a.y && a.x >= a.z) ? 0 : (a.y >= a.z ? 1 : 2);
    int face = 2 * axis + (d[axis] < 0.0 ? 1 : 0);  // +x −x +y −y +z −z
    return lg_view_lit(map, face, 6 * i + face, false, p_world);
}
