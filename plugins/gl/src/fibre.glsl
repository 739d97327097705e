// The `fibre` strand shading model on the GPU: one invocation per strand point writes
// its colour averaged across the fibre and its colour in each quarter of the fibre's
// width, which the ribbon pass then draws. The equations and their numbers [F1] … [F10]
// are stated in engine/src/fibre.rs, whose `radiance` is the CPU half (the average);
// keep the two in step (plugins/gl/tests/ribbons.rs compares them).
#version 450 core
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer Points { float pos[]; };
layout(std430, binding = 1) readonly buffer Sigma { vec4 sigma_alpha[]; };
layout(std430, binding = 4) readonly buffer Materials { uint point_material[]; };
layout(std430, binding = 5) readonly buffer Transmittance { uint transmittance[]; };
layout(std430, binding = 6) writeonly buffer Shaded { vec4 shaded[]; };
// The points to shade (those of the segments drawn), `point_count` of them.
layout(std430, binding = 8) readonly buffer List { uint shade_list[]; };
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
vec3 P(uint i) { uint k = 3u * (i + 1u); return vec3(pos[k], pos[k + 1u], pos[k + 2u]); }

float gaussian(float s, float x) { return exp(-x * x / (2.0 * s * s)) / (s * sqrt(2.0 * PI)); }

