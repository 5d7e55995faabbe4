#version 120
varying vec3 p_eye;
varying vec3 n_eye;

void main() {
    vec3 n = normalize(n_eye);
    gl_FragColor = vec4(n, 1.0) * shade;
}
