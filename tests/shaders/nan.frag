#version 120
varying vec3 n_eye;

void main() {
    gl_FragColor = vec4(vec3(sqrt(-1.0 - gl_FragCoord.x)), 1.0);  // NaN everywhere it draws
}
