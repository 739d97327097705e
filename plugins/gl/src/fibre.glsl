// The `fibre` strand shading model on the GPU: one invocation per strand point writes
// its colour averaged across the fibre and its colour in each quarter of the fibre's
// width, which the ribbon pass then draws. The equations and their numbers [F1] … [F10]
// are stated in engine/src/fibre.rs, whose `radiance` is the CPU half (the average);
// keep the two in step (plugins/gl/tests/ribbons.rs compares them).
#version 450 core
layout(local_size_x = 64) in;
// What the pass reads, as buffer textures over the strands' buffers: llvmpipe fetches
// texels of several invocations without a branch per invocation, where a storage
// buffer read at an index that differs between invocations is a loop over them.
// Per point: its position (after one unused point), absorption and alpha, material
// word and light bytes; and the points to shade (those of the segments drawn),
// `point_count` of them.
uniform samplerBuffer point_texels;
uniform samplerBuffer sigma_texels;
uniform usamplerBuffer material_texels;
uniform usamplerBuffer transmittance_texels;
uniform usamplerBuffer list_texels;
layout(std430, binding = 6) writeonly buffer Shaded { vec4 shaded[]; };
// Per point, its colour in each quarter of the fibre's width (see `across_weights`) over
// its averaged colour, packed (`pack_quarter`): `quarters[i][k]` for h in
// [-1 + k/2, -1/2 + k/2].
layout(std430, binding = 9) writeonly buffer Quarters { uvec4 quarters[]; };
QUARTER_PACKING
uniform uint point_count;
uniform vec3 eye;
uniform vec3 ambient;
uniform int light_count;
uniform vec3 light_position[4];
uniform vec3 light_colour[4];
uniform vec3 light_falloff[4];
// Per material: longitudinal roughness, tilt (radians), index of refraction, azimuthal
// roughness.
uniform vec4 material[16];

const float PI = 3.14159265358979;
const float MIN_TRANSMITTANCE = 1.0 / 256.0;
const float D_F = 0.7;
const float D_B = 0.7;

// The points buffer starts with one unused point (see `RibbonDrawer::upload_strands`).
vec3 P(uint i) { return texelFetch(point_texels, int(i + 1u)).xyz; }

float gaussian(float s, float x) { return exp(-x * x / (2.0 * s * s)) / (s * sqrt(2.0 * PI)); }

// [F2] I0 by its series to ten terms, ln I0 asymptotic beyond 12, d'Eon's lobe of variance
// v (in log space for v <= 0.1), and that lobe with the eye turned `shift` along the fibre.
// The series' terms by products with 1/k², not divisions: llvmpipe divides at a
// fraction of the rate it multiplies, and every point evaluates a dozen of these.
const float INV_K2[9] = float[9](1.0, 1.0 / 4.0, 1.0 / 9.0, 1.0 / 16.0, 1.0 / 25.0, 1.0 / 36.0, 1.0 / 49.0, 1.0 / 64.0, 1.0 / 81.0);
float bessel_i0(float x) {
    float sum = 1.0;
    float term = 1.0;
    float q = 0.25 * x * x;
    for (int k = 0; k < 9; k++) {
        term *= q * INV_K2[k];
        sum += term;
    }
    return sum;
}
// A lobe's variance v as the lobe uses it: 1/v, and the terms of its normalisation
// that depend on v alone, in log space for v <= 0.1 (`norm` is added to the exponent)
// and as a factor beyond. The `m` lobes' variances are the material's, so these are
// worked out once a point rather than once a light and lobe.
struct Width {
    float inv_v;
    float norm;
    bool narrow;
};
Width width_of(float v) {
    Width w;
    w.inv_v = 1.0 / v;
    w.narrow = v <= 0.1;
    // sinh(1/v) for v > 0.1 is at most sinh(10): no overflow.
    if (w.narrow) {
        w.norm = -w.inv_v + 0.69314718 + log(0.5 * w.inv_v);
    } else {
        w.norm = 1.0 / ((0.5 * (exp(w.inv_v) - exp(-w.inv_v))) * 2.0 * v);
    }
    return w;
}
float longitudinal(float cos_i, float sin_i, float cos_o, float sin_o, Width w) {
    float a = cos_i * cos_o * w.inv_v;
    float b = sin_i * sin_o * w.inv_v;
    if (w.narrow) {
        // exp(ln I0(a) − b + norm): past a = 12, ln I0(a) by its asymptotic series
        // a − ln(2πa)/2 + 1/(8a); below, I0(a) itself times the exponential of the rest,
        // so that one exp and at most one log are taken.
        bool big = a > 12.0;
        float ln_i0 = big ? a - 0.5 * log(2.0 * PI * a) + 0.125 / a : 0.0;
        float i0 = big ? 1.0 : bessel_i0(a);
        return i0 * exp(ln_i0 - b + w.norm);
    }
    return exp(-b) * bessel_i0(a) * w.norm;
}
// The eye's direction turned along the fibre by a lobe's shift: its cos (as |cos|,
// as Mitsuba keeps a shift past the pole a valid direction) and sin. The same for
// every light.
vec2 tilted(float cos_o, float sin_o, vec2 shift_sc) {
    return vec2(abs(cos_o * shift_sc.y - sin_o * shift_sc.x), sin_o * shift_sc.y + cos_o * shift_sc.x);
}

