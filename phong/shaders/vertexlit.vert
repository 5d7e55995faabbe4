// Flat and Gouraud lighting as a program, for what fixed function cannot draw:
// shadow maps (the multipass of phong.shading: an ambient + emission colour and one
// colour per light, each clamped at the vertex, the light colours masked by the
// shadow test per fragment) and Phong's r·v specular. Each side is lit (two-sided
// lighting picks one per fragment, as gl_FrontColor / gl_BackColor do); LG_INTERP
// is `flat` (the provoking vertex: the last) or `smooth`.
LG_INTERP out vec3 lg_front_color[LG_COLORS];
#if LG_TWO_SIDE
LG_INTERP out vec3 lg_back_color[LG_COLORS];
#endif
out vec3 lg_p_world;

void lg_side(vec3 V, vec3 n, vec3 v, LgMaterial m, out vec3 c[LG_COLORS]) {
    vec3 ambient = m.a * gl_LightModel.ambient.rgb;
    vec3 diffuse = vec3(0.0), specular = vec3(0.0);
    vec3 a_i, d_i, s_i;
    for (int i = 0; i < LG_LIGHTS; ++i) {
        lg_light(i, V, n, v, m, a_i, d_i, s_i);
        ambient += a_i;
#if LG_SHADOWS
        c[i + 1] = clamp(d_i + s_i, 0.0, 1.0);
#else
        diffuse += d_i;
        specular += s_i;
#endif
    }
#if LG_SHADOWS
    c[0] = clamp(m.e + ambient, 0.0, 1.0);
#elif LG_SEPARATE_SPECULAR
    c[0] = clamp(m.e + ambient + diffuse, 0.0, 1.0) + clamp(specular, 0.0, 1.0);
#else
    c[0] = clamp(m.e + ambient + diffuse + specular, 0.0, 1.0);
#endif
}

void main() {
    vec3 V = (gl_ModelViewMatrix * gl_Vertex).xyz;
    vec3 n = lg_unit(gl_NormalMatrix * gl_Normal);
    vec3 v = lg_viewer(V);
    lg_side(V, n, v, lg_front(), lg_front_color);
#if LG_TWO_SIDE
    lg_side(V, -n, v, lg_back(), lg_back_color);
#endif
    lg_p_world = gl_Vertex.xyz;
    gl_Position = ftransform();
}
