#version 330 core
// The same per-pixel Blinn-Phong, core style: lightgap_* attributes and uniforms.
in vec3 lightgap_position;
in vec3 lightgap_normal;
uniform mat4 lightgap_model_view;
uniform mat4 lightgap_model_view_projection;
uniform mat3 lightgap_normal_matrix;
out vec3 p_eye;
out vec3 n_eye;

void main() {
    p_eye = vec3(lightgap_model_view * vec4(lightgap_position, 1.0));
    n_eye = lightgap_normal_matrix * lightgap_normal;
    gl_Position = lightgap_model_view_projection * vec4(lightgap_position, 1.0);
}
