// A shadow map's depth pass: window depth plus the polygon offset of
// phong/shadowmap.py, stored = z_w + slope_bias·m + bias with
// m = max(|∂z_w/∂x_w|, |∂z_w/∂y_w|) (capped at 1, an edge-on triangle).
uniform float lg_bias;
uniform float lg_slope_bias;

void main() {
    float z = gl_FragCoord.z;
    float m = min(max(abs(dFdx(z)), abs(dFdy(z))), 1.0);
    gl_FragDepth = z + lg_slope_bias * m + lg_bias;
}
