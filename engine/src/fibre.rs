//! The `fibre` strand shading model: a real-time fit of the physically based hair BSDF
//! (Chiang et al. 2016, as `plugins/path/src/hair_bsdf.rs` implements it) for the
//! interactive pipeline, plus a simplified dual-scattering term (Zinke et al. 2008).
//!
//! This file is the CPU half and the reference statement of the equations; the GL
//! compositor runs the same equations in GLSL (`plugins/gl/src/fibre.glsl`), each step
//! numbered the same way ([F1] … [F10]) so that the two can be read side by side, and
//! `plugins/gl/tests/ribbons.rs` checks that a strand drawn by the GPU has, averaged
//! across its width, the colour this function gives.
//!
//! With `t` the unit tangent from root to tip, `v` the unit direction to the eye, `l` to
//! the light, `σa` the absorption per unit fibre radius, `β_m` the longitudinal
//! roughness, `α` the cuticle tilt and `η` the index of refraction:
//!
//! - [F1] `θ_i = asin(t·l)`, `θ_o = asin(t·v)`, `θ_h = (θ_i + θ_o)/2`,
//!   `θ_d = (θ_o − θ_i)/2`; `cos φ` between `l` and `v` projected on the normal plane.
//! - [F2] Longitudinal lobes are d'Eon et al.'s (2011)
//!   `M_p = e^{−sin θ_i sin θ'_o / v_p} I₀(cos θ_i cos θ'_o / v_p) / (2 v_p sinh(1/v_p))`
//!   ([`longitudinal`], the path tracer's and pbrt-v4's `M_p`), with variances from `β_m`
//!   as pbrt-v4 maps roughness: `s = 0.726 β_m + 0.812 β_m² + 3.7 β_m²⁰`, `v_R = s²`,
//!   `v_TT = v_R/4`, `v_TRT = 4 v_R`, and `θ'_o` the eye's angle turned along the fibre by
//!   `2α` for R (the primary highlight towards the root), `−α` for TT and `−4α` for TRT
//!   (the coloured secondary towards the tip). Gaussians in `θ_i + θ_o` (this model's
//!   first fit, with Marschner's `1/cos² θ_d` and `cos θ_i`) were right where the light
//!   meets the fibre near its normal and 40 % too dark at 40°: averaged over the fibre's
//!   width against the exact BSDF at the swatch reference's angles
//!   (`plugins/path/tests/fibre_fit.rs`) they gave 0.60–0.99 of it, these lobes 0.99–1.03.
//! - [F3] Fresnel is Schlick's, `F(x) = f0 + (1 − f0)(1 − x)⁵`, `f0 = ((η − 1)/(η + 1))²`.
//! - [F4] Azimuthal terms as Karis (2016) fits them: `N_R = ¼ cos(φ/2) F(√(½(1 + l·v)))`;
//!   `η' = 1.19/cos θ_d + 0.36 cos θ_d`, `a = 1/η'`,
//!   `h_TT = (1 + a(0.6 − 0.8 cos φ)) cos(φ/2)`,
//!   `N_TT = (1 − F(cos θ_d √(1 − h_TT²)))² · exp(−σa · 2√(1 − h_TT² a²)/cos θ_t) ·
//!   exp(−3.65 cos φ − 3.98)`; `N_TRT = (1 − F(½ cos θ_d))² F(½ cos θ_d) ·
//!   exp(−σa · 4√(1 − ¾a²)/cos θ_t) · D_TRT(φ)`, where `D_TRT` (not Karis's
//!   `exp(17 cos φ − 16.78)`, which is narrow, a fit for one roughness) is uniform over
//!   TRT's caustic `|φ| ≤ 0.32` blurred by pbrt's logistic of the azimuthal roughness
//!   `β_n` ([`trt_azimuth`]); with
//!   Mitsuba's `β_n = 0.3` and a light 30° to the side of the eye, Karis's fit gave TRT a
//!   seventh of its weight, and the lit swatch came out grey where Mitsuba's is brown. With
//!   `cos θ_t = √(1 − (sin θ_d/η)²)`. The absorption path is per unit radius, like the
//!   path tracer's `σa`.
//! - [F5] Single scattering `f_s = M_R N_R + M_TT N_TT + M_TRT N_TRT`, radiance
//!   `E · T · f_s` with `E` the light after falloff and surface shadows and `T` the hair
//!   transmittance towards the light (the shadow providers'). d'Eon's lobes are
//!   normalised with the projected solid angle, so no `cos θ_i` and no `1/cos² θ_d`
//!   appear (the backscattering below keeps its `cos θ_i`).
//! - [F6] Average attenuations of one fibre: forward `a_f = (1 − f0)² exp(−σa · 2√(1 − a₀²/4))`,
//!   backward `a_b = f0 + (1 − f0)² f0 exp(−σa · 4√(1 − ¾a₀²))` (R and TRT), `a₀ = 1/η`.
//!   Multiple backscattering (Zinke's series, first two terms):
//!   `A_b = min(a_b a_f²/(1 − a_f²) + a_b³ a_f²/(1 − a_f²)³, 1)` with `a_f²` at most 0.9.
//! - [F7] Strands in front towards the light: the shadow maps' optical depth
//!   `n = −ln T` is the expected number of fibres a ray to the light crosses (deep
//!   opacity's `absorption` 1, its default: a texel covered once lets `e⁻¹` through). Each
//!   crossing passes `a_f` of what meets the fibre on forward, so over a Poisson number of
//!   crossings the light arriving directly or forward-scattered is
//!   `T_f = Σ_k e⁻ⁿ nᵏ/k! a_fᵏ = T^(1 − a_f)` per channel, spread along the fibre by
//!   `σ_f² = n s_TT²`. (The first form, `d_f a_fⁿ` with `n` counted at half a strand's
//!   opacity, lay below `T` almost everywhere, so the forward-scattered part vanished and
//!   shadowed strands came out grey where Mitsuba's are red-brown.)
//! - [F8] Multiple scattering, with `d_b = d_f = 0.7`: backscattering of all that arrives,
//!   `E cos θ_i T_f d_b A_b g(√(2 s² + σ_f²), θ_h) / (π cos θ_d)`, plus the forward-scattered
//!   part scattered once more, `E d_f (T_f − T) Σ_p A_p M_p(σ_p² + σ_f²) / 2π`: the lobes
//!   [F2] widened by the spread, each with its average attenuation (`A_R = f0`,
//!   `A_TT = a_f`, `A_TRT = a_b − f0`) and, since that light arrives from all round the
//!   fibre, spread evenly over the azimuth. Against Mitsuba's swatch (`tests/pbr_reference.rs`)
//!   the image's red went from 15 % short to 7 % (blue stays 6 % over), shadowed strands
//!   red-brown as Mitsuba's are; an isotropic `(a_f + a_b)/π²` in place of the lobes put
//!   that light at the tips (2× Mitsuba's red there) rather than in the highlight.
//! - [F9] Ambient (a uniform environment): `ambient · (a_b + d_b A_b)`, the back-scattered
//!   part (what goes forward is lost among the strands behind).
//!
//! - [F10] Across the fibre (GPU only): [F4]–[F5] give each lobe's light averaged over the
//!   offset `h ∈ [−1, 1]` across the fibre, which is what a pixel covering the whole
//!   fibre sees. Hair is about a pixel wide, and a pixel that covers part of a fibre sees
//!   that part's light: R leaves from a narrow band of `h`, TT and TRT from others. The
//!   GLSL gives every point four colours, one per quarter of `h`, each lobe weighted by
//!   Chiang's per-`h` azimuthal term `A_p(h) D(φ − Φ_p(h))` (logistic `D`,
//!   `Φ_p = 2pγ_t − 2γ_o + pπ`, `h = sin γ_o`, `sin γ_t = h/η′`) averaged over the quarter
//!   and divided by its mean over the width, so that the quarters average to this file's
//!   colour; the draw gives each pixel the quarters its box covers. This function is the
//!   width's average, what the CPU's curve hits and `plugins/gl/tests/ribbons.rs` use.
//!   Measured on the swatch reference (`tests/pbr_reference.rs`): rel_mae 0.370 → 0.314;
//!   Mitsuba with `h` drawn at random instead of from the hit goes from 0.234 to 0.360.
//!
//! The azimuthal roughness widens only TRT here (R's width in φ is the cylinder's own,
//! and TT matters for back light, where Karis's fit stays); [F10] uses it for all three.

