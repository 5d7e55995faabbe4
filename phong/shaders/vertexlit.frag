// Flat and Gouraud lighting as a program, fragment stage: the interpolated
// colours, each light's masked by its shadow test, summed and clamped.
LG_INTERP in vec3 lg_front_color[LG_COLORS];
#if LG_TWO_SIDE
LG_INTERP in vec3 lg_back_color[LG_COLORS];
#endif
in vec3 lg_p_world;

vec3 lg_color(int k) {
#if LG_TWO_SIDE
    return gl_FrontFacing ? lg_front_color[k] : lg_back_color[k];
#else
    return lg_front_color[k];
#endif
}

void main() {
    vec3 color = lg_color(0);
    // one line per light, written by phong/glsl.py:
    // @LIGHTS@
#if LG_TWO_SIDE
    float alpha = gl_FrontFacing ? gl_FrontMaterial.diffuse.a : gl_BackMaterial.diffuse.a;
#else
    float alpha = gl_FrontMaterial.diffuse.a;
#endif
    gl_FragColor = vec4(clamp(color, 0.0, 1.0), alpha);
}