// [F3]
// Integer powers by products: llvmpipe turns pow() into an exp2 and a log2, which is
// most of what a short function such as this one costs.
float schlick(float f0, float x) {
    float m = 1.0 - clamp(x, 0.0, 1.0);
    float m2 = m * m;
    return f0 + (1.0 - f0) * (m2 * m2 * m);
}
float pow20(float b) {
    float b2 = b * b;
    float b5 = b2 * b2 * b;
    float b10 = b5 * b5;
    return b10 * b10;
}
// Normal-incidence Fresnel reflectance.
float fresnel0(float ior) {
    float r = (ior - 1.0) / (ior + 1.0);
    return r * r;
}

// [F2]
float longitudinal_width(float beta) { return max(0.726 * beta + 0.812 * beta * beta + 3.7 * pow20(beta), 0.02); }

// [F6]
void attenuations(vec3 sigma_a, float ior, out vec3 a_f, out vec3 a_b, out vec3 big_a_b) {
    float f0 = fresnel0(ior);
    float a0 = 1.0 / ior;
    a_f = (1.0 - f0) * (1.0 - f0) * exp(-sigma_a * 2.0 * sqrt(1.0 - a0 * a0 / 4.0));
    a_b = vec3(f0) + (1.0 - f0) * (1.0 - f0) * f0 * exp(-sigma_a * 4.0 * sqrt(1.0 - 0.75 * a0 * a0));
    vec3 af2 = min(a_f * a_f, vec3(0.9));
    vec3 one = vec3(1.0) - af2;
    big_a_b = min(a_b * af2 / one + a_b * a_b * a_b * af2 / (one * one * one), vec3(1.0));
}

float logistic_cdf(float x, float inv_s) { return 1.0 / (1.0 + exp(-x * inv_s)); }

// The logistic's scale for an azimuthal roughness, as its reciprocal.
float inv_logistic_scale(float beta_n) {
    return 1.0 / (0.626657 * (0.265 * beta_n + 1.194 * beta_n * beta_n + 5.372 * pow20(beta_n) * beta_n * beta_n));
}

// [F4] TRT's azimuthal distribution (`trt_azimuth` in engine/src/fibre.rs), for a
// logistic of scale 1/inv_s.
float trt_azimuth(float phi, float inv_s) {
    const float c = 0.32;
    return (logistic_cdf(phi + c, inv_s) - logistic_cdf(phi - c, inv_s)) * (1.0 / (2.0 * c));
}

// Wraps an angle into [-π, π).
float wrap_pi(float x) { return x - 2.0 * PI * floor((x + PI) * (1.0 / (2.0 * PI))); }

// The logistic distribution of scale 1/inv_s (unnormalised over [-π, π], which the
// ratios below do not need).
float logistic(float x, float inv_s) {
    float e = exp(-abs(x) * inv_s);
    return e * inv_s / ((1.0 + e) * (1.0 + e));
}

