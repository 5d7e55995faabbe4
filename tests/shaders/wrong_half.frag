#version 120
// Blinn-Phong with a classic bug: the viewer vector points from the eye to the
// surface (p_eye, not −p_eye), so the half vector and the highlight are wrong.
varying vec3 p_eye;
varying vec3 n_eye;

void main() {
    vec3 n = normalize(n_eye);
    vec4 P = gl_LightSource[0].position;
    vec3 l = normalize(P.w == 0.0 ? P.xyz : P.xyz / P.w - p_eye);
    vec3 h = normalize(l + normalize(p_eye));
    float nl = dot(n, l);
    float spec = nl > 0.0 ? pow(max(dot(n, h), 0.0), gl_FrontMaterial.shininess) : 0.0;
    vec3 color = gl_FrontMaterial.emission.rgb
               + gl_FrontMaterial.ambient.rgb * (gl_LightModel.ambient.rgb + gl_LightSource[0].ambient.rgb)
               + max(nl, 0.0) * gl_FrontMaterial.diffuse.rgb * gl_LightSource[0].diffuse.rgb
               + spec * gl_FrontMaterial.specular.rgb * gl_LightSource[0].specular.rgb;
    gl_FragColor = vec4(color, gl_FrontMaterial.diffuse.a);
}
