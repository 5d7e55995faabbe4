// The local model's lighting equation (OpenGL 2.1 §2.14.1), as phong/lighting.py
// writes it, read from the fixed-function state glLight / glMaterial / glLightModel
// set: gl_LightSource[i], gl_FrontMaterial, gl_BackMaterial, gl_LightModel.
// The including program defines LG_LIGHTS, LG_LOCAL_VIEWER, LG_TWO_SIDE,
// LG_SEPARATE_SPECULAR and LG_SPECULAR_PHONG (0 or 1).

// cos(cutoff) as the float32 threshold phong.lighting.cos_threshold gives (exact
// against the cosine in double), not the driver's rounded spotCosCutoff.
uniform float lg_spot_cos[8];

struct LgMaterial { vec3 a; vec3 d; vec3 s; vec3 e; float shininess; float alpha; };

LgMaterial lg_front() {
    return LgMaterial(gl_FrontMaterial.ambient.rgb, gl_FrontMaterial.diffuse.rgb, gl_FrontMaterial.specular.rgb,
                      gl_FrontMaterial.emission.rgb, gl_FrontMaterial.shininess, gl_FrontMaterial.diffuse.a);
}

LgMaterial lg_back() {
    return LgMaterial(gl_BackMaterial.ambient.rgb, gl_BackMaterial.diffuse.rgb, gl_BackMaterial.specular.rgb,
                      gl_BackMaterial.emission.rgb, gl_BackMaterial.shininess, gl_BackMaterial.diffuse.a);
}

// v/|v|; a zero vector stays zero (no NaN leaves).
vec3 lg_unit(vec3 v) {
    float len = length(v);
    return len > 0.0 ? v / len : vec3(0.0);
}

// x^y for x ≥ 0 with 0^y = 0 (y > 0) and 0^0 = 1, as NumPy and OpenGL give it
// (GLSL's pow is undefined at x = 0).
float lg_pow(float x, float y) {
    return x > 0.0 ? pow(x, y) : (y == 0.0 ? 1.0 : 0.0);
}

// The viewer direction at eye-space point V: the eye at the origin (local viewer)
// or (0, 0, 1) at infinity.
vec3 lg_viewer(vec3 V) {
#if LG_LOCAL_VIEWER
    return lg_unit(-V);
#else
    return vec3(0.0, 0.0, 1.0);
#endif
}

// Light i at eye-space point V with unit normal n and viewer v: its ambient,
// diffuse and specular terms, attenuation and spot factor applied.
void lg_light(int i, vec3 V, vec3 n, vec3 v, LgMaterial m, out vec3 amb, out vec3 dif, out vec3 spe) {
    vec4 P = gl_LightSource[i].position;
    vec3 L;
    float att_spot = 1.0;
    if (P.w == 0.0) {
        L = lg_unit(P.xyz);
    } else {
        vec3 to_light = P.xyz / P.w - V;
        float d = length(to_light);
        L = d > 0.0 ? to_light / d : vec3(0.0);
        float den = gl_LightSource[i].constantAttenuation + gl_LightSource[i].linearAttenuation * d
                  + gl_LightSource[i].quadraticAttenuation * d * d;
        att_spot = 1.0 / max(den, 1e-6);
    }
    // the spot factor applies whenever the cutoff is not 180, directional lights too
    if (gl_LightSource[i].spotCutoff != 180.0) {
        float s = max(-dot(L, lg_unit(gl_LightSource[i].spotDirection)), 0.0);
        att_spot *= s >= lg_spot_cos[i] ? lg_pow(s, gl_LightSource[i].spotExponent) : 0.0;
    }
    amb = m.a * gl_LightSource[i].ambient.rgb * att_spot;
    float nl = dot(n, L);
    dif = (max(nl, 0.0) * m.d) * gl_LightSource[i].diffuse.rgb * att_spot;
#if LG_SPECULAR_PHONG
    float cos_spec = dot(2.0 * nl * n - L, v);  // Phong's r·v (the lecture)
#else
    float cos_spec = dot(n, lg_unit(L + v));  // Blinn's n·h (OpenGL)
#endif
    float spec = nl > 0.0 ? lg_pow(max(cos_spec, 0.0), m.shininess) : 0.0;
    spe = (spec * m.s) * gl_LightSource[i].specular.rgb * att_spot;
}
