#version 120
// A student's per-pixel Blinn-Phong, vertex stage: eye-space position and normal.
varying vec3 p_eye;
varying vec3 n_eye;

void main() {
    p_eye = vec3(gl_ModelViewMatrix * gl_Vertex);
    n_eye = gl_NormalMatrix * gl_Normal;
    gl_Position = ftransform();
}