use glam::Vec3;

use crate::lighting::{HairMaterial, Pigment};

/// The least hair transmittance the model sees, so that points behind any number of
/// strands still get the multiple-scattered light ([F8]): read as an optical depth
/// ([F7]), a fully shadowed point of a binary map lies behind `ln 256` ≈ 5.5 fibres.
pub const MIN_TRANSMITTANCE: f32 = 1.0 / 256.0;

/// Zinke et al.'s density factors.
const D_F: f32 = 0.7;
const D_B: f32 = 0.7;

/// A fibre's parameters as the model reads them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FibreParams {
    /// Absorption per unit fibre radius.
    pub sigma_a: Vec3,
    /// Longitudinal roughness β_m in [0, 1].
    pub roughness: f32,
    /// Cuticle tilt in radians.
    pub tilt: f32,
    pub ior: f32,
    /// Azimuthal roughness β_n in [0.01, 1]: the width of the TRT lobe in φ ([F4]).
    pub azimuthal_roughness: f32,
}

impl FibreParams {
    /// The parameters of a strand of colour `strand` (linear RGB) made of `material`
    /// (Mitsuba's default fibre when the script set none, with the strand's colour).
    pub fn new(material: Option<&HairMaterial>, strand: Vec3) -> FibreParams {
        let m = material.copied().unwrap_or(HairMaterial { pigment: Pigment::StrandColour, ..HairMaterial::default() });
        FibreParams {
            sigma_a: m.sigma_a(strand),
            roughness: m.roughness.clamp(0.02, 1.0),
            tilt: m.tilt.to_radians(),
            ior: if m.ior.is_finite() && m.ior > 1.0 { m.ior } else { 1.55 },
            azimuthal_roughness: if m.azimuthal_roughness.is_finite() {
                m.azimuthal_roughness.clamp(0.01, 1.0)
            } else {
                0.3
            },
        }
    }
}

