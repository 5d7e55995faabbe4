#version 110
// The lecture's diffuse-only shader pair, fragment stage: the interpolated colour.
varying vec4 diffuse_color;

void main() {
    gl_FragColor = diffuse_color;
}
