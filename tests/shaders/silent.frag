#version 120
varying vec3 n_eye;

void main() {
    vec3 n = normalize(n_eye);  // computes, writes nothing
}