// [F10] How R, TT and TRT are spread across the fibre's width. The model above gives
// each lobe's light averaged over the offset h across the fibre (what a pixel that covers
// the whole fibre sees); a pixel that sees only part of a fibre about a pixel wide sees
// the part's own light: R comes from a narrow band of h, TT and TRT from others. Chiang's
// per-h azimuthal terms N_p(φ, h) = A_p(h) D(φ − Φ_p(h)) (Φ_p = 2pγ_t − 2γ_o + pπ,
// h = sin γ_o, sin γ_t = h / η′, A_p from the Fresnel factor and the absorption along
// the path, D logistic) are averaged over each quarter of the width, and each quarter's
// weight is its mean over the whole width's: weights that average to 1, so the averaged
// colour is the model's above and only its distribution across the fibre is new.
//
// What depends on the eye alone is worked out once per point (`Across`): the angles at
// the quarters' edges and A_p at their middles. Per light, D is averaged over a quarter
// as if Φ_p were linear in h there: the logistic's CDF difference between the edges over
// their difference in angle, which follows R's narrow band exactly where sampling would
// miss it.
struct Across {
    float gamma_o[5];
    float gamma_t[5];
    float a_r[4];
    vec3 a_tt[4];
    vec3 a_trt[4];
    // The reciprocal of the logistic's scale.
    float inv_s;
    // Per lobe p and quarter k, Φ_p at the quarter's edges, and 1 over their difference
    // (0 where the quarter spans less than 1e-4 of angle): the same for every light.
    float phi_edge[3][5];
    float inv_span[3][4];
};

// asin(h) at the quarters' edges h = -1, -1/2, 0, 1/2, 1.
const float ASIN_EDGES[5] = float[5](-0.5 * PI, -PI / 6.0, 0.0, PI / 6.0, 0.5 * PI);

Across across_terms(float sin_o, float ior, float inv_s, vec3 sigma_a) {
    Across x;
    x.inv_s = inv_s;
    float cos_o = sqrt(max(1.0 - sin_o * sin_o, 1e-4));
    float eta_p = sqrt(max(ior * ior - sin_o * sin_o, 1e-4)) / cos_o;
    float sin_t = sin_o / ior;
    float cos_t = sqrt(max(1.0 - sin_t * sin_t, 1e-4));
    float f0 = fresnel0(ior);
    for (int e = 0; e < 5; e++) {
        float h = -1.0 + 0.5 * float(e);
        x.gamma_o[e] = ASIN_EDGES[e];
        x.gamma_t[e] = asin(clamp(h / eta_p, -1.0, 1.0));
    }
    for (int p = 0; p < 3; p++) {
        for (int e = 0; e < 5; e++) {
            x.phi_edge[p][e] = 2.0 * float(p) * x.gamma_t[e] - 2.0 * x.gamma_o[e] + float(p) * PI;
        }
        for (int k = 0; k < 4; k++) {
            float span = x.phi_edge[p][k] - x.phi_edge[p][k + 1];
            x.inv_span[p][k] = abs(span) < 1e-4 ? 0.0 : 1.0 / span;
        }
    }
    for (int k = 0; k < 4; k++) {
        float h = -0.75 + 0.5 * float(k);
        float f = schlick(f0, cos_o * sqrt(1.0 - h * h));
        float sg = clamp(h / eta_p, -1.0, 1.0);
        vec3 t = exp(-sigma_a * (2.0 * sqrt(1.0 - sg * sg) / cos_t));
        x.a_r[k] = f;
        x.a_tt[k] = (1.0 - f) * (1.0 - f) * t;
        x.a_trt[k] = x.a_tt[k] * f * t;
    }
    return x;
}

// The mean of the logistic D(φ − Φ_p(h)) over quarter k, for lobe p.
float quarter_mean(Across x, float phi, int p, int k) {
    float x0 = phi - x.phi_edge[p][k];
    float x1 = phi - x.phi_edge[p][k + 1];
    float shift = wrap_pi(0.5 * (x0 + x1)) - 0.5 * (x0 + x1);
    x0 += shift;
    x1 += shift;
    if (x.inv_span[p][k] == 0.0) {
        return logistic(0.5 * (x0 + x1), x.inv_s);
    }
    // cdf(x1) − cdf(x0) as one quotient, (e0 − e1) / ((1 + e0)(1 + e1)) with
    // e = exp(−x/s): one division, not two. The exponents are held within ±40, where the
    // CDF is 0 or 1 to float precision, so that the product cannot overflow.
    float e0 = exp(clamp(-x0 * x.inv_s, -40.0, 40.0));
    float e1 = exp(clamp(-x1 * x.inv_s, -40.0, 40.0));
    return (e0 - e1) / ((1.0 + e0) * (1.0 + e1)) * x.inv_span[p][k];
}

