// The `fibre` strand shading model on the GPU: one invocation per strand point writes
// its colour, which the ribbon pass then draws. The equations and their numbers [F1] …
// [F9] are stated in engine/src/fibre.rs, whose `radiance` is the CPU half; keep the two
// in step (plugins/gl/tests/fibre.rs compares them).
#version 450 core
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer Points { float pos[]; };
layout(std430, binding = 1) readonly buffer Sigma { vec4 sigma_alpha[]; };
layout(std430, binding = 4) readonly buffer Materials { uint point_material[]; };
layout(std430, binding = 5) readonly buffer Transmittance { uint transmittance[]; };
layout(std430, binding = 6) writeonly buffer Shaded { vec4 shaded[]; };
// The points to shade (those of the segments drawn), `point_count` of them.
layout(std430, binding = 8) readonly buffer List { uint shade_list[]; };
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
const float STRAND_OPACITY = 0.5;
const float MIN_TRANSMITTANCE = 1.0 / 256.0;
const float D_F = 0.7;
const float D_B = 0.7;

// The points buffer starts with one unused point (see `RibbonDrawer::upload_strands`).
vec3 P(uint i) { uint k = 3u * (i + 1u); return vec3(pos[k], pos[k + 1u], pos[k + 2u]); }

float gaussian(float s, float x) { return exp(-x * x / (2.0 * s * s)) / (s * sqrt(2.0 * PI)); }

// [F3]
float schlick(float f0, float x) { return f0 + (1.0 - f0) * pow(1.0 - clamp(x, 0.0, 1.0), 5.0); }

// [F2]
float longitudinal_width(float beta) { return max(0.726 * beta + 0.812 * beta * beta + 3.7 * pow(beta, 20.0), 0.02); }

// [F6]
void attenuations(vec3 sigma_a, float ior, out vec3 a_f, out vec3 a_b, out vec3 big_a_b) {
    float f0 = pow((ior - 1.0) / (ior + 1.0), 2.0);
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
    float s = 0.626657 * (0.265 * beta_n + 1.194 * beta_n * beta_n + 5.372 * pow(beta_n, 22.0));
    const float c = 0.32;
    return (logistic_cdf(phi + c, s) - logistic_cdf(phi - c, s)) / (2.0 * c);
}

// [F1] … [F8]
vec3 radiance(vec3 sigma_a, float roughness, float tilt, float ior, float beta_n, vec3 a_f, vec3 a_b, vec3 big_a_b, vec3 t, vec3 v,
              vec3 l, vec3 e, float tr_in) {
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
    float m_r = gaussian(s, 2.0 * theta_h + 2.0 * tilt);
    float m_tt = gaussian(0.5 * s, 2.0 * theta_h - tilt);
    float m_trt = gaussian(2.0 * s, 2.0 * theta_h - 4.0 * tilt);
    // [F3], [F4]
    float f0 = pow((ior - 1.0) / (ior + 1.0), 2.0);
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
    vec3 f_s = (vec3(m_r * n_r) + m_tt * n_tt + m_trt * n_trt) / max(cos_d * cos_d, 0.2);
    float tr = clamp(tr_in, MIN_TRANSMITTANCE, 1.0);
    vec3 single = f_s * tr;
    // [F6] (computed once per point by the caller), [F7]
    float n = log(tr) / log(1.0 - STRAND_OPACITY);
    vec3 t_f = D_F * pow(a_f, vec3(n));
    float spread = sqrt(2.0 * s * s + n * 0.25 * s * s);
    // [F8]
    vec3 multiple = t_f * D_B * big_a_b * (gaussian(spread, 2.0 * theta_h) / (PI * max(cos_d, 0.2)))
        + max(t_f - vec3(tr), vec3(0.0)) * (a_f + a_b) / (PI * PI);
    return e * cos_i * (single + multiple);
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
    uint bytes = transmittance[i];
    for (int k = 0; k < light_count; k++) {
        uint b = (bytes >> (8u * uint(k))) & 0xffu;
        if (b == 0u) {
            continue;
        }
        vec3 to_light = light_position[k] - p;
        float d = length(to_light);
        vec3 f = light_falloff[k];
        float denom = f.x + f.y * d + f.z * d * d;
        vec3 e = denom > 1e-12 ? light_colour[k] / denom : vec3(0.0);
        c += radiance(sigma_a, m.x, m.y, m.z, m.w, a_f, a_b, big_a_b, t, v, to_light / d, e, float(b - 1u) / 254.0);
    }
    shaded[i] = vec4(c, sigma_alpha[i].a);
}