/// The logistic distribution's cumulative function, of scale `s`.
#[inline]
fn logistic_cdf(x: f32, s: f32) -> f32 {
    1.0 / (1.0 + (-x / s).exp())
}

/// [F4] TRT's azimuthal distribution: uniform over `|φ| <= TRT_CAUSTIC` (where TRT leaves
/// a fibre of index 1.55, on the light's side) blurred by pbrt's logistic of scale
/// `s = √(π/8) (0.265 β_n + 1.194 β_n² + 5.372 β_n²²)`, normalised over φ.
#[inline]
pub fn trt_azimuth(phi: f32, beta_n: f32) -> f32 {
    let s = 0.626_657 * (0.265 * beta_n + 1.194 * beta_n * beta_n + 5.372 * beta_n.powi(22));
    (logistic_cdf(phi + TRT_CAUSTIC, s) - logistic_cdf(phi - TRT_CAUSTIC, s)) / (2.0 * TRT_CAUSTIC)
}

/// The largest azimuth TRT leaves a fibre at (index 1.55): `Φ(h) = 4 asin(h/η) − 2 asin h`
/// is at most 0.32 over `h` in [−1, 1].
const TRT_CAUSTIC: f32 = 0.32;

#[inline]
fn gaussian(s: f32, x: f32) -> f32 {
    (-x * x / (2.0 * s * s)).exp() / (s * (2.0 * std::f32::consts::PI).sqrt())
}

#[inline]
fn vexp(v: Vec3) -> Vec3 {
    Vec3::new(v.x.exp(), v.y.exp(), v.z.exp())
}

/// [F3]
#[inline]
fn schlick(f0: f32, x: f32) -> f32 {
    f0 + (1.0 - f0) * (1.0 - x.clamp(0.0, 1.0)).powi(5)
}

/// [F2] The longitudinal standard deviation for roughness `beta`.
#[inline]
pub fn longitudinal_width(beta: f32) -> f32 {
    (0.726 * beta + 0.812 * beta * beta + 3.7 * beta.powi(20)).max(0.02)
}

/// [F6] `(a_f, a_b, A_b)` of a fibre.
pub fn attenuations(p: &FibreParams) -> (Vec3, Vec3, Vec3) {
    let f0 = ((p.ior - 1.0) / (p.ior + 1.0)).powi(2);
    let a0 = 1.0 / p.ior;
    let a_f = (1.0 - f0).powi(2) * vexp(-p.sigma_a * 2.0 * (1.0 - a0 * a0 / 4.0).sqrt());
    let a_b = Vec3::splat(f0) + (1.0 - f0).powi(2) * f0 * vexp(-p.sigma_a * 4.0 * (1.0 - 0.75 * a0 * a0).sqrt());
    // The series diverges as a fibre stops absorbing; light hair is bright, but no
    // brighter than all the light that reaches it.
    let af2 = (a_f * a_f).min(Vec3::splat(0.9));
    let one = Vec3::ONE - af2;
    let big_a_b = (a_b * af2 / one + a_b * a_b * a_b * af2 / (one * one * one)).min(Vec3::ONE);
    (a_f, a_b, big_a_b)
}