// [F2] I0 by its series to ten terms, ln I0 asymptotic beyond 12, d'Eon's lobe of variance
// v (in log space for v <= 0.1), and that lobe with the eye turned `shift` along the fibre.
float bessel_i0(float x) {
    float sum = 1.0;
    float term = 1.0;
    float q = 0.25 * x * x;
    for (int k = 1; k < 10; k++) {
        term *= q / float(k * k);
        sum += term;
    }
    return sum;
}
float log_bessel_i0(float x) {
    return x > 12.0 ? x + 0.5 * (-log(2.0 * PI) + log(1.0 / x) + 1.0 / (8.0 * x)) : log(bessel_i0(x));
}
float longitudinal(float cos_i, float sin_i, float cos_o, float sin_o, float v) {
    float a = cos_i * cos_o / v;
    float b = sin_i * sin_o / v;
    if (v <= 0.1) {
        return exp(log_bessel_i0(a) - b - 1.0 / v + 0.69314718 + log(1.0 / (2.0 * v)));
    }
    // sinh(1/v) for v > 0.1 is at most sinh(10): no overflow.
    float x = 1.0 / v;
    return exp(-b) * bessel_i0(a) / ((0.5 * (exp(x) - exp(-x))) * 2.0 * v);
}
float tilted_lobe(float cos_i, float sin_i, float cos_o, float sin_o, float shift, float v) {
    float sin_s = sin(shift);
    float cos_s = cos(shift);
    return longitudinal(cos_i, sin_i, abs(cos_o * cos_s - sin_o * sin_s), sin_o * cos_s + cos_o * sin_s, v);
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

float logistic_cdf(float x, float s) { return 1.0 / (1.0 + exp(-x / s)); }

// [F4] TRT's azimuthal distribution (`trt_azimuth` in engine/src/fibre.rs).
float trt_azimuth(float phi, float beta_n) {
    float s = 0.626657 * (0.265 * beta_n + 1.194 * beta_n * beta_n + 5.372 * pow20(beta_n) * beta_n * beta_n);
    const float c = 0.32;
    return (logistic_cdf(phi + c, s) - logistic_cdf(phi - c, s)) / (2.0 * c);
}

// Wraps an angle into [-π, π).
float wrap_pi(float x) { return x - 2.0 * PI * floor((x + PI) / (2.0 * PI)); }

// The logistic distribution of scale s (unnormalised over [-π, π], which the ratios
// below do not need).
float logistic(float x, float s) {
    float e = exp(-abs(x) / s);
    return e / (s * (1.0 + e) * (1.0 + e));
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
    float s;
};

// asin(h) at the quarters' edges h = -1, -1/2, 0, 1/2, 1.
const float ASIN_EDGES[5] = float[5](-0.5 * PI, -PI / 6.0, 0.0, PI / 6.0, 0.5 * PI);

Across across_terms(float sin_o, float ior, float beta_n, vec3 sigma_a) {
    Across x;
    x.s = 0.626657 * (0.265 * beta_n + 1.194 * beta_n * beta_n + 5.372 * pow20(beta_n) * beta_n * beta_n);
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
    float fp = float(p);
    float x0 = phi - (2.0 * fp * x.gamma_t[k] - 2.0 * x.gamma_o[k] + fp * PI);
    float x1 = phi - (2.0 * fp * x.gamma_t[k + 1] - 2.0 * x.gamma_o[k + 1] + fp * PI);
    float shift = wrap_pi(0.5 * (x0 + x1)) - 0.5 * (x0 + x1);
    x0 += shift;
    x1 += shift;
    if (abs(x1 - x0) < 1e-4) {
        return logistic(0.5 * (x0 + x1), x.s);
    }
    return (logistic_cdf(x1, x.s) - logistic_cdf(x0, x.s)) / (x1 - x0);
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
    for (int k = 0; k < 4; k++) {
        w_r[k] = sum_r > 1e-20 ? 4.0 * r[k] / sum_r : 1.0;
        w_tt[k] = mix(vec3(1.0), 4.0 * tt[k] / max(sum_tt, vec3(1e-20)), greaterThan(sum_tt, vec3(1e-20)));
        w_trt[k] = mix(vec3(1.0), 4.0 * trt[k] / max(sum_trt, vec3(1e-20)), greaterThan(sum_trt, vec3(1e-20)));
    }
}

// [F1] … [F8], [F10]: the light from `l` averaged across the fibre, and in each quarter of
// its width (`quarters`, see `across_weights`); `b` is the fibre's across direction (h > 0).
vec3 radiance(vec3 sigma_a, float roughness, float tilt, float ior, float beta_n, vec3 a_f, vec3 a_b, vec3 big_a_b, vec3 t, vec3 v,
              vec3 l, vec3 e, float tr_in, vec3 b, Across x, out vec3 quarters[4]) {
    float sin_i = clamp(dot(t, l), -1.0, 1.0);
    float sin_o = clamp(dot(t, v), -1.0, 1.0);
    float cos_i = sqrt(max(1.0 - sin_i * sin_i, 0.0));
    float theta_i = asin(sin_i);
    float theta_o = asin(sin_o);
    float theta_h = 0.5 * (theta_i + theta_o);
    float theta_d = 0.5 * (theta_o - theta_i);
    float cos_d = cos(theta_d);
    vec3 lp = l - t * sin_i;
    vec3 vp = v - t * sin_o;
    float denom = sqrt(dot(lp, lp) * dot(vp, vp));
    float cos_phi = denom > 1e-8 ? clamp(dot(lp, vp) / denom, -1.0, 1.0) : 1.0;
    float cos_half_phi = sqrt(max(0.5 + 0.5 * cos_phi, 0.0));
    // [F2]
    float s = longitudinal_width(roughness);
    float v0 = s * s;
    float cos_o = sqrt(max(1.0 - sin_o * sin_o, 0.0));
    float m_r = tilted_lobe(cos_i, sin_i, cos_o, sin_o, 2.0 * tilt, v0);
    float m_tt = tilted_lobe(cos_i, sin_i, cos_o, sin_o, -tilt, 0.25 * v0);
    float m_trt = tilted_lobe(cos_i, sin_i, cos_o, sin_o, -4.0 * tilt, 4.0 * v0);
    // [F3], [F4]
    float f0 = fresnel0(ior);
    float n_r = 0.25 * cos_half_phi * schlick(f0, sqrt(max(0.5 + 0.5 * dot(l, v), 0.0)));
    float eta_p = 1.19 / cos_d + 0.36 * cos_d;
    float a = 1.0 / eta_p;
    float sin_t = sin(theta_d) / ior;
    float cos_t = sqrt(max(1.0 - sin_t * sin_t, 0.05));
    float h_tt = (1.0 + a * (0.6 - 0.8 * cos_phi)) * cos_half_phi;
    float f_tt = schlick(f0, cos_d * sqrt(max(1.0 - h_tt * h_tt, 0.0)));
    vec3 n_tt = (1.0 - f_tt) * (1.0 - f_tt) * exp(-sigma_a * (2.0 * sqrt(max(1.0 - h_tt * h_tt * a * a, 0.0)) / cos_t))
        * exp(-3.65 * cos_phi - 3.98);
    float f_trt = schlick(f0, 0.5 * cos_d);
    vec3 n_trt = (1.0 - f_trt) * (1.0 - f_trt) * f_trt
        * exp(-sigma_a * (4.0 * sqrt(max(1.0 - 0.75 * a * a, 0.0)) / cos_t)) * trt_azimuth(acos(cos_phi), beta_n);
    // [F5]
    vec3 f_s = vec3(m_r * n_r) + m_tt * n_tt + m_trt * n_trt;
    float tr = clamp(tr_in, MIN_TRANSMITTANCE, 1.0);
    vec3 single = f_s * tr;
    // [F10] The azimuth of the light from the eye about the fibre, signed: towards -b
    // is positive, the sense in which Φ_p above is written.
    float phi = atan(-dot(lp, b), dot(lp, vp) / max(length(vp), 1e-8));
    float w_r[4];
    vec3 w_tt[4];
    vec3 w_trt[4];
    across_weights(x, phi, w_r, w_tt, w_trt);
    // [F6] (computed once per point by the caller), [F7]
    float n = -log(tr);
    vec3 t_f = pow(vec3(tr), vec3(1.0) - a_f);
    float v_f = n * 0.25 * v0;
    // [F8]
    vec3 back = cos_i * t_f * D_B * big_a_b * (gaussian(sqrt(2.0 * v0 + v_f), 2.0 * theta_h) / (PI * max(cos_d, 0.2)));
    float g_r = tilted_lobe(cos_i, sin_i, cos_o, sin_o, 2.0 * tilt, v0 + v_f);
    float g_tt = tilted_lobe(cos_i, sin_i, cos_o, sin_o, -tilt, 0.25 * v0 + v_f);
    float g_trt = tilted_lobe(cos_i, sin_i, cos_o, sin_o, -4.0 * tilt, 4.0 * v0 + v_f);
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
    uint i = shade_list[k];
    uint word = point_material[i];
    vec4 m = material[word & 0xffffu];
    bool last = (word & 0x80000000u) != 0u;
    vec3 p = P(i);
    vec3 t = normalize(last ? p - P(i - 1u) : P(i + 1u) - p);
    vec3 v = normalize(eye - p);
    vec3 sigma_a = sigma_alpha[i].rgb;
    vec3 a_f, a_b, big_a_b;
    attenuations(sigma_a, m.z, a_f, a_b, big_a_b);
    // [F9]
    vec3 c = ambient * (a_b + D_B * big_a_b);
    vec3 q[4] = vec3[4](c, c, c, c);
    // The across direction: h > 0 on the side of t × v (the draw finds it on screen).
    vec3 across = cross(t, v);
    float across_len = length(across);
    vec3 b = across_len > 1e-8 ? across / across_len : vec3(0.0);
    Across x = across_terms(clamp(dot(t, v), -1.0, 1.0), m.z, m.w, sigma_a);
    uint bytes = transmittance[i];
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
        c += radiance(sigma_a, m.x, m.y, m.z, m.w, a_f, a_b, big_a_b, t, v, to_light / d, e, float(byte - 1u) / 254.0, b, x, lq);
        for (int j = 0; j < 4; j++) {
            q[j] += lq[j];
        }
    }
    float alpha = sigma_alpha[i].a;
    shaded[i] = vec4(c, alpha);
    uint packs[4];
    for (int j = 0; j < 4; j++) {
        packs[j] = pack_quarter(mix(vec3(1.0), q[j] / max(c, vec3(1e-30)), greaterThan(c, vec3(1e-30))));
    }
    quarters[i] = uvec4(packs[0], packs[1], packs[2], packs[3]);
}
