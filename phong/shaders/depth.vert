// A shadow map's depth pass: the casters seen from the light.
void main() {
    gl_Position = gl_ModelViewProjectionMatrix * gl_Vertex;
}
