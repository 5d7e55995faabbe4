// Per-pixel lighting, fragment stage: the interpolated normal renormalized, the
// whole equation at every fragment, each light's diffuse and specular scaled by
// its shadow test, then the colour sum clamped (phong.shading.stage_phong).
in vec3 lg_p_eye;
in vec3 lg_n_eye;
in vec3 lg_p_world;

void main() {
    vec3 n = lg_unit(lg_n_eye);
    LgMaterial m = lg_front();
#if LG_TWO_SIDE
    if (!gl_FrontFacing) {
        m = lg_back();
        n = -n;
    }
#endif
    vec3 v = lg_viewer(lg_p_eye);
    vec3 ambient = m.a * gl_LightModel.ambient.rgb;
    vec3 diffuse = vec3(0.0);
    vec3 specular = vec3(0.0);
    vec3 a_i, d_i, s_i;
    float lit;
    // one block per light, written by phong/glsl.py:
    // @LIGHTS@
    vec3 base = m.e + ambient + diffuse;
#if LG_SEPARATE_SPECULAR
    vec3 color = clamp(base, 0.0, 1.0) + clamp(specular, 0.0, 1.0);
#else
    vec3 color = clamp(base + specular, 0.0, 1.0);
#endif
    gl_FragColor = vec4(clamp(color, 0.0, 1.0), m.alpha);
}