void across_weights(Across x, float phi, out float w_r[4], out vec3 w_tt[4], out vec3 w_trt[4]) {
    float r[4];
    vec3 tt[4];
    vec3 trt[4];
    float sum_r = 0.0;
    vec3 sum_tt = vec3(0.0);
    vec3 sum_trt = vec3(0.0);
    for (int k = 0; k < 4; k++) {
        r[k] = x.a_r[k] * quarter_mean(x, phi, 0, k);
        tt[k] = x.a_tt[k] * quarter_mean(x, phi, 1, k);
        trt[k] = x.a_trt[k] * quarter_mean(x, phi, 2, k);
        sum_r += r[k];
        sum_tt += tt[k];
        sum_trt += trt[k];
    }
    // Each sum's reciprocal once, not a division per quarter.
    float inv_r = 4.0 / max(sum_r, 1e-20);
    vec3 inv_tt = 4.0 / max(sum_tt, vec3(1e-20));
    vec3 inv_trt = 4.0 / max(sum_trt, vec3(1e-20));
    for (int k = 0; k < 4; k++) {
        w_r[k] = sum_r > 1e-20 ? r[k] * inv_r : 1.0;
        w_tt[k] = mix(vec3(1.0), tt[k] * inv_tt, greaterThan(sum_tt, vec3(1e-20)));
        w_trt[k] = mix(vec3(1.0), trt[k] * inv_trt, greaterThan(sum_trt, vec3(1e-20)));
    }
}

// What a point's shading shares between its lights: the eye's angles about the fibre,
// the eye turned by each lobe's shift, and the lobes' widths.
struct Eye {
    float sin_o;
    float cos_o;
    float theta_o;
    vec3 vp;
    float vp_len2;
    // The eye turned by R's, TT's and TRT's shifts (2 tilt, -tilt, -4 tilt): cos, sin.
    vec2 o_r;
    vec2 o_tt;
    vec2 o_trt;
    float v0;
    Width w_r;
    Width w_tt;
    Width w_trt;
    float f0;
    float inv_s;
};
Eye eye_terms(vec3 t, vec3 v, float roughness, float tilt, float ior, float beta_n) {
    Eye o;
    o.sin_o = clamp(dot(t, v), -1.0, 1.0);
    o.cos_o = sqrt(max(1.0 - o.sin_o * o.sin_o, 0.0));
    o.theta_o = asin(o.sin_o);
    o.vp = v - t * o.sin_o;
    o.vp_len2 = dot(o.vp, o.vp);
    // The shifts' sines and cosines from the tilt's by the double-angle formulas: one
    // sin and one cos a point, where each lobe of each light took its own.
    float st = sin(tilt);
    float ct = cos(tilt);
    float s2 = 2.0 * st * ct;
    float c2 = 1.0 - 2.0 * st * st;
    float s4 = 2.0 * s2 * c2;
    float c4 = 1.0 - 2.0 * s2 * s2;
    o.o_r = tilted(o.cos_o, o.sin_o, vec2(s2, c2));
    o.o_tt = tilted(o.cos_o, o.sin_o, vec2(-st, ct));
    o.o_trt = tilted(o.cos_o, o.sin_o, vec2(-s4, c4));
    // [F2]
    float s = longitudinal_width(roughness);
    o.v0 = s * s;
    o.w_r = width_of(o.v0);
    o.w_tt = width_of(0.25 * o.v0);
    o.w_trt = width_of(4.0 * o.v0);
    o.f0 = fresnel0(ior);
    o.inv_s = inv_logistic_scale(beta_n);
    return o;
}

