#version 120
// A student's per-pixel Blinn-Phong for one light (directional or positional,
// no attenuation or spot), the infinite viewer, global ambient and emission.
varying vec3 p_eye;
varying vec3 n_eye;

void main() {
    vec3 n = normalize(n_eye);
    vec4 P = gl_LightSource[0].position;
    vec3 l = normalize(P.w == 0.0 ? P.xyz : P.xyz / P.w - p_eye);
    vec3 h = normalize(l + vec3(0.0, 0.0, 1.0));
    float nl = dot(n, l);
    float spec = nl > 0.0 ? pow(max(dot(n, h), 0.0), gl_FrontMaterial.shininess) : 0.0;
    vec3 color = gl_FrontMaterial.emission.rgb
               + gl_FrontMaterial.ambient.rgb * (gl_LightModel.ambient.rgb + gl_LightSource[0].ambient.rgb)
               + max(nl, 0.0) * gl_FrontMaterial.diffuse.rgb * gl_LightSource[0].diffuse.rgb
               + spec * gl_FrontMaterial.specular.rgb * gl_LightSource[0].specular.rgb;
    gl_FragColor = vec4(color, gl_FrontMaterial.diffuse.a);
}
