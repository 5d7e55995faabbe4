#version 330 core
in vec3 p_eye;
in vec3 n_eye;
uniform vec4 lightgap_light_position[8];
uniform vec4 lightgap_light_ambient[8];
uniform vec4 lightgap_light_diffuse[8];
uniform vec4 lightgap_light_specular[8];
uniform vec4 lightgap_scene_ambient;
uniform vec4 lightgap_front_ambient;
uniform vec4 lightgap_front_diffuse;
uniform vec4 lightgap_front_specular;
uniform vec4 lightgap_front_emission;
uniform float lightgap_front_shininess;
out vec4 color;

void main() {
    vec3 n = normalize(n_eye);
    vec4 P = lightgap_light_position[0];
    vec3 l = normalize(P.w == 0.0 ? P.xyz : P.xyz / P.w - p_eye);
    vec3 h = normalize(l + vec3(0.0, 0.0, 1.0));
    float nl = dot(n, l);
    float spec = nl > 0.0 ? pow(max(dot(n, h), 0.0), lightgap_front_shininess) : 0.0;
    vec3 c = lightgap_front_emission.rgb
           + lightgap_front_ambient.rgb * (lightgap_scene_ambient.rgb + lightgap_light_ambient[0].rgb)
           + max(nl, 0.0) * lightgap_front_diffuse.rgb * lightgap_light_diffuse[0].rgb
           + spec * lightgap_front_specular.rgb * lightgap_light_specular[0].rgb;
    color = vec4(c, lightgap_front_diffuse.a);
}