// [F1] … [F8], [F10]: the light from `l` averaged across the fibre, and in each quarter of
// its width (`quarters`, see `across_weights`); `b` is the fibre's across direction (h > 0).
vec3 radiance(vec3 sigma_a, float ior, Eye o, vec3 a_f, vec3 a_b, vec3 big_a_b, vec3 t, vec3 v,
              vec3 l, vec3 e, float tr_in, vec3 b, Across x, out vec3 quarters[4]) {
    float sin_i = clamp(dot(t, l), -1.0, 1.0);
    float sin_o = o.sin_o;
    float cos_o = o.cos_o;
    float cos_i = sqrt(max(1.0 - sin_i * sin_i, 0.0));
    float theta_i = asin(sin_i);
    float theta_h = 0.5 * (theta_i + o.theta_o);
    // cos and sin of θ_d = (θ_o − θ_i)/2 from cos(θ_o − θ_i) by the half-angle formulas
    // (θ_d lies in [-π/2, π/2], and its sign is that of sin θ_o − sin θ_i).
    float cos_oi = clamp(cos_o * cos_i + sin_o * sin_i, -1.0, 1.0);
    float cos_d = sqrt(0.5 + 0.5 * cos_oi);
    float sin_d = sign(sin_o - sin_i) * sqrt(max(0.5 - 0.5 * cos_oi, 0.0));
    vec3 lp = l - t * sin_i;
    vec3 vp = o.vp;
    float denom = sqrt(dot(lp, lp) * o.vp_len2);
    float cos_phi = denom > 1e-8 ? clamp(dot(lp, vp) / denom, -1.0, 1.0) : 1.0;
    float cos_half_phi = sqrt(max(0.5 + 0.5 * cos_phi, 0.0));
    // [F10] The azimuth of the light from the eye about the fibre, signed: towards -b
    // is positive, the sense in which Φ_p below is written. Its size is acos(cos_phi):
    // b and vp/|vp| span the plane across the fibre that lp lies in.
    float phi = atan(-dot(lp, b), dot(lp, vp) * inversesqrt(max(o.vp_len2, 1e-16)));
    float abs_phi = denom > 1e-8 ? min(abs(phi), PI) : 0.0;
    // [F2]
    float v0 = o.v0;
    float m_r = longitudinal(cos_i, sin_i, o.o_r.x, o.o_r.y, o.w_r);
    float m_tt = longitudinal(cos_i, sin_i, o.o_tt.x, o.o_tt.y, o.w_tt);
    float m_trt = longitudinal(cos_i, sin_i, o.o_trt.x, o.o_trt.y, o.w_trt);
    // [F3], [F4]
    float f0 = o.f0;
    float n_r = 0.25 * cos_half_phi * schlick(f0, sqrt(max(0.5 + 0.5 * dot(l, v), 0.0)));
    float eta_p = 1.19 / cos_d + 0.36 * cos_d;
    float a = 1.0 / eta_p;
    float sin_t = sin_d / ior;
    float cos_t = sqrt(max(1.0 - sin_t * sin_t, 0.05));
    float h_tt = (1.0 + a * (0.6 - 0.8 * cos_phi)) * cos_half_phi;
    float f_tt = schlick(f0, cos_d * sqrt(max(1.0 - h_tt * h_tt, 0.0)));
    vec3 n_tt = (1.0 - f_tt) * (1.0 - f_tt) * exp(-sigma_a * (2.0 * sqrt(max(1.0 - h_tt * h_tt * a * a, 0.0)) / cos_t))
        * exp(-3.65 * cos_phi - 3.98);
    float f_trt = schlick(f0, 0.5 * cos_d);
    vec3 n_trt = (1.0 - f_trt) * (1.0 - f_trt) * f_trt
        * exp(-sigma_a * (4.0 * sqrt(max(1.0 - 0.75 * a * a, 0.0)) / cos_t)) * trt_azimuth(abs_phi, o.inv_s);
    // [F5]
    vec3 f_s = vec3(m_r * n_r) + m_tt * n_tt + m_trt * n_trt;
    float tr = clamp(tr_in, MIN_TRANSMITTANCE, 1.0);
    vec3 single = f_s * tr;
    float w_r[4];
    vec3 w_tt[4];
    vec3 w_trt[4];
    across_weights(x, phi, w_r, w_tt, w_trt);
    // [F6] (computed once per point by the caller), [F7]
    float n = -log(tr);
    // tr^(1 − a_f) from the log already taken: pow() is a log and an exp a channel.
    vec3 t_f = exp(-n * (vec3(1.0) - a_f));
    float v_f = n * 0.25 * v0;
    // [F8]
    vec3 back = cos_i * t_f * D_B * big_a_b * (gaussian(sqrt(2.0 * v0 + v_f), 2.0 * theta_h) / (PI * max(cos_d, 0.2)));
    float g_r = longitudinal(cos_i, sin_i, o.o_r.x, o.o_r.y, width_of(v0 + v_f));
    float g_tt = longitudinal(cos_i, sin_i, o.o_tt.x, o.o_tt.y, width_of(0.25 * v0 + v_f));
    float g_trt = longitudinal(cos_i, sin_i, o.o_trt.x, o.o_trt.y, width_of(4.0 * v0 + v_f));
    vec3 lobes = vec3(g_r * f0) + g_tt * a_f + g_trt * (a_b - vec3(f0));
    vec3 multiple = back + D_F * (t_f - vec3(tr)) * lobes / (2.0 * PI);
    for (int k = 0; k < 4; k++) {
        vec3 f_k = vec3(m_r * n_r * w_r[k]) + m_tt * n_tt * w_tt[k] + m_trt * n_trt * w_trt[k];
        quarters[k] = e * (f_k * tr + multiple);
    }
    return e * (single + multiple);
}

