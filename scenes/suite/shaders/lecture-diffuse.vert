#version 110
// The lecture's diffuse-only shader pair, vertex stage: Lambert's cosine for the
// first light at each vertex (Gouraud), nothing else.
varying vec4 diffuse_color;

void main() {
    vec3 n = normalize(gl_NormalMatrix * gl_Normal);
    vec3 l = normalize(vec3(gl_LightSource[0].position));  // a directional light
    float n_dot_l = max(dot(n, l), 0.0);
    diffuse_color = vec4(gl_FrontMaterial.diffuse.rgb * gl_LightSource[0].diffuse.rgb * n_dot_l,
                         gl_FrontMaterial.diffuse.a);
    gl_Position = ftransform();
}
