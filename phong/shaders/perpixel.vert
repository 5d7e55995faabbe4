// Per-pixel lighting, vertex stage: eye-space position and normal (and the world
// position, for the shadow test) for the rasterizer to interpolate.
out vec3 lg_p_eye;
out vec3 lg_n_eye;
out vec3 lg_p_world;

void main() {
    lg_p_eye = (gl_ModelViewMatrix * gl_Vertex).xyz;
    lg_n_eye = gl_NormalMatrix * gl_Normal;
    lg_p_world = gl_Vertex.xyz;  // the scene's geometry is in world space
    gl_Position = ftransform();  // the same coverage and depth as fixed function
}