void main() {
    // Rows of at most 65535 groups (the least GL_MAX_COMPUTE_WORK_GROUP_COUNT a GL
    // gives): six heads of hair are more than 65535 x 64 points.
    uint k = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * 64u;
    if (k >= point_count) {
        return;
    }
    uint i = texelFetch(list_texels, int(k)).r;
    uint word = texelFetch(material_texels, int(i)).r;
    vec4 m = material[word & 0xffffu];
    bool last = (word & 0x80000000u) != 0u;
    vec3 p = P(i);
    vec3 t = normalize(last ? p - P(i - 1u) : P(i + 1u) - p);
    vec3 v = normalize(eye - p);
    vec4 sigma_alpha = texelFetch(sigma_texels, int(i));
    vec3 sigma_a = sigma_alpha.rgb;
    vec3 a_f, a_b, big_a_b;
    attenuations(sigma_a, m.z, a_f, a_b, big_a_b);
    // [F9]
    vec3 c = ambient * (a_b + D_B * big_a_b);
    vec3 q[4] = vec3[4](c, c, c, c);
    // The across direction: h > 0 on the side of t × v (the draw finds it on screen).
    vec3 across = cross(t, v);
    float across_len = length(across);
    vec3 b = across_len > 1e-8 ? across / across_len : vec3(0.0);
    Eye o = eye_terms(t, v, m.x, m.y, m.z, m.w);
    Across x = across_terms(o.sin_o, m.z, o.inv_s, sigma_a);
    uint bytes = texelFetch(transmittance_texels, int(i)).r;
    for (int k = 0; k < light_count; k++) {
        uint byte = (bytes >> (8u * uint(k))) & 0xffu;
        if (byte == 0u) {
            continue;
        }
        vec3 to_light = light_position[k] - p;
        float d = length(to_light);
        vec3 f = light_falloff[k];
        float denom = f.x + f.y * d + f.z * d * d;
        vec3 e = denom > 1e-12 ? light_colour[k] / denom : vec3(0.0);
        vec3 lq[4];
        c += radiance(sigma_a, m.z, o, a_f, a_b, big_a_b, t, v, to_light / d, e, float(byte - 1u) / 254.0, b, x, lq);
        for (int j = 0; j < 4; j++) {
            q[j] += lq[j];
        }
    }
    float alpha = sigma_alpha.a;
    shaded[i] = vec4(c, alpha);
    uint packs[4];
    vec3 inv_c = 1.0 / max(c, vec3(1e-30));
    for (int j = 0; j < 4; j++) {
        packs[j] = pack_quarter(mix(vec3(1.0), q[j] * inv_c, greaterThan(c, vec3(1e-30))));
    }
    quarters[i] = uvec4(packs[0], packs[1], packs[2], packs[3]);
}
