#version 120
varying vec3 n_eye;

void main() {
    n_eye = gl_NormalMatrix * normal;
    gl_Position = ftransform();
}
