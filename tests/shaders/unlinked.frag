#version 120
// Reads a varying the vertex shader does not write: a link error.
varying vec3 colour_from_vertex;

void main() {
    gl_FragColor = vec4(colour_from_vertex, 1.0);
}