/// The radiance one light sends towards the eye from a fibre point: `e` is the light
/// after falloff and surface shadows, `transmittance` the hair's in front of it (at
/// least [`MIN_TRANSMITTANCE`]). Equations [F1]–[F8].
pub fn radiance(p: &FibreParams, t: Vec3, v: Vec3, l: Vec3, e: Vec3, transmittance: f32) -> Vec3 {
    use std::f32::consts::PI;
    // [F1]
    let sin_i = t.dot(l).clamp(-1.0, 1.0);
    let sin_o = t.dot(v).clamp(-1.0, 1.0);
    let cos_i = (1.0 - sin_i * sin_i).max(0.0).sqrt();
    let (theta_i, theta_o) = (sin_i.asin(), sin_o.asin());
    let theta_h = 0.5 * (theta_i + theta_o);
    let theta_d = 0.5 * (theta_o - theta_i);
    let cos_d = theta_d.cos();
    let lp = l - t * sin_i;
    let vp = v - t * sin_o;
    let denom = (lp.length_squared() * vp.length_squared()).sqrt();
    let cos_phi = if denom > 1e-8 { (lp.dot(vp) / denom).clamp(-1.0, 1.0) } else { 1.0 };
    let cos_half_phi = (0.5 + 0.5 * cos_phi).max(0.0).sqrt();
    // [F2]
    let s = longitudinal_width(p.roughness);
    let v0 = s * s;
    let cos_o = (1.0 - sin_o * sin_o).max(0.0).sqrt();
    let m_r = tilted_lobe(cos_i, sin_i, cos_o, sin_o, 2.0 * p.tilt, v0);
    let m_tt = tilted_lobe(cos_i, sin_i, cos_o, sin_o, -p.tilt, 0.25 * v0);
    let m_trt = tilted_lobe(cos_i, sin_i, cos_o, sin_o, -4.0 * p.tilt, 4.0 * v0);
    // [F3], [F4]
    let f0 = ((p.ior - 1.0) / (p.ior + 1.0)).powi(2);
    let n_r = 0.25 * cos_half_phi * schlick(f0, (0.5 + 0.5 * l.dot(v)).max(0.0).sqrt());
    let eta_p = 1.19 / cos_d + 0.36 * cos_d;
    let a = 1.0 / eta_p;
    let sin_t = theta_d.sin() / p.ior;
    let cos_t = (1.0 - sin_t * sin_t).max(0.05).sqrt();
    let h_tt = (1.0 + a * (0.6 - 0.8 * cos_phi)) * cos_half_phi;
    let f_tt = schlick(f0, cos_d * (1.0 - h_tt * h_tt).max(0.0).sqrt());
    let n_tt = (1.0 - f_tt).powi(2)
        * vexp(-p.sigma_a * (2.0 * (1.0 - h_tt * h_tt * a * a).max(0.0).sqrt() / cos_t))
        * (-3.65 * cos_phi - 3.98).exp();
    let f_trt = schlick(f0, 0.5 * cos_d);
    let n_trt = (1.0 - f_trt).powi(2)
        * f_trt
        * vexp(-p.sigma_a * (4.0 * (1.0 - 0.75 * a * a).max(0.0).sqrt() / cos_t))
        * trt_azimuth(cos_phi.acos(), p.azimuthal_roughness);
    // [F5]
    let f_s = Vec3::splat(m_r * n_r) + m_tt * n_tt + m_trt * n_trt;
    let tr = transmittance.clamp(MIN_TRANSMITTANCE, 1.0);
    let single = f_s * tr;
    // [F6], [F7]
    let (a_f, a_b, big_a_b) = attenuations(p);
    let n = -tr.ln();
    let t_f = Vec3::new(tr.powf(1.0 - a_f.x), tr.powf(1.0 - a_f.y), tr.powf(1.0 - a_f.z));
    let v_f = n * 0.25 * v0;
    // [F8]
    let back = cos_i * t_f * D_B * big_a_b * (gaussian((2.0 * v0 + v_f).sqrt(), 2.0 * theta_h) / (PI * cos_d.max(0.2)));
    let g_r = tilted_lobe(cos_i, sin_i, cos_o, sin_o, 2.0 * p.tilt, v0 + v_f);
    let g_tt = tilted_lobe(cos_i, sin_i, cos_o, sin_o, -p.tilt, 0.25 * v0 + v_f);
    let g_trt = tilted_lobe(cos_i, sin_i, cos_o, sin_o, -4.0 * p.tilt, 4.0 * v0 + v_f);
    let lobes = Vec3::splat(g_r * f0) + g_tt * a_f + g_trt * (a_b - Vec3::splat(f0));
    let scattered = D_F * (t_f - Vec3::splat(tr)) * lobes / (2.0 * PI);
    e * (single + back + scattered)
}

