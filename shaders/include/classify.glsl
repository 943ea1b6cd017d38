// Classification and compositing shared by raycast.comp and fuse.comp. Include after
// BRICKRAY_TABLE(i) is defined: RGBA entry i of the transfer functions' tables.
#ifndef BRICKRAY_CLASSIFY_GLSL
#define BRICKRAY_CLASSIFY_GLSL

// The 1D TF at value v (stored units): entries BRICKRAY_TABLE(base ...), domain x value low, y
// entries per unit, z entries; linear between entries, clamped at the ends.
vec4 tfLookup(int base, vec4 domain, float v) {
    float n = domain.z;
    float x = clamp((v - domain.x) * domain.y, 0.0, n - 1.0);
    int i = min(int(x), int(n) - 2);
    return mix(BRICKRAY_TABLE(base + i), BRICKRAY_TABLE(base + i + 1), x - float(i));
}

// Whether every entry of that table which values in [lo, hi] give weight to (entries a .. b)
// has alpha 0; BRICKRAY_TABLE(visible + i).x counts the entries before i with alpha > 0.
bool tfRangeInvisible(uint visible, vec4 domain, float lo, float hi) {
    float n = domain.z;
    int a = int(clamp((lo - domain.x) * domain.y, 0.0, n - 1.0));
    int b = int(ceil(clamp((hi - domain.x) * domain.y, 0.0, n - 1.0)));
    return BRICKRAY_TABLE(visible + uint(b) + 1u).x == BRICKRAY_TABLE(visible + uint(a)).x;
}

// Opacity for a step of ds mm from an alpha defined per reference length refMm:
// 1 - (1 - a)^(ds / refMm) = -expm1(log1p(-a) ds / refMm), with series where float exp/log lose
// the small values (a nearly transparent medium over 10^4 steps: 7% error otherwise).
float correctAlphaTo(float a, float ds, float refMm) {
    if (a <= 0.0) return 0.0;
    if (a >= 1.0) return 1.0;
    float l = a < 1e-3 ? -a * (1.0 + a * (0.5 + a / 3.0)) : log(1.0 - a);  // log1p(-a)
    float x = l * ds / refMm;                                              // <= 0
    return x > -1e-3 ? -x * (1.0 + x * (0.5 + x / 6.0)) : 1.0 - exp(x);    // -expm1(x)
}

// Front-to-back "over" of premultiplied k with compensated (Kahan) sums: thousands of tiny
// contributions keep their digits. `precise` keeps the compiler from reassociating the
// compensation away.
void over(inout vec3 C, inout float A, inout vec3 cC, inout float cA, vec4 k) {
    precise vec3 yc = (1.0 - A) * k.rgb - cC;
    precise vec3 tc = C + yc;
    cC = (tc - C) - yc;
    C = tc;
    precise float ya = (1.0 - A) * k.a - cA;
    precise float ta = A + ya;
    cA = (ta - A) - ya;
    A = ta;
}

// Blinn-Phong with a headlight (L = V = -dir, two-sided; light: ambient, diffuse, specular,
// shininess), clamped to [0, 1] so premultiplied output keeps colour <= alpha. No normal
// (|grad| ~ 0): ambient + diffuse, unlit by direction.
vec3 shadeHeadlight(vec4 light, vec3 color, vec3 grad, vec3 dir) {
    float gl = length(grad);
    if (gl <= 1e-20) return min(color * (light.x + light.y), vec3(1.0));
    float nl = abs(dot(grad / gl, dir));
    return min(color * (light.x + light.y * nl) + vec3(light.z * pow(nl, light.w)), vec3(1.0));
}

#endif