/// [F2] d'Eon et al.'s longitudinal lobe of variance `v` with the eye's direction turned by
/// `shift` radians along the fibre (pbrt-v4's and Mitsuba's `M_p` with their tilt).
#[inline]
fn tilted_lobe(cos_i: f32, sin_i: f32, cos_o: f32, sin_o: f32, shift: f32, v: f32) -> f32 {
    let (sin_s, cos_s) = shift.sin_cos();
    let sin_op = sin_o * cos_s + cos_o * sin_s;
    // |cos|, as Mitsuba keeps a shift past the pole a valid direction.
    let cos_op = (cos_o * cos_s - sin_o * sin_s).abs();
    longitudinal(cos_i, sin_i, cos_op, sin_op, v)
}

/// [F2] d'Eon et al.'s `M_p(θ_i, θ_o) = e^{−sin θ_i sin θ_o / v} I₀(cos θ_i cos θ_o / v) /
/// (2 v sinh(1/v))`, in log space for narrow lobes (`v ≤ 0.1`, where `sinh` and `I₀`
/// overflow), as pbrt-v4 writes it.
#[inline]
pub fn longitudinal(cos_i: f32, sin_i: f32, cos_o: f32, sin_o: f32, v: f32) -> f32 {
    let a = cos_i * cos_o / v;
    let b = sin_i * sin_o / v;
    if v <= 0.1 {
        (log_i0(a) - b - 1.0 / v + std::f32::consts::LN_2 + (1.0 / (2.0 * v)).ln()).exp()
    } else {
        (-b).exp() * i0(a) / ((1.0 / v).sinh() * 2.0 * v)
    }
}

/// The modified Bessel function of the first kind and order 0, its series to ten terms
/// (pbrt-v4's `I0`; enough for the arguments `longitudinal` gives it, at most 1/0.1).
#[inline]
fn i0(x: f32) -> f32 {
    let (mut sum, mut term) = (1.0f32, 1.0f32);
    let q = 0.25 * x * x;
    for k in 1..10 {
        term *= q / (k * k) as f32;
        sum += term;
    }
    sum
}

/// `ln I₀(x)`, asymptotic beyond 12 (pbrt-v4's `LogI0`).
#[inline]
fn log_i0(x: f32) -> f32 {
    if x > 12.0 {
        x + 0.5 * (-(2.0 * std::f32::consts::PI).ln() + (1.0 / x).ln() + 1.0 / (8.0 * x))
    } else {
        i0(x).ln()
    }
}

/// [F9] What a uniform environment `ambient` gives: what the fibre and the hair behind it
/// scatter back. The forward-scattered part goes on into the hair (the strands behind
/// hide most of the environment), so it is left out rather than counted as reflected.
pub fn ambient_radiance(p: &FibreParams, ambient: Vec3) -> Vec3 {
    let (_, a_b, big_a_b) = attenuations(p);
    ambient * (a_b + D_B * big_a_b)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brown() -> FibreParams {
        FibreParams::new(Some(&HairMaterial::default()), Vec3::ONE)
    }

    #[test]
    fn the_primary_highlight_lies_towards_the_root() {
        // Tangent +Y (root to tip); the eye in front; the light swept along the fibre.
        let p = FibreParams { sigma_a: Vec3::splat(50.0), ..brown() };
        let t = Vec3::Y;
        let v = Vec3::Z;
        let best = (-80..=80)
            .map(|d| (d as f32).to_radians())
            .max_by(|a, b| {
                let r = |x: f32| radiance(&p, t, v, Vec3::new(0.0, x.sin(), x.cos()), Vec3::ONE, 1.0).x;
                r(*a).total_cmp(&r(*b))
            })
            .unwrap();
        // θ_i + θ_o = θ_i peaks at −2α: the light is towards the root.
        assert!((best - (-2.0 * p.tilt)).abs() < 1f32.to_radians(), "{}", best.to_degrees());
    }

    #[test]
    fn back_light_comes_through_coloured_and_shadowed_points_still_glow() {
        let p = brown();
        let t = Vec3::Y;
        let front = radiance(&p, t, Vec3::Z, Vec3::Z, Vec3::ONE, 1.0);
        let back = radiance(&p, t, Vec3::Z, -Vec3::Z, Vec3::ONE, 1.0);
        assert!(back.x > back.z * 3.0, "TT is coloured by the absorption: {back}");
        assert!(front.min_element() > 0.0);
        let deep = radiance(&p, t, Vec3::Z, Vec3::new(0.0, 0.3, 0.95).normalize(), Vec3::ONE, 0.0);
        assert!(deep.x > 0.0 && deep.x < front.x, "{deep} vs {front}");
        assert!(radiance(&p, t, Vec3::Z, Vec3::Z, Vec3::ONE, 0.5).x < front.x);
    }
}
