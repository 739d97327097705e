//! The Chiang et al. 2016 hair BSDF ("A Practical and Controllable Hair and Fur Model for Production Path Tracing"),
//! with d'Eon et al. 2011 longitudinal lobes, written to reproduce Mitsuba 3's `hair` BSDF (src/bsdfs/hair.cpp), which
//! is itself a port of pbrt-v3/v4's `HairBxDF`. Where Mitsuba and pbrt differ, this module follows Mitsuba and says so
//! in a comment, because our images are compared against Mitsuba 3 references.
//!
//! # Local frame
//!
//! Directions are unit vectors in a local frame whose x axis is the fibre tangent `t` (root to tip, the direction in
//! which the curve's control points run) and whose y and z axes span the normal plane, right-handed (y × z = x). The
//! longitudinal angle is `theta = asin(x)` and the azimuth is `phi = atan2(y, z)`. Only the difference
//! `phi_i - phi_o` enters the lobes, so the roll of (y, z) about `t` is free, but the handedness is not: a mirrored
//! frame flips the azimuthal lobes to the wrong side of the fibre.
//!
//! Mitsuba's own local frame is its shading frame (s, t, n) with the tangent as local y (`sin_theta = w.y()`,
//! `phi = atan2(w.z(), w.x())`). Relabelled as (x, y, z) = (Mitsuba y, Mitsuba z, Mitsuba x), that is x = tangent,
//! y = surface normal, z = s = x × y, it is this frame with the same azimuth. [`hair_frame`] builds it.
//!
//! # The offset h
//!
//! `h` in [-1, 1] is the signed offset of the hit across the fibre, as seen along the ray. With ray direction `d`
//! (so `wo = -d`), unit tangent `t`, `e = normalize(cross(d, t))`, it is `h = dot(hit - axis_point, e) / radius`, or
//! equivalently `h = dot(n, e)` with `n` the outward unit normal at the hit. With the frame above (y = n) this is
//! `h = -wo.z / sqrt(wo.y² + wo.z²)`, which is exactly what Mitsuba computes (`h = sin(gamma(si.wi))` from the shading
//! frame), and [`offset_h`] computes it from the ray, tangent and normal. With this sign the R lobe's azimuth
//! `Phi(0) = -2 gamma_o` (`gamma_o = asin h`) points at the mirror reflection of `wo` about `n`; a test pins that.
//!
//! Mitsuba's curves cull back faces, so its camera direction always faces the normal. Mitsuba gets `gamma_o` from
//! the direction by `acos`, while an `h` handed over in f32 pins `gamma_o = asin h` only to about 3e-4 rad at an exact
//! silhouette (|h| → 1); elsewhere the two agree to rounding.
//!
//! By my reading of pbrt-v4's `Curve` intersector (`edgeFunc > 0` gives `v > 1/2`), pbrt's `h = -1 + 2 v` has the
//! same sign as ours for the same geometry, while pbrt's azimuth `atan2(z, y)` in its (dpdu, n × dpdu, n) frame runs
//! the opposite way to Mitsuba's; this module does not depend on that, and follows Mitsuba.
//!
//! # What `eval` returns
//!
//! `eval(wo, wi)` is the integrand weight per unit solid angle of `wi`: `L_o(wo) = ∫ eval(wo, wi) L_i(wi) dω_i`.
//! It is `Σ_p M_p A_p N_p` with `M_p` normalised against `cos(theta_i) dtheta_i` (d'Eon), so the "cosine" is inside
//! and no further cosine may be applied. This is what Mitsuba's `eval` returns (its `longitudinal_scattering` is
//! `M_p / 2π` and is multiplied by `2π`), and what pbrt's `f · |cos|` amounts to (pbrt divides by `|cos|` and its
//! integrator multiplies it back). For a non-absorbing fibre `∫ eval dω_i = 1`.
//!
//! `wo` is the direction towards the camera (previous path vertex), `wi` towards the light: Mitsuba's `si.wi` and
//! `wo` respectively. The model is not reciprocal: `h`, `A_p` and the scale tilt are tied to `wo`.
//!
//! # Where Mitsuba and pbrt differ
//!
//! Followed here: the lobe is picked by the RGB luminance of `A_p` (pbrt: channel average); `eta` is `ior / 1.000277`
//! (pbrt: `ior`); results that are NaN or infinite become 0 per channel; `h` is derived from the shading frame rather
//! than the curve's v coordinate. Mitsuba has no colour-to-absorption inversion; [`HairParams::from_colour`] is
//! pbrt's. The lobe formulas (`M_p` with its truncated I0, `A_p`, `N_p`, tilt signs, sampling) are the same in both.
//!
//! # Absorption
//!
//! `sigma_a` is per unit of fibre *radius*: the path length inside is `2 cos(gamma_t) / cos(theta_t)` for a fibre of
//! radius 1, whatever the real radius. Mitsuba does the same (its docs say "inverse scene units", but the code never
//! sees the radius), so do not scale `sigma_a` by the curve radius.

use grsh_engine::glam::Vec3;
use std::f32::consts::{PI, TAU};

/// Number of explicit lobes (R, TT, TRT); all longer paths are lumped into one more, as in Mitsuba and pbrt.
const P_MAX: usize = 3;

/// Mitsuba's default exterior medium is "air" with this index; `eta = int_ior / ext_ior` (pbrt uses `eta` = 1.55
/// directly, a 0.03 % difference that we keep to match Mitsuba).
const AIR_IOR: f32 = 1.000_277;

/// Smallest relative index of refraction we accept. At `eta` = 1 the Fresnel term is 0/0 at grazing angles, and below
/// it `eta_p` can vanish; hair has `eta` ≈ 1.55, so clamping there costs nothing real.
const MIN_ETA: f32 = 1.0001;

/// Smallest longitudinal and azimuthal roughness used; smaller inputs are raised to it. pbrt-v4's `HairMaterial`
/// clamps both to 0.01 too. Mitsuba accepts 0 but then divides by a zero variance and its NaN guard turns the whole
/// BSDF black, so no reference image can depend on values below this.
pub const MIN_ROUGHNESS: f32 = 0.01;

/// Mitsuba's RGB luminance weights, used to pick a lobe. pbrt-v4 uses the plain channel average instead; Mitsuba's
/// choice changes only the sampling pdf, not the expected image, but we follow it so noise behaves alike.
const LUMINANCE: Vec3 = Vec3::new(0.212_671, 0.715_160, 0.072_169);

const INV_TAU: f32 = 1.0 / TAU;

/// Mitsuba's (and pbrt's) narrow-lobe M_p is exp(... + 0.6931 + log(kappa / 2)): ln 2 rounded to four places. We keep
/// their constant, a 5e-5 relative difference, so the lobes agree to the last digit that matters.
#[allow(clippy::approx_constant)]
const MITSUBA_LN_2: f32 = 0.6931;

/// Clamps into [lo, hi] and maps NaN to `lo`. `f32::clamp` would pass NaN through, and this module must not let a
/// NaN reach `asin`, `sqrt` or a sampled direction.
#[inline(always)]
#[allow(clippy::manual_clamp)]
fn clamp_nan(x: f32, lo: f32, hi: f32) -> f32 {
    x.max(lo).min(hi)
}

#[inline(always)]
fn clamp_unit(x: f32) -> f32 {
    clamp_nan(x, -1.0, 1.0)
}

/// Square root of a value that rounding may have pushed slightly below zero (NaN gives 0, too).
#[inline(always)]
fn safe_sqrt(x: f32) -> f32 {
    x.max(0.0).sqrt()
}

#[inline(always)]
fn safe_asin(x: f32) -> f32 {
    clamp_unit(x).asin()
}

/// Replaces a non-finite parameter with its default and clamps it into range, so no user input can make a NaN.
fn sanitize(x: f32, lo: f32, hi: f32, default: f32) -> f32 {
    if x.is_finite() {
        clamp_nan(x, lo, hi)
    } else {
        default
    }
}

/// e^x in f32, inlined: Cephes' `expf` (Cody-Waite reduction by ln 2 and a degree-7 polynomial, about 1 ulp). The
/// hot path needs about ten exponentials per evaluation, and libm's cannot be inlined or interleaved. Arguments below
/// -87.3 give 0 and above 88 are capped (our callers never exceed 10); NaN stays NaN so the final guards see it.
#[inline(always)]
fn fast_exp(x: f32) -> f32 {
    if x.is_nan() {
        return x;
    }
    if x < -87.3 {
        return 0.0;
    }
    let x = x.min(88.0);
    // Round x / ln 2 to the nearest integer with the 1.5 · 2^23 trick instead of a libm `roundf` call.
    const MAGIC: f32 = 12_582_912.0;
    let k = (x * std::f32::consts::LOG2_E + MAGIC) - MAGIC;
    let r = x - k * 0.693_359_4 - k * -2.121_944_4e-4;
    let z = r * r;
    let p = (((((1.987_569_1e-4 * r + 1.398_2e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r + 0.166_666_65) * r
        + 0.5)
        * z
        + r
        + 1.0;
    // 2^k built from its bits; k lies in [-126, 127] after the clamps above.
    p * f32::from_bits(((k as i32 + 127) as u32) << 23)
}

/// atan2(y, x) in f32, inlined: octant reduction and Cephes' `atanf` polynomial (about 2e-7 rad). libm's `atan2f` is
/// the single most expensive call of an evaluation otherwise. Returns 0 for (0, 0) like libm, and NaN for NaN input.
#[inline(always)]
fn fast_atan2(y: f32, x: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, FRAC_PI_4};
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (num, den) = if swap { (ax, ay) } else { (ay, ax) };
    // (0, 0) gives 0 and a NaN denominator stays NaN.
    let a = if den > 0.0 { num / den } else { num * den };
    let (t, offset) = if a > 0.414_213_57 { ((a - 1.0) / (a + 1.0), FRAC_PI_4) } else { (a, 0.0) };
    let z = t * t;
    let mut r = (((8.053_744_5e-2 * z - 0.138_776_86) * z + 0.199_777_1) * z - 0.333_329_5) * z * t + t + offset;
    if swap {
        r = FRAC_PI_2 - r;
    }
    if x.is_sign_negative() {
        r = PI - r;
    }
    r.copysign(y)
}

/// Wraps an angle into [-π, π]. Truncating conversion instead of `round` avoids a libm call on baseline x86-64; the
/// `as` cast also maps NaN to 0, so a NaN stays NaN here and is caught where results are sanitised.
#[inline(always)]
fn wrap_pi(x: f32) -> f32 {
    let q = x * INV_TAU;
    let k = (q + 0.5f32.copysign(q)) as i32 as f32;
    x - TAU * k
}

/// Unpolarised dielectric Fresnel reflectance from outside, as Mitsuba's `fresnel()` for `eta` > 1. `cos_i` = 0 is
/// Mitsuba's special case: full reflection at grazing incidence.
#[inline(always)]
fn fresnel_dielectric(cos_i: f32, eta: f32, inv_eta_sq: f32) -> f32 {
    let cos_i = clamp_nan(cos_i, 0.0, 1.0);
    if cos_i <= 0.0 {
        return 1.0;
    }
    let cos_t = safe_sqrt(1.0 - (1.0 - cos_i * cos_i) * inv_eta_sq);
    let rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    let rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    0.5 * (rs * rs + rp * rp)
}

/// Modified Bessel function I0 by its power series to the 10th power of x²/4, the truncation Mitsuba's
/// `warp::detail::i0` and pbrt's `I0` use. The truncation is up to 0.5 % low near x = 12, where the callers switch to
/// the asymptotic form; we keep it rather than an exact I0 so our lobes equal Mitsuba's. Horner on precomputed
/// 1/(k!)² avoids Mitsuba's running divisions.
#[inline(always)]
fn bessel_i0(x: f32) -> f32 {
    const C: [f32; 11] = [
        1.0,
        1.0,
        1.0 / 4.0,
        1.0 / 36.0,
        1.0 / 576.0,
        1.0 / 14_400.0,
        1.0 / 518_400.0,
        1.0 / 25_401_600.0,
        1.0 / 1_625_702_400.0,
        1.0 / 131_681_894_400.0,
        1.0 / 13_168_189_440_000.0,
    ];
    let y = 0.25 * x * x;
    let mut r = C[10];
    let mut k = 10;
    while k > 0 {
        k -= 1;
        r = r * y + C[k];
    }
    r
}

/// Material parameters as users give them, with Mitsuba's names and defaults.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HairParams {
    /// Absorption coefficient per unit fibre radius (RGB). Mitsuba's `sigma_a` (times its `scale`), or the melanin
    /// mix.
    pub sigma_a: Vec3,
    /// Longitudinal roughness beta_m in [0, 1] (Mitsuba's `longitudinal_roughness`, default 0.3).
    pub roughness: f32,
    /// Azimuthal roughness beta_n in [0, 1] (Mitsuba's `azimuthal_roughness`, default 0.3).
    pub azimuthal_roughness: f32,
    /// Cuticle scale tilt alpha in degrees (Mitsuba's `scale_tilt`, default 2).
    pub tilt_degrees: f32,
    /// Interior index of refraction (Mitsuba's `int_ior`, default "amber" = 1.55); the exterior is air (1.000277).
    pub ior: f32,
}

impl Default for HairParams {
    /// Mitsuba's defaults: eumelanin 1.3, pheomelanin 0.2, both roughnesses 0.3, tilt 2°, ior 1.55.
    fn default() -> Self {
        HairParams::from_melanin(1.3, 0.2, 0.3, 0.3, 2.0, 1.55)
    }
}

impl HairParams {
    /// Absorption from pigment concentrations: `sigma_a = eumelanin · (0.419, 0.697, 1.37) + pheomelanin · (0.187,
    /// 0.4, 1.05)`, Mitsuba's RGB-mode `absorption()`. Negative or NaN concentrations count as 0.
    pub fn from_melanin(
        eumelanin: f32,
        pheomelanin: f32,
        roughness: f32,
        azimuthal_roughness: f32,
        tilt_degrees: f32,
        ior: f32,
    ) -> HairParams {
        // The engine holds the coefficients, so the interactive `fibre` shader absorbs alike.
        let sigma_a = grsh_engine::HairMaterial::melanin_sigma_a(eumelanin.max(0.0), pheomelanin.max(0.0));
        HairParams::from_sigma_a(sigma_a, roughness, azimuthal_roughness, tilt_degrees, ior)
    }

    /// Absorption that gives a mass of hair roughly the colour `rgb` (Chiang et al. 2016's fit, pbrt's
    /// `HairBxDF::SigmaAFromReflectance`): `sigma_a = (ln c / (5.969 - 0.215 b + 2.532 b² - 10.73 b³ + 5.574 b⁴ +
    /// 0.245 b⁵))²` with `b` the azimuthal roughness. Mitsuba has no colour parameter; this is pbrt's. Channels are
    /// clamped to [1e-4, 1] so black stays finite (NaN counts as white), and `b` is clamped like the model does.
    pub fn from_colour(rgb: Vec3, roughness: f32, azimuthal_roughness: f32, tilt_degrees: f32, ior: f32) -> HairParams {
        let b = sanitize(azimuthal_roughness, MIN_ROUGHNESS, 1.0, 0.3);
        let sigma_a = grsh_engine::HairMaterial::colour_sigma_a(rgb, b);
        HairParams::from_sigma_a(sigma_a, roughness, azimuthal_roughness, tilt_degrees, ior)
    }

    /// Absorption given directly, per unit fibre radius. Negative or NaN channels count as 0 (pbrt's `ClampZero`).
    pub fn from_sigma_a(
        sigma_a: Vec3,
        roughness: f32,
        azimuthal_roughness: f32,
        tilt_degrees: f32,
        ior: f32,
    ) -> HairParams {
        HairParams { sigma_a: sigma_a.max(Vec3::ZERO), roughness, azimuthal_roughness, tilt_degrees, ior }
    }
}

/// Constants of one longitudinal lobe `M_p` with variance `v`.
#[derive(Clone, Copy, Debug)]
struct Lobe {
    v: f32,
    inv_v: f32,
    /// Normalisation: `1 / (2 v sinh(1/v))` for wide lobes, `e^0.6931 / (2 v)` for narrow ones (where `sinh` would
    /// overflow and Mitsuba switches to the log form).
    norm: f32,
    /// Mitsuba's `kappa > 10` switch between the direct and the log-space form.
    narrow: bool,
    /// `exp(-2 / v)`, needed by the sampling routine.
    exp_m2_over_v: f32,
}

impl Lobe {
    fn new(v: f32) -> Lobe {
        let inv_v = 1.0 / v;
        let narrow = inv_v > 10.0;
        let norm = if narrow { MITSUBA_LN_2.exp() * 0.5 * inv_v } else { inv_v / (2.0 * inv_v.sinh()) };
        Lobe { v, inv_v, norm, narrow, exp_m2_over_v: (-2.0 * inv_v).exp() }
    }

    /// d'Eon's `M_p(theta_i, theta_o)`, normalised so that `∫ M_p cos(theta_i) dtheta_i = 1`. Arguments are sines and
    /// (non-negative) cosines of the two longitudinal angles; it is symmetric in them.
    #[inline(always)]
    fn eval(&self, cos_i: f32, sin_i: f32, cos_o: f32, sin_o: f32) -> f32 {
        let a = cos_i * cos_o * self.inv_v;
        let b = sin_i * sin_o * self.inv_v;
        // For narrow lobes Mitsuba computes exp(-b + log_i0(a) - 1/v + ...), which cancels two numbers of size 1/v in
        // f32. The same algebra with -b + a - 1/v written as -|(cos_i, sin_i) - (cos_o, -sin_o)|² / (2v) has no such
        // cancellation and needs no logarithm.
        let dc = cos_i - cos_o;
        let ds = sin_i + sin_o;
        let d = 0.5 * self.inv_v * (dc * dc + ds * ds);
        // Both forms are computed and one selected, so the lobes have no data-dependent branch; I0 overflowing to
        // infinity in the unused form is harmless.
        let asymptotic = self.narrow && a > 12.0;
        let inv_a = 1.0 / a;
        // Mitsuba's asymptotic log I0(a) = a + (ln(1 / (2π a)) + 1 / (8a)) / 2, i.e. I0(a) e^-a = e^(1/16a) / √(2π a).
        let asymptotic_arg = 0.0625 * inv_a - d;
        let asymptotic_factor = (inv_a * INV_TAU).sqrt();
        // In the narrow series form, I0(a) e^-a ≤ 1 keeps the product in range; its exponent only underflows where
        // M_p is below 1e-30 anyway.
        let series_arg = if self.narrow { -d - a } else { -b };
        let (arg, factor) = if asymptotic { (asymptotic_arg, asymptotic_factor) } else { (series_arg, bessel_i0(a)) };
        fast_exp(arg) * factor * self.norm
    }
}

/// Everything that depends only on the material, computed once per material.
#[derive(Clone, Copy, Debug)]
pub struct HairModel {
    sigma_a: Vec3,
    eta: f32,
    eta_sq: f32,
    inv_eta: f32,
    inv_eta_sq: f32,
    /// Longitudinal lobes R, TT, TRT and the lumped remainder.
    lobes: [Lobe; P_MAX + 1],
    /// Logistic scale `s` of the azimuthal lobes and constants of its trimming to [-π, π].
    s: f32,
    inv_s: f32,
    logistic_cdf_minus_pi: f32,
    logistic_trim: f32,
    inv_logistic_trim: f32,
    /// Sine and cosine of the tilt applied to `theta_o` for lobes R, TT, TRT: -2α, α, 4α (Mitsuba's
    /// `reframe_with_scales`; pbrt identical).
    tilt_sin: [f32; P_MAX],
    tilt_cos: [f32; P_MAX],
}

impl HairModel {
    /// Derives the lobe constants from user parameters. Roughnesses are clamped to [`MIN_ROUGHNESS`, 1] (Mitsuba
    /// rejects values outside [0, 1]), non-finite inputs fall back to Mitsuba's defaults, and `ior` is divided by air's
    /// 1.000277 as Mitsuba's `int_ior / ext_ior`.
    pub fn new(p: &HairParams) -> HairModel {
        let beta_m = sanitize(p.roughness, MIN_ROUGHNESS, 1.0, 0.3);
        let beta_n = sanitize(p.azimuthal_roughness, MIN_ROUGHNESS, 1.0, 0.3);
        let sigma_a = Vec3::new(
            sanitize(p.sigma_a.x, 0.0, f32::MAX, 0.0),
            sanitize(p.sigma_a.y, 0.0, f32::MAX, 0.0),
            sanitize(p.sigma_a.z, 0.0, f32::MAX, 0.0),
        );
        let eta = if p.ior.is_finite() { (p.ior / AIR_IOR).max(MIN_ETA) } else { 1.55 / AIR_IOR };

        // Chiang et al.'s fits from user roughness to the variance of M_p and the logistic scale of N_p, as in
        // Mitsuba's `update()`: TT is four times narrower than R, TRT and the remainder four times wider.
        let r = 0.726 * beta_m + 0.812 * beta_m * beta_m + 3.7 * beta_m.powi(20);
        let v0 = r * r;
        let lobes = [Lobe::new(v0), Lobe::new(0.25 * v0), Lobe::new(4.0 * v0), Lobe::new(4.0 * v0)];
        let s = 0.626_657_07 * (0.265 * beta_n + 1.194 * beta_n * beta_n + 5.372 * beta_n.powi(22));
        let inv_s = 1.0 / s;
        let cdf = |x: f32| 1.0 / (1.0 + (-x * inv_s).exp());
        let logistic_cdf_minus_pi = cdf(-PI);
        let logistic_trim = cdf(PI) - logistic_cdf_minus_pi;

        // Mitsuba builds the tilt angles by doubling sin/cos of alpha; doing the same keeps the rounding alike.
        let tilt = if p.tilt_degrees.is_finite() { p.tilt_degrees.to_radians() } else { 0.0 };
        let s0 = tilt.sin();
        let c0 = safe_sqrt(1.0 - s0 * s0);
        let s1 = 2.0 * c0 * s0;
        let c1 = c0 * c0 - s0 * s0;
        let s2 = 2.0 * c1 * s1;
        let c2 = c1 * c1 - s1 * s1;

        HairModel {
            sigma_a,
            eta,
            eta_sq: eta * eta,
            inv_eta: 1.0 / eta,
            inv_eta_sq: 1.0 / (eta * eta),
            lobes,
            s,
            inv_s,
            logistic_cdf_minus_pi,
            logistic_trim,
            inv_logistic_trim: 1.0 / logistic_trim,
            tilt_sin: [-s1, s0, s2],
            tilt_cos: [c1, c0, c2],
        }
    }

    /// The effective absorption, after sanitising.
    pub fn sigma_a(&self) -> Vec3 {
        self.sigma_a
    }

    /// The relative index of refraction `int_ior / 1.000277`.
    pub fn eta(&self) -> f32 {
        self.eta
    }

    /// Trimmed logistic `N_p` density of an azimuth offset from the lobe's centre, normalised over [-π, π].
    #[inline(always)]
    fn azimuthal(&self, x: f32) -> f32 {
        let x = wrap_pi(x).abs();
        let e = fast_exp(-x * self.inv_s);
        let d = 1.0 + e;
        e * self.inv_s / (d * d) * self.inv_logistic_trim
    }

    /// Inverts the trimmed logistic CDF (Mitsuba's `trimmed_logistic_sample`).
    #[inline(always)]
    fn sample_azimuthal(&self, u: f32) -> f32 {
        let x = -self.s * (1.0 / (u * self.logistic_trim + self.logistic_cdf_minus_pi) - 1.0).ln();
        clamp_nan(x, -PI, PI)
    }
}

/// The BSDF at one hit: a material and the offset `h`. Cheap to build (one `asin`, one `sqrt`).
#[derive(Clone, Copy, Debug)]
pub struct HairBsdf<'a> {
    model: &'a HairModel,
    /// The material's absorption unless a texture overrides it at this hit.
    sigma_a: Vec3,
    h: f32,
    gamma_o: f32,
    cos_gamma_o: f32,
}

/// A sampled incident direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HairSample {
    /// Direction towards the light, in the local frame.
    pub wi: Vec3,
    /// `eval(wo, wi) / pdf`.
    pub weight: Vec3,
    /// Solid-angle density of `wi`.
    pub pdf: f32,
}

impl<'a> HairBsdf<'a> {
    /// `h` is the offset across the fibre (see the module docs); it is clamped to [-1, 1] and NaN counts as 0.
    #[inline]
    pub fn new(model: &'a HairModel, h: f32) -> Self {
        let h = if h.is_nan() { 0.0 } else { clamp_unit(h) };
        HairBsdf { model, sigma_a: model.sigma_a, h, gamma_o: h.asin(), cos_gamma_o: safe_sqrt(1.0 - h * h) }
    }

    /// Replaces the absorption at this hit, for textured `sigma_a` (Mitsuba accepts a texture there), without
    /// rebuilding the model. Negative or non-finite channels count as 0.
    #[inline]
    pub fn with_sigma_a(mut self, sigma_a: Vec3) -> Self {
        let fix = |x: f32| if x.is_finite() { x.max(0.0) } else { 0.0 };
        self.sigma_a = Vec3::new(fix(sigma_a.x), fix(sigma_a.y), fix(sigma_a.z));
        self
    }

    /// The offset in use, after clamping.
    pub fn h(&self) -> f32 {
        self.h
    }

    /// Precomputes everything that depends on `wo` alone (attenuation, refraction, tilted angles), so that several
    /// evaluations and a sample at one path vertex share it.
    #[inline]
    pub fn with_wo(&self, wo: Vec3) -> HairBsdfWo<'a> {
        let m = self.model;
        let sin_o = clamp_unit(wo.x);
        let cos_o = safe_sqrt(1.0 - sin_o * sin_o);

        // Unit projection of wo onto the normal plane; along the tangent any azimuth will do (Mitsuba's atan2(0, 0)).
        let r2 = wo.y * wo.y + wo.z * wo.z;
        let (dir_z, dir_y) = if r2 > 0.0 {
            let inv = 1.0 / r2.sqrt();
            (wo.z * inv, wo.y * inv)
        } else {
            (1.0, 0.0)
        };

        // Refraction into the fibre: Bravais' index eta' = sqrt(eta² - sin²) / cos for the azimuthal plane. Written
        // as h·cos / sqrt(...) it needs no division by cos(theta_o), which is 0 along the tangent.
        let sin_gamma_t = self.h * cos_o / safe_sqrt(m.eta_sq - sin_o * sin_o);
        let gamma_t = safe_asin(sin_gamma_t);
        let cos_gamma_t = safe_sqrt(1.0 - sin_gamma_t * sin_gamma_t);
        let sin_theta_t = sin_o * m.inv_eta;
        let cos_theta_t = safe_sqrt(1.0 - sin_theta_t * sin_theta_t);

        // One crossing of a unit-radius fibre has length 2 cos(gamma_t) / cos(theta_t); see the module docs.
        let length = 2.0 * cos_gamma_t / cos_theta_t;
        let t = Vec3::new(
            fast_exp(-self.sigma_a.x * length),
            fast_exp(-self.sigma_a.y * length),
            fast_exp(-self.sigma_a.z * length),
        );

        // Attenuation per lobe (Mitsuba's `attenuation()`): Fresnel at the angle between wo and the surface normal.
        let f = fresnel_dielectric(cos_o * self.cos_gamma_o, m.eta, m.inv_eta_sq);
        let a0 = Vec3::splat(f);
        let a1 = (1.0 - f) * (1.0 - f) * t;
        let a2 = a1 * t * f;
        // The geometric sum of all longer paths. At grazing incidence f = 1 makes this 0/0 with white fibres; a2 is 0
        // there, so bounding the denominator gives the right limit, 0.
        let a3 = a2 * f * t / (Vec3::ONE - t * f).max(Vec3::splat(1.0e-7));
        let ap = [a0, a1, a2, a3];

        let lum = [ap[0].dot(LUMINANCE), ap[1].dot(LUMINANCE), ap[2].dot(LUMINANCE), ap[3].dot(LUMINANCE)];
        let sum = lum[0] + lum[1] + lum[2] + lum[3];
        let ap_pdf = if sum > 0.0 && sum.is_finite() {
            let inv = 1.0 / sum;
            [lum[0] * inv, lum[1] * inv, lum[2] * inv, lum[3] * inv]
        } else {
            [0.0; P_MAX + 1]
        };

        let mut sin_op = [0.0; P_MAX];
        let mut cos_op = [0.0; P_MAX];
        let mut phi_p = [0.0; P_MAX];
        for p in 0..P_MAX {
            sin_op[p] = sin_o * m.tilt_cos[p] + cos_o * m.tilt_sin[p];
            // Mitsuba takes |cos| so a tilt past the pole stays a valid direction.
            cos_op[p] = (cos_o * m.tilt_cos[p] - sin_o * m.tilt_sin[p]).abs();
            // Centre of N_p: the azimuth change of a perfectly specular path, 2p gamma_t - 2 gamma_o + p π.
            phi_p[p] = 2.0 * p as f32 * gamma_t - 2.0 * self.gamma_o + p as f32 * PI;
        }

        HairBsdfWo { model: m, sin_o, cos_o, dir_z, dir_y, sin_op, cos_op, phi_p, ap, ap_pdf }
    }

    /// Integrand weight per unit solid angle of `wi`, cosine included (see the module docs).
    #[inline]
    pub fn eval(&self, wo: Vec3, wi: Vec3) -> Vec3 {
        self.with_wo(wo).eval(wi)
    }

    /// Solid-angle density with which `sample` produces `wi`.
    #[inline]
    pub fn pdf(&self, wo: Vec3, wi: Vec3) -> f32 {
        self.with_wo(wo).pdf(wi)
    }

    /// `eval` and `pdf` together, sharing their work.
    #[inline]
    pub fn eval_pdf(&self, wo: Vec3, wi: Vec3) -> (Vec3, f32) {
        self.with_wo(wo).eval_pdf(wi)
    }

    /// Importance-samples `wi` from four uniform numbers in [0, 1): lobe, azimuth, and two for the longitudinal
    /// lobe. `None` when nothing can be sampled (a zero or non-finite pdf).
    #[inline]
    pub fn sample(&self, wo: Vec3, u: [f32; 4]) -> Option<HairSample> {
        self.with_wo(wo).sample(u)
    }
}

/// A [`HairBsdf`] with `wo` fixed: evaluating and sampling it repeats none of the `wo`-only work.
#[derive(Clone, Copy, Debug)]
pub struct HairBsdfWo<'a> {
    model: &'a HairModel,
    sin_o: f32,
    cos_o: f32,
    /// Unit projection of wo onto the normal plane, as (z, y).
    dir_z: f32,
    dir_y: f32,
    /// Longitudinal angle of wo tilted for lobes R, TT, TRT.
    sin_op: [f32; P_MAX],
    cos_op: [f32; P_MAX],
    /// Azimuthal centre of lobes R, TT, TRT.
    phi_p: [f32; P_MAX],
    /// Attenuation of each lobe and the probability of sampling it.
    ap: [Vec3; P_MAX + 1],
    ap_pdf: [f32; P_MAX + 1],
}

impl HairBsdfWo<'_> {
    /// See [`HairBsdf::eval`].
    #[inline]
    pub fn eval(&self, wi: Vec3) -> Vec3 {
        self.eval_pdf(wi).0
    }

    /// See [`HairBsdf::pdf`].
    #[inline]
    pub fn pdf(&self, wi: Vec3) -> f32 {
        self.eval_pdf(wi).1
    }

    /// Mitsuba's `eval_pdf`: both sums share `M_p` and `N_p`.
    #[inline]
    pub fn eval_pdf(&self, wi: Vec3) -> (Vec3, f32) {
        let m = self.model;
        let sin_i = clamp_unit(wi.x);
        let cos_i = safe_sqrt(1.0 - sin_i * sin_i);
        // phi_i - phi_o from one atan2 of the normal-plane projections, instead of two.
        let c = self.dir_z * wi.z + self.dir_y * wi.y;
        let s = self.dir_z * wi.y - self.dir_y * wi.z;
        let dphi = fast_atan2(s, c);

        let mut value = Vec3::ZERO;
        let mut pdf = 0.0;
        for p in 0..P_MAX {
            let mn = m.lobes[p].eval(cos_i, sin_i, self.cos_op[p], self.sin_op[p]) * m.azimuthal(dphi - self.phi_p[p]);
            value += self.ap[p] * mn;
            pdf += self.ap_pdf[p] * mn;
        }
        // The remainder is azimuthally uniform and, as in Mitsuba and pbrt, not tilted.
        let mr = m.lobes[P_MAX].eval(cos_i, sin_i, self.cos_o, self.sin_o) * INV_TAU;
        value += self.ap[P_MAX] * mr;
        pdf += self.ap_pdf[P_MAX] * mr;

        // Mitsuba zeroes NaN and infinite results component by component; so do we.
        let fix = |x: f32| if x.is_finite() { x } else { 0.0 };
        (Vec3::new(fix(value.x), fix(value.y), fix(value.z)), fix(pdf))
    }

    /// See [`HairBsdf::sample`]. Mitsuba reuses the rescaled lobe-selection number for the azimuth; we take a fresh
    /// one (`u[1]`), which has the same distribution and keeps full precision in f32.
    #[inline]
    pub fn sample(&self, u: [f32; 4]) -> Option<HairSample> {
        let m = self.model;
        // Out-of-range or NaN numbers would otherwise give NaN directions.
        let u = u.map(|x| clamp_nan(x, 0.0, 1.0));

        // Pick a lobe in proportion to the luminance of its attenuation.
        let mut ul = u[0];
        let mut p = P_MAX;
        for (i, &w) in self.ap_pdf[..P_MAX].iter().enumerate() {
            if ul < w {
                p = i;
                break;
            }
            ul -= w;
        }
        if self.ap_pdf[p] <= 0.0 {
            return None;
        }

        // Sample d'Eon's M_p around the (tilted) mirror direction of wo: cos of the cone angle, then a uniform angle
        // around the cone. ln(u + (1 - u) e^{-2/v}) is the exact inverse; clamping to -1 covers e^{-2/v} underflow.
        let lobe = &m.lobes[p];
        let (sin_op, cos_op) = if p < P_MAX { (self.sin_op[p], self.cos_op[p]) } else { (self.sin_o, self.cos_o) };
        let cos_cone = clamp_unit(1.0 + lobe.v * (u[2] + (1.0 - u[2]) * lobe.exp_m2_over_v).ln());
        let sin_cone = safe_sqrt(1.0 - cos_cone * cos_cone);
        let cos_around = (TAU * u[3]).cos();
        let sin_i = clamp_unit(-cos_cone * sin_op + sin_cone * cos_around * cos_op);
        let cos_i = safe_sqrt(1.0 - sin_i * sin_i);

        // Sample N_p: the trimmed logistic about the specular azimuth, or uniform for the remainder.
        let dphi = if p < P_MAX { self.phi_p[p] + m.sample_azimuthal(u[1]) } else { TAU * u[1] };
        let (sd, cd) = dphi.sin_cos();
        let z = self.dir_z * cd - self.dir_y * sd;
        let y = self.dir_y * cd + self.dir_z * sd;
        let wi = Vec3::new(sin_i, cos_i * y, cos_i * z);

        let (value, pdf) = self.eval_pdf(wi);
        if pdf.is_nan() || pdf <= 0.0 {
            return None;
        }
        let weight = value / pdf;
        if !weight.is_finite() {
            return None;
        }
        Some(HairSample { wi, weight, pdf })
    }
}

/// The offset `h` of a hit, from the ray direction `d` (towards the surface), the fibre tangent (root to tip) and the
/// outward shading normal, exactly as Mitsuba derives it from its shading frame: `h = dot(n, normalize(cross(d,
/// t')))` with `t'` the tangent made orthogonal to `n`. On a cylinder this is `dot(hit - axis, e) / radius`; on a
/// tapered fibre (cone normal) it keeps matching Mitsuba. 0 for degenerate input.
pub fn offset_h(ray_dir: Vec3, tangent: Vec3, normal: Vec3) -> f32 {
    let (x, y, _) = hair_frame(tangent, normal);
    let e = ray_dir.cross(x);
    let len = e.length();
    if len > 0.0 && len.is_finite() {
        clamp_unit(y.dot(e) / len)
    } else {
        0.0
    }
}

/// The local frame Mitsuba's hair BSDF effectively uses, as (x, y, z): x = the tangent made orthogonal to the
/// normal, y = the normal, z = x × y. World directions map to local ones by dotting with the three axes. Degenerate
/// input falls back to an arbitrary orthonormal frame rather than NaN.
pub fn hair_frame(tangent: Vec3, normal: Vec3) -> (Vec3, Vec3, Vec3) {
    let y = normal.normalize_or(Vec3::Y);
    let x = (tangent - y * y.dot(tangent)).normalize_or(y.any_orthonormal_vector());
    (x, y, x.cross(y))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// PCG32 (O'Neill), so the tests are deterministic without a dependency.
    struct Rng(u64);

    impl Rng {
        fn new(seed: u64) -> Rng {
            let mut r = Rng(seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407));
            r.next_u32();
            r
        }

        fn next_u32(&mut self) -> u32 {
            let old = self.0;
            self.0 = old.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
            let rot = (old >> 59) as u32;
            xorshifted.rotate_right(rot)
        }

        /// Uniform in [0, 1).
        fn f32(&mut self) -> f32 {
            (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
        }

        fn u4(&mut self) -> [f32; 4] {
            [self.f32(), self.f32(), self.f32(), self.f32()]
        }

        fn sphere(&mut self) -> Vec3 {
            sphere_dir(2.0 * self.f32() - 1.0, TAU * self.f32())
        }
    }

    /// Direction with sin(theta) = `x` and azimuth `phi` = atan2(y, z).
    fn sphere_dir(x: f32, phi: f32) -> Vec3 {
        let r = safe_sqrt(1.0 - x * x);
        Vec3::new(x, r * phi.sin(), r * phi.cos())
    }

    fn dir(theta: f32, phi: f32) -> Vec3 {
        Vec3::new(theta.sin(), theta.cos() * phi.sin(), theta.cos() * phi.cos())
    }

    fn params(roughness: f32, azimuthal: f32, tilt: f32, sigma_a: Vec3) -> HairParams {
        HairParams::from_sigma_a(sigma_a, roughness, azimuthal, tilt, 1.55)
    }

    /// ∫ eval dω over the sphere by stratified (jittered) sampling in (sin theta, phi), which resolves narrow lobes
    /// far better than independent uniform samples. The sum is kept in f64, as an f32 sum of a million terms drifts.
    fn integrate_eval(bsdf: &HairBsdf, wo: Vec3, rng: &mut Rng, n_x: usize, n_phi: usize) -> [f64; 3] {
        let b = bsdf.with_wo(wo);
        let mut sum = [0.0f64; 3];
        for i in 0..n_x {
            for j in 0..n_phi {
                let x = -1.0 + 2.0 * (i as f32 + rng.f32()) / n_x as f32;
                let phi = TAU * (j as f32 + rng.f32()) / n_phi as f32;
                let f = b.eval(sphere_dir(x, phi));
                for k in 0..3 {
                    sum[k] += f[k] as f64;
                }
            }
        }
        sum.map(|s| s * 4.0 * std::f64::consts::PI / (n_x * n_phi) as f64)
    }

    #[test]
    fn fast_exp_and_atan2_are_accurate() {
        let mut worst = 0.0f64;
        for k in 0..=2_000_000 {
            let x = -87.0 + 97.0 * k as f32 / 2_000_000.0;
            let want = (x as f64).exp();
            worst = worst.max(((fast_exp(x) as f64 - want) / want).abs());
        }
        assert!(worst < 2.5e-7, "exp: {worst}");
        assert_eq!(fast_exp(-100.0), 0.0);
        assert_eq!(fast_exp(f32::NEG_INFINITY), 0.0);
        assert!(fast_exp(f32::NAN).is_nan());
        assert!(fast_exp(1.0e9).is_finite());
        let mut rng = Rng::new(99);
        let mut worst = 0.0f64;
        for _ in 0..1_000_000 {
            let (y, x) = (2.0 * rng.f32() - 1.0, 2.0 * rng.f32() - 1.0);
            worst = worst.max((fast_atan2(y, x) as f64 - (y as f64).atan2(x as f64)).abs());
        }
        assert!(worst < 5e-7, "atan2: {worst}");
        for &(y, x) in &[(0.0f32, 1.0f32), (1.0, 0.0), (0.0, -1.0), (-1.0, 0.0), (1.0, 1.0), (-1.0, -1.0), (0.0, 0.0)] {
            assert!((fast_atan2(y, x) - y.atan2(x)).abs() < 5e-7, "({y}, {x})");
        }
        assert!(fast_atan2(f32::NAN, 1.0).is_nan() && fast_atan2(1.0, f32::NAN).is_nan());
    }

    #[test]
    fn melanin_defaults_match_mitsuba() {
        let p = HairParams::default();
        let expected = Vec3::new(1.3 * 0.419 + 0.2 * 0.187, 1.3 * 0.697 + 0.2 * 0.4, 1.3 * 1.37 + 0.2 * 1.05);
        assert!((p.sigma_a - expected).abs().max_element() < 1e-6, "{:?}", p.sigma_a);
        assert!((p.sigma_a - Vec3::new(0.5821, 0.9861, 1.991)).abs().max_element() < 1e-4);
        assert_eq!((p.roughness, p.azimuthal_roughness, p.tilt_degrees, p.ior), (0.3, 0.3, 2.0, 1.55));
        let m = HairModel::new(&p);
        assert!((m.eta() - 1.55 / 1.000_277).abs() < 1e-6);
        assert_eq!(HairParams::from_melanin(-1.0, f32::NAN, 0.3, 0.3, 2.0, 1.55).sigma_a, Vec3::ZERO);
    }

    #[test]
    fn colour_inversion_is_sensible() {
        // pbrt's formula, evaluated independently in f64.
        let reference = |c: f64, b: f64| {
            let d = 5.969 - 0.215 * b + 2.532 * b * b - 10.73 * b.powi(3) + 5.574 * b.powi(4) + 0.245 * b.powi(5);
            (c.ln() / d).powi(2)
        };
        let brown = Vec3::new(0.35, 0.2, 0.1);
        let p = HairParams::from_colour(brown, 0.3, 0.3, 2.0, 1.55);
        for k in 0..3 {
            let want = reference(brown[k] as f64, 0.3);
            assert!(((p.sigma_a[k] as f64 - want) / want).abs() < 1e-5, "{k}: {} vs {want}", p.sigma_a[k]);
        }
        assert!(p.sigma_a.min_element() > 0.0);
        // Brown hair absorbs blue most and red least.
        assert!(p.sigma_a.x < p.sigma_a.y && p.sigma_a.y < p.sigma_a.z);
        assert_eq!(HairParams::from_colour(Vec3::ONE, 0.3, 0.3, 2.0, 1.55).sigma_a, Vec3::ZERO);
        let black = HairParams::from_colour(Vec3::new(0.0, -1.0, f32::NAN), 0.3, 0.3, 2.0, 1.55).sigma_a;
        assert!(black.is_finite() && black.min_element() >= 0.0);
        // The fit inverts back: c = exp(-sqrt(sigma_a) * denominator).
        let b = 0.3f32;
        let denominator = 5.969 - 0.215 * b + 2.532 * b * b - 10.73 * b.powi(3) + 5.574 * b.powi(4) + 0.245 * b.powi(5);
        let back = Vec3::new(p.sigma_a.x.sqrt(), p.sigma_a.y.sqrt(), p.sigma_a.z.sqrt()) * -denominator;
        let back = Vec3::new(back.x.exp(), back.y.exp(), back.z.exp());
        assert!((back - brown).abs().max_element() < 1e-5, "{back:?}");
        // A darker colour needs more absorption in every channel.
        let darker = HairParams::from_colour(brown * 0.5, 0.3, 0.3, 2.0, 1.55);
        assert!(darker.sigma_a.cmpgt(p.sigma_a).all());
    }

    /// d'Eon's M_p in f64, with I0(a) e^-a from its integral (1/π) ∫_0^π e^(a (cos t - 1)) dt, which stays in range
    /// for any a.
    fn mp_reference(theta_i: f64, theta_o: f64, v: f64) -> f64 {
        let a = theta_i.cos() * theta_o.cos() / v;
        let b = theta_i.sin() * theta_o.sin() / v;
        let n = 20_000;
        let mut i0_scaled = 0.0;
        for k in 0..=n {
            let t = std::f64::consts::PI * k as f64 / n as f64;
            let w = if k == 0 || k == n {
                1.0
            } else if k % 2 == 1 {
                4.0
            } else {
                2.0
            };
            i0_scaled += w * (a * (t.cos() - 1.0)).exp();
        }
        i0_scaled /= 3.0 * n as f64;
        // 1 / (2 v sinh(1/v)) = exp(-1/v) / (v (1 - exp(-2/v))).
        i0_scaled * (a - b - 1.0 / v).exp() / (v * (1.0 - (-2.0 / v).exp()))
    }

    #[test]
    fn mp_matches_closed_form_and_normalises() {
        for &v in &[0.6f32, 0.15, 0.05, 0.0084, 1.0e-4] {
            let lobe = Lobe::new(v);
            for &(ti, to) in &[(0.0f32, 0.0f32), (-0.3, 0.25), (0.5, -0.6), (1.2, 0.1), (-0.05, 0.02)] {
                let got = lobe.eval(ti.cos(), ti.sin(), to.cos(), to.sin()) as f64;
                let want = mp_reference(ti as f64, to as f64, v as f64);
                // Mitsuba's truncated I0 series and asymptotic log I0 are each up to 0.5 % low.
                if want > 1e-20 {
                    assert!((got / want - 1.0).abs() < 6e-3, "v {v} ({ti}, {to}): {got} vs {want}");
                } else {
                    assert!(got < 1e-18, "v {v} ({ti}, {to}): {got} vs {want}");
                }
            }
            // ∫ M_p(theta_i, theta_o) cos(theta_i) dtheta_i = 1, by the midpoint rule on a fine grid.
            for &to in &[0.0f32, 0.4, -1.1, 1.5] {
                let n = 200_000;
                let mut sum = 0.0f64;
                for k in 0..n {
                    let ti = -PI / 2.0 + PI * (k as f32 + 0.5) / n as f32;
                    sum += (lobe.eval(ti.cos(), ti.sin(), to.cos(), to.sin()) * ti.cos()) as f64;
                }
                let integral = sum * PI as f64 / n as f64;
                assert!((integral - 1.0).abs() < 6e-3, "v {v} theta_o {to}: {integral}");
            }
        }
    }

    /// Mitsuba's `warp::square_to_rough_fiber_pdf` times 2π, transcribed literally (series I0, asymptotic log I0,
    /// kappa > 10 switch), in f64 so only the algebra is compared, not f32 rounding.
    fn mp_mitsuba(theta_i: f64, theta_o: f64, v: f64) -> f64 {
        let i0 = |x: f64| {
            let (mut result, x2, mut xi, mut denom) = (1.0, x * x, x * x, 4.0);
            for i in 1..=10 {
                let factor = i as f64 + 1.0;
                result += xi / denom;
                xi *= x2;
                denom *= 4.0 * factor * factor;
            }
            result
        };
        let log_i0 = |x: f64| {
            if x > 12.0 {
                x + 0.5 * ((1.0 / (2.0 * std::f64::consts::PI * x)).ln() + 1.0 / (8.0 * x))
            } else {
                i0(x).ln()
            }
        };
        let kappa = 1.0 / v;
        // Mitsuba's "theta" is measured from the tangent, so its cosines are our sines.
        let c = theta_i.sin() * theta_o.sin() * kappa;
        let s = theta_i.cos() * theta_o.cos() * kappa;
        if kappa > 10.0 {
            (-c + log_i0(s) - kappa + MITSUBA_LN_2 as f64 + (0.5 * kappa).ln()).exp()
        } else {
            (-c).exp() * i0(s) * kappa / (2.0 * kappa.sinh())
        }
    }

    #[test]
    fn mp_matches_mitsuba() {
        // The default roughness's lobes (v = 0.0846, 0.0211, 0.338) and a few more.
        for &v in &[0.084_6f32, 0.021_1, 0.338, 0.6, 0.05, 0.003] {
            let lobe = Lobe::new(v);
            for k in 0..200 {
                let ti = -1.5 + 3.0 * k as f32 / 199.0;
                for &to in &[0.0f32, 0.3, -0.9, 1.4] {
                    let got = lobe.eval(ti.cos(), ti.sin(), to.cos(), to.sin()) as f64;
                    let want = mp_mitsuba(ti as f64, to as f64, v as f64);
                    if want > 1e-6 {
                        assert!((got / want - 1.0).abs() < 1e-4, "v {v} ({ti}, {to}): {got} vs {want}");
                    } else {
                        assert!(got < 2e-6, "v {v} ({ti}, {to}): {got} vs {want}");
                    }
                }
            }
        }
    }

    /// Mitsuba's `Hair::eval`, transcribed literally in f64, in Mitsuba's axes (x = s, y = tangent, z = normal):
    /// `wi` is the camera side (`si.wi`), `wo` the light side, and h comes from `wi` through `gamma()`.
    fn eval_mitsuba(wi: [f64; 3], wo: [f64; 3], p: &HairParams) -> [f64; 3] {
        use std::f64::consts::PI;
        let sqr = |x: f64| x * x;
        let safe_sqrt = |x: f64| x.max(0.0).sqrt();
        let (beta_m, beta_n) = (p.roughness as f64, p.azimuthal_roughness as f64);
        let eta = p.ior as f64 / 1.000_277f32 as f64;
        let mut v = [0.0; 4];
        v[0] = sqr(0.726 * beta_m + 0.812 * sqr(beta_m) + 3.7 * beta_m.powi(20));
        v[1] = 0.25 * v[0];
        v[2] = 4.0 * v[0];
        v[3] = v[2];
        let s = (PI / 8.0).sqrt() * (0.265 * beta_n + 1.194 * sqr(beta_n) + 5.372 * beta_n.powi(22));
        let mut sin_2k = [(p.tilt_degrees as f64).to_radians().sin(), 0.0, 0.0];
        let mut cos_2k = [safe_sqrt(1.0 - sqr(sin_2k[0])), 0.0, 0.0];
        for i in 1..3 {
            sin_2k[i] = 2.0 * cos_2k[i - 1] * sin_2k[i - 1];
            cos_2k[i] = sqr(cos_2k[i - 1]) - sqr(sin_2k[i - 1]);
        }
        let proj = safe_sqrt(sqr(wi[0]) + sqr(wi[2]));
        let gamma = if proj == 0.0 { 0.0 } else { (wi[2] / proj).clamp(-1.0, 1.0).acos() };
        let gamma_i = if wi[0] < 0.0 { gamma } else { -gamma };
        let h = gamma_i.sin();
        let sin_theta_i = wi[1];
        let cos_theta_i = safe_sqrt(1.0 - sqr(sin_theta_i));
        let phi_i = wi[2].atan2(wi[0]);
        let phi_o = wo[2].atan2(wo[0]);
        let theta_o = wo[1].clamp(-1.0, 1.0).asin();
        let cos_theta_t = safe_sqrt(1.0 - sqr(sin_theta_i / eta));
        let eta_p = safe_sqrt(sqr(eta) - sqr(sin_theta_i)) / cos_theta_i;
        let sin_gamma_t = h / eta_p;
        let cos_gamma_t = safe_sqrt(1.0 - sqr(sin_gamma_t));
        let gamma_t = sin_gamma_t.clamp(-1.0, 1.0).asin();
        // Mitsuba's fresnel() for cos > 0, and attenuation().
        let c = cos_theta_i * safe_sqrt(1.0 - sqr(h));
        let ct = safe_sqrt(1.0 - (1.0 - c * c) / sqr(eta));
        let f = if c == 0.0 {
            1.0
        } else {
            0.5 * (sqr((c - eta * ct) / (c + eta * ct)) + sqr((ct - eta * c) / (ct + eta * c)))
        };
        let logistic = |x: f64| (-x.abs() / s).exp() / (s * sqr(1.0 + (-x.abs() / s).exp()));
        let cdf = |x: f64| 1.0 / (1.0 + (-x / s).exp());
        let delta_phi = phi_o - phi_i;
        let mut out = [0.0; 3];
        for (k, out) in out.iter_mut().enumerate() {
            let t = (-(p.sigma_a[k] as f64) * 2.0 * cos_gamma_t / cos_theta_t).exp();
            let mut a = [f, sqr(1.0 - f) * t, 0.0, 0.0];
            a[2] = a[1] * t * f;
            a[3] = a[2] * f * t / (1.0 - t * f);
            let mut value = 0.0;
            for pp in 0..3 {
                let (sin_ip, cos_ip) = match pp {
                    0 => (
                        sin_theta_i * cos_2k[1] - cos_theta_i * sin_2k[1],
                        cos_theta_i * cos_2k[1] + sin_theta_i * sin_2k[1],
                    ),
                    1 => (
                        sin_theta_i * cos_2k[0] + cos_theta_i * sin_2k[0],
                        cos_theta_i * cos_2k[0] - sin_theta_i * sin_2k[0],
                    ),
                    _ => (
                        sin_theta_i * cos_2k[2] + cos_theta_i * sin_2k[2],
                        cos_theta_i * cos_2k[2] - sin_theta_i * sin_2k[2],
                    ),
                };
                let theta_ip = sin_ip.atan2(cos_ip.abs());
                let longitudinal_2pi = mp_mitsuba(theta_ip, theta_o, v[pp]);
                let perfect = 2.0 * pp as f64 * gamma_t - 2.0 * gamma_i + pp as f64 * PI;
                let mut phi = (delta_phi - perfect) % (2.0 * PI);
                if phi < PI {
                    phi += 2.0 * PI;
                }
                if phi > PI {
                    phi -= 2.0 * PI;
                }
                value += longitudinal_2pi * a[pp] * logistic(phi) / (cdf(PI) - cdf(-PI));
            }
            value += mp_mitsuba(sin_theta_i.clamp(-1.0, 1.0).asin(), theta_o, v[3]) / (2.0 * PI) * a[3];
            *out = value;
        }
        out
    }

    #[test]
    fn eval_matches_mitsuba_transcription() {
        let mut rng = Rng::new(8);
        let cases = [
            HairParams::default(),
            HairParams::from_melanin(0.2, 0.4, 0.15, 0.5, -3.0, 1.55),
            HairParams::from_sigma_a(Vec3::new(0.05, 0.3, 2.0), 0.6, 0.2, 7.0, 1.6),
        ];
        for p in &cases {
            let m = HairModel::new(p);
            for _ in 0..3000 {
                // Mitsuba-frame directions; ours are (y, z, x) of them. The camera side must face the normal (our y):
                // curves cull back faces, and behind the normal Mitsuba's gamma() exceeds π/2, which asin(h) cannot
                // represent. Exact silhouettes are left out too: there an f32 h near ±1 fixes gamma only to about
                // sqrt(2e-7) rad, whereas Mitsuba's acos of the direction keeps full precision.
                let (mut a, b) = (rng.sphere(), rng.sphere());
                a.y = a.y.abs();
                if a.y < 0.05 * (a.y * a.y + a.z * a.z).sqrt() {
                    continue;
                }
                let (wi_mi, wo_mi) = ([a.z, a.x, a.y], [b.z, b.x, b.y]);
                let want = eval_mitsuba(wi_mi.map(|x| x as f64), wo_mi.map(|x| x as f64), p);
                let (cam, light) = (a, b);
                let h = mitsuba_h(Vec3::new(wi_mi[0], wi_mi[1], wi_mi[2]));
                let got = HairBsdf::new(&m, h).eval(cam, light);
                let scale = want.iter().fold(0.0f64, |x, &y| x.max(y));
                for k in 0..3 {
                    let err = (got[k] as f64 - want[k]).abs();
                    assert!(
                        err <= 2e-3 * want[k] + 1e-5 * scale.max(1e-3),
                        "{p:?} {cam:?} {light:?} ch {k}: {got:?} vs {want:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn mp_is_symmetric() {
        let lobe = Lobe::new(0.05);
        let (a, b) = (0.3f32, -0.7f32);
        let x = lobe.eval(a.cos(), a.sin(), b.cos(), b.sin());
        let y = lobe.eval(b.cos(), b.sin(), a.cos(), a.sin());
        assert!((x - y).abs() <= 1e-6 * x.abs());
    }

    #[test]
    fn np_normalises_over_phi() {
        for &beta_n in &[0.01f32, 0.1, 0.3, 0.7, 1.0] {
            let m = HairModel::new(&params(0.3, beta_n, 0.0, Vec3::ZERO));
            for &centre in &[0.0f32, -2.0 * 0.9f32.asin(), 2.5, 7.0] {
                let n = 400_000;
                let mut sum = 0.0f64;
                for k in 0..n {
                    let phi = -PI + TAU * (k as f32 + 0.5) / n as f32;
                    sum += m.azimuthal(phi - centre) as f64;
                }
                let integral = sum * TAU as f64 / n as f64;
                assert!((integral - 1.0).abs() < 1e-3, "beta_n {beta_n} centre {centre}: {integral}");
            }
            // The logistic peak value 1 / (4 s k) pins the density itself, not just its integral.
            let peak = m.azimuthal(0.0);
            assert!((peak - 1.0 / (4.0 * m.s * m.logistic_trim)).abs() < 1e-4 * peak);
        }
    }

    #[test]
    fn ap_at_normal_incidence_is_fresnel() {
        let sigma = Vec3::new(0.2, 0.5, 1.0);
        let m = HairModel::new(&params(0.3, 0.3, 0.0, sigma));
        let b = HairBsdf::new(&m, 0.0).with_wo(Vec3::Z);
        let eta = 1.55f32 / 1.000_277;
        let f = ((eta - 1.0) / (eta + 1.0)).powi(2);
        // Straight through the centre the path is one diameter, 2 radii.
        let t = Vec3::new((-0.4f32).exp(), (-1.0f32).exp(), (-2.0f32).exp());
        let want = [Vec3::splat(f), (1.0 - f) * (1.0 - f) * t, (1.0 - f) * (1.0 - f) * t * t * f];
        for (p, want) in want.iter().enumerate() {
            assert!((b.ap[p] - *want).abs().max_element() < 1e-6, "{p}: {:?} vs {want:?}", b.ap[p]);
        }
        let rest = want[2] * f * t / (Vec3::ONE - f * t);
        assert!((b.ap[3] - rest).abs().max_element() < 1e-6);
        // Absorption given per hit (a texture) behaves exactly like absorption given with the material.
        let white = HairModel::new(&params(0.3, 0.3, 0.0, Vec3::ZERO));
        let textured = HairBsdf::new(&white, 0.4).with_sigma_a(sigma);
        let (wo, wi) = (dir(0.3, 0.1), dir(-0.2, 2.5));
        assert_eq!(textured.eval_pdf(wo, wi), HairBsdf::new(&m, 0.4).eval_pdf(wo, wi));
        // Without absorption the four terms account for all the light.
        for &h in &[0.0f32, 0.5, -0.99, 1.0] {
            let b = HairBsdf::new(&white, h).with_wo(dir(0.7, 0.3));
            let total: Vec3 = b.ap.iter().copied().sum();
            assert!((total - Vec3::ONE).abs().max_element() < 1e-5, "h {h}: {total:?}");
        }
    }

    #[test]
    fn white_furnace_eval() {
        let mut rng = Rng::new(1);
        for &(beta_m, beta_n, tilt) in &[(0.3f32, 0.3f32, 2.0f32), (0.1, 0.1, 0.0), (0.7, 0.5, 5.0), (1.0, 1.0, 2.0)] {
            let m = HairModel::new(&params(beta_m, beta_n, tilt, Vec3::ZERO));
            for &theta in &[-80.0f32, -30.0, 0.0, 45.0, 80.0] {
                for &h in &[-0.95f32, 0.0, 0.6] {
                    let bsdf = HairBsdf::new(&m, h);
                    let wo = dir(theta.to_radians(), 0.7);
                    // The narrowest lobes need a finer grid to keep the estimate within 0.2 % or so.
                    let (n_x, n_phi) = if beta_m < 0.2 { (1000, 1000) } else { (400, 500) };
                    let e = integrate_eval(&bsdf, wo, &mut rng, n_x, n_phi);
                    assert!(
                        e.iter().all(|&x| (x - 1.0).abs() < 0.01),
                        "beta ({beta_m}, {beta_n}) theta {theta} h {h}: {e:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn white_furnace_sampled() {
        let mut rng = Rng::new(2);
        for &(beta_m, beta_n, tilt) in &[(0.3f32, 0.3f32, 2.0f32), (0.1, 0.1, 0.0), (0.7, 0.5, 5.0), (1.0, 1.0, 2.0)] {
            let m = HairModel::new(&params(beta_m, beta_n, tilt, Vec3::ZERO));
            let n = 200_000;
            let mut sum = 0.0f64;
            for _ in 0..n {
                let bsdf = HairBsdf::new(&m, 2.0 * rng.f32() - 1.0);
                let wo = rng.sphere();
                if let Some(s) = bsdf.sample(wo, rng.u4()) {
                    // Without absorption sampling is exact (pbrt's "SamplingWeights" test), so every weight is 1.
                    assert!((s.weight - Vec3::ONE).abs().max_element() < 1e-3, "{s:?} wo {wo:?}");
                    sum += s.weight.x as f64;
                }
            }
            let mean = sum / n as f64;
            assert!((mean - 1.0).abs() < 0.01, "beta ({beta_m}, {beta_n}): {mean}");
        }
    }

    #[test]
    fn sample_weight_and_pdf_agree_with_eval() {
        let mut rng = Rng::new(3);
        let configs = [
            HairParams::default(),
            params(0.15, 0.6, -4.0, Vec3::new(0.1, 0.4, 2.0)),
            params(0.8, 0.2, 8.0, Vec3::splat(3.0)),
        ];
        for p in &configs {
            let m = HairModel::new(p);
            for _ in 0..20_000 {
                let bsdf = HairBsdf::new(&m, 2.0 * rng.f32() - 1.0);
                let wo = rng.sphere();
                let Some(s) = bsdf.sample(wo, rng.u4()) else { continue };
                assert!((s.wi.length() - 1.0).abs() < 1e-4);
                let (f, pdf) = bsdf.eval_pdf(wo, s.wi);
                assert!((s.pdf - pdf).abs() <= 1e-3 * pdf, "{} vs {pdf}", s.pdf);
                assert!((s.weight * s.pdf - f).abs().max_element() <= 1e-3 * f.max_element(), "{s:?} vs {f:?}");
                assert_eq!(bsdf.eval(wo, s.wi), f);
                assert_eq!(bsdf.pdf(wo, s.wi), pdf);
            }
        }
    }

    #[test]
    fn sampling_histogram_matches_pdf() {
        const NX: usize = 20;
        const NPHI: usize = 40;
        const SUB: usize = 6;
        let cases = [
            (HairParams::default(), 0.3f32, dir(0.4, 1.0)),
            (params(0.5, 0.6, 5.0, Vec3::new(0.05, 0.2, 0.6)), -0.7, dir(-1.0, -2.0)),
            (params(0.25, 0.4, -3.0, Vec3::ZERO), 0.95, dir(1.2, 0.2)),
        ];
        let mut rng = Rng::new(4);
        for (case, (p, h, wo)) in cases.iter().enumerate() {
            let m = HairModel::new(p);
            let b = HairBsdf::new(&m, *h).with_wo(*wo);
            let n = 200_000;
            let mut observed = vec![0.0f64; NX * NPHI];
            let cell = |w: Vec3| {
                let i = (((w.x + 1.0) * 0.5 * NX as f32) as usize).min(NX - 1);
                let phi = w.y.atan2(w.z).rem_euclid(TAU);
                let j = ((phi * INV_TAU * NPHI as f32) as usize).min(NPHI - 1);
                i * NPHI + j
            };
            for _ in 0..n {
                if let Some(s) = b.sample(rng.u4()) {
                    observed[cell(s.wi)] += 1.0;
                }
            }
            // Expected counts: the pdf integrated over each cell (dω = d(sin theta) dphi) by the midpoint rule.
            let mut expected = vec![0.0f64; NX * NPHI];
            let (dx, dphi) = (2.0 / (NX * SUB) as f32, TAU / (NPHI * SUB) as f32);
            for i in 0..NX * SUB {
                for j in 0..NPHI * SUB {
                    let w = sphere_dir(-1.0 + (i as f32 + 0.5) * dx, (j as f32 + 0.5) * dphi);
                    expected[(i / SUB) * NPHI + j / SUB] += (b.pdf(w) * dx * dphi) as f64;
                }
            }
            let total: f64 = expected.iter().sum();
            assert!((total - 1.0).abs() < 0.01, "case {case}: pdf integrates to {total}");
            // Pearson's chi²; cells expecting fewer than 5 samples are pooled.
            let (mut chi2, mut dof, mut pool_o, mut pool_e) = (0.0, 0usize, 0.0, 0.0);
            for k in 0..NX * NPHI {
                let e = expected[k] * n as f64;
                if e < 5.0 {
                    pool_o += observed[k];
                    pool_e += e;
                } else {
                    chi2 += (observed[k] - e).powi(2) / e;
                    dof += 1;
                }
            }
            if pool_e >= 5.0 {
                chi2 += (pool_o - pool_e).powi(2) / pool_e;
                dof += 1;
            }
            let dof = dof as f64 - 1.0;
            // A fixed seed makes this deterministic; the bound is dof plus five standard deviations.
            assert!(chi2 < dof + 5.0 * (2.0 * dof).sqrt(), "case {case}: chi2 {chi2} for {dof} dof");
        }
    }

    #[test]
    fn reciprocity() {
        // The model is not reciprocal: A_p, gamma_t and the tilt are computed from wo only (pbrt's "Reciprocity"
        // test is disabled with #if 0 for this reason). What holds exactly, with tilt 0, is
        // eval_h(wo, wi) = eval_-h(wi, wo) whenever |theta_i| = |theta_o|: the attenuation then sees the same angle,
        // M_p is symmetric, and swapping reverses the azimuth, which negating h undoes.
        let m = HairModel::new(&params(0.3, 0.4, 0.0, Vec3::new(0.3, 0.6, 1.2)));
        let mut rng = Rng::new(5);
        for _ in 0..2_000 {
            let h = 2.0 * rng.f32() - 1.0;
            let theta = (rng.f32() - 0.5) * 3.0;
            let sign = if rng.f32() < 0.5 { -1.0 } else { 1.0 };
            let wo = dir(theta, TAU * rng.f32());
            let wi = dir(sign * theta, TAU * rng.f32());
            let a = HairBsdf::new(&m, h).eval(wo, wi);
            let b = HairBsdf::new(&m, -h).eval(wi, wo);
            assert!((a - b).abs().max_element() <= 1e-4 * a.max_element().max(1e-3), "{a:?} vs {b:?}");
        }
        // In general the plain swap differs, and the tilt breaks even the identity above.
        let (wo, wi) = (dir(0.2, 0.0), dir(-0.9, 2.0));
        let a = HairBsdf::new(&m, 0.3).eval(wo, wi);
        let b = HairBsdf::new(&m, 0.3).eval(wi, wo);
        assert!((a - b).abs().max_element() > 1e-3 * a.max_element());
        let tilted = HairModel::new(&params(0.3, 0.4, 4.0, Vec3::new(0.3, 0.6, 1.2)));
        let (wo, wi) = (dir(0.5, 0.0), dir(-0.5, 1.0));
        let a = HairBsdf::new(&tilted, 0.3).eval(wo, wi);
        let b = HairBsdf::new(&tilted, -0.3).eval(wi, wo);
        assert!((a - b).abs().max_element() > 1e-3 * a.max_element());
    }

    /// Mitsuba's `gamma()` and h = sin(gamma), transcribed in Mitsuba's axes (x = s, y = tangent, z = normal).
    fn mitsuba_h(w_mitsuba: Vec3) -> f32 {
        let proj = (w_mitsuba.x * w_mitsuba.x + w_mitsuba.z * w_mitsuba.z).sqrt();
        let gamma = if proj == 0.0 { 0.0 } else { clamp_unit(w_mitsuba.z / proj).acos() };
        let gamma = if w_mitsuba.x < 0.0 { gamma } else { -gamma };
        gamma.sin()
    }

    #[test]
    fn r_lobe_peaks_at_the_mirror_direction() {
        // Strong absorption leaves only the R lobe; tilt 0 puts its longitudinal peak at -theta_o.
        let m = HairModel::new(&params(0.2, 0.15, 0.0, Vec3::splat(1.0e4)));
        let t = Vec3::X;
        for &(theta_o, phi_o) in &[(0.0f32, 0.3f32), (0.5, -2.0), (-0.8, 2.9)] {
            let wo = dir(theta_o, phi_o);
            let d = -wo;
            let e = d.cross(t).normalize();
            let wo_perp = Vec3::new(0.0, wo.y, wo.z).normalize();
            for &h in &[-0.8f32, -0.3, 0.0, 0.45, 0.9] {
                // The outward normal at offset h on the side facing the camera.
                let n = h * e + (1.0 - h * h).sqrt() * wo_perp;
                assert!((offset_h(d, t, n) - h).abs() < 1e-5);
                // Mitsuba's own formula, in its frame (x, y, z)_mitsuba = (z, x, y)_ours with y_ours = n.
                let (fx, fy, fz) = hair_frame(t, n);
                let w_local = Vec3::new(wo.dot(fx), wo.dot(fy), wo.dot(fz));
                assert!((mitsuba_h(Vec3::new(w_local.z, w_local.x, w_local.y)) - h).abs() < 1e-5);
                assert!((-w_local.z / (w_local.y.powi(2) + w_local.z.powi(2)).sqrt() - h).abs() < 1e-5);

                let mirror = 2.0 * wo.dot(n) * n - wo;
                let phi_mirror = mirror.y.atan2(mirror.z);
                assert!((wrap_pi(phi_mirror - phi_o) + 2.0 * h.asin()).abs() < 1e-4, "h {h}");
                // Scan the azimuth at theta_i = -theta_o for the maximum of eval.
                let bsdf = HairBsdf::new(&m, h).with_wo(wo);
                let (mut best, mut best_phi) = (0.0, 0.0);
                for k in 0..20_000 {
                    let phi = TAU * k as f32 / 20_000.0;
                    let f = bsdf.eval(dir(-theta_o, phi)).x;
                    if f > best {
                        (best, best_phi) = (f, phi);
                    }
                }
                assert!(
                    wrap_pi(best_phi - phi_mirror).abs() < 2e-3,
                    "theta_o {theta_o} h {h}: {best_phi} vs {phi_mirror}"
                );
            }
        }
    }

    #[test]
    fn tilt_shifts_the_r_peak_towards_the_tip() {
        // Mitsuba tilts theta_o by -2 alpha for R, so the R peak moves from -theta_o to 2 alpha - theta_o.
        let alpha = 10.0f32;
        let m = HairModel::new(&params(0.15, 0.3, alpha, Vec3::splat(1.0e4)));
        let bsdf = HairBsdf::new(&m, 0.0);
        let theta_o = 0.3f32;
        let wo = dir(theta_o, 0.0);
        let b = bsdf.with_wo(wo);
        let (mut best, mut best_theta) = (0.0, 0.0);
        for k in 0..20_000 {
            let theta = -PI / 2.0 + PI * (k as f32 + 0.5) / 20_000.0;
            // The R lobe's azimuth is the mirror of wo: phi_o - 2 gamma_o = 0 at h = 0.
            let f = b.eval(dir(theta, 0.0)).x;
            if f > best {
                (best, best_theta) = (f, theta);
            }
        }
        let want = 2.0 * alpha.to_radians() - theta_o;
        assert!((best_theta - want).abs() < 0.02, "{best_theta} vs {want}");
    }

    #[test]
    fn extreme_inputs_give_no_nan() {
        let mut rng = Rng::new(6);
        let sigmas = [Vec3::ZERO, Vec3::splat(f32::INFINITY), Vec3::splat(f32::NAN), Vec3::new(-1.0, 1e30, 5.0)];
        let directions = [Vec3::X, -Vec3::X, Vec3::Y, Vec3::new(1.0, 1e-20, 0.0), Vec3::ZERO, Vec3::splat(f32::NAN)];
        let mut count = 0;
        for &beta in &[0.0f32, MIN_ROUGHNESS, 1.0, f32::NAN, -3.0, 7.0] {
            for &sigma in &sigmas {
                for &(tilt, ior) in &[(2.0f32, 1.55f32), (90.0, 1.0), (f32::NAN, f32::NAN), (-45.0, 0.0), (2.0, 1e6)] {
                    let p = HairParams::from_sigma_a(sigma, beta, beta, tilt, ior);
                    let m = HairModel::new(&p);
                    for &h in &[-1.0f32, 1.0, 0.0, f32::NAN, 2.0] {
                        let bsdf = HairBsdf::new(&m, h);
                        let random = [rng.sphere(), rng.sphere(), rng.sphere()];
                        for &wo in directions.iter().chain(random.iter()) {
                            for &wi in directions.iter().chain(random.iter()) {
                                let (f, pdf) = bsdf.eval_pdf(wo, wi);
                                assert!(f.is_finite() && f.min_element() >= 0.0, "{p:?} h {h} {wo:?} {wi:?}: {f:?}");
                                assert!(pdf.is_finite() && pdf >= 0.0);
                            }
                            for u in [[0.0; 4], [0.999_999_9; 4], [1.0; 4], [f32::NAN; 4], rng.u4()] {
                                if let Some(s) = bsdf.sample(wo, u) {
                                    assert!(s.wi.is_finite() && s.weight.is_finite() && s.pdf > 0.0, "{s:?}");
                                    count += 1;
                                }
                            }
                        }
                    }
                }
            }
        }
        assert!(count > 0);
    }

    /// h, wo, wi and a sample's four numbers.
    type BenchInput = (f32, Vec3, Vec3, [f32; 4]);

    /// `cargo test --release -- --ignored --nocapture bench` prints the cost of one call.
    #[test]
    #[ignore]
    fn bench() {
        use std::hint::black_box;
        use std::time::Instant;
        let m = HairModel::new(&HairParams::default());
        let mut rng = Rng::new(7);
        let n = 4096;
        let inputs: Vec<BenchInput> =
            (0..n).map(|_| (2.0 * rng.f32() - 1.0, rng.sphere(), rng.sphere(), rng.u4())).collect();
        let rounds = 500;
        let time = |name: &str, f: &dyn Fn(&BenchInput) -> f32| {
            let mut acc = 0.0;
            for x in &inputs {
                acc += f(x);
            }
            // The best of several rounds, as the build machine is shared.
            let mut ns = f64::INFINITY;
            for _ in 0..rounds {
                let start = Instant::now();
                for x in &inputs {
                    acc += f(black_box(x));
                }
                ns = ns.min(start.elapsed().as_nanos() as f64 / n as f64);
            }
            println!("{name}: {ns:.1} ns/call ({acc})");
        };
        time("eval", &|&(h, wo, wi, _)| HairBsdf::new(&m, h).eval(wo, wi).x);
        time("eval_pdf", &|&(h, wo, wi, _)| HairBsdf::new(&m, h).eval_pdf(wo, wi).1);
        time("sample", &|&(h, wo, _, u)| HairBsdf::new(&m, h).sample(wo, u).map_or(0.0, |s| s.pdf));
        let prepared = HairBsdf::new(&m, 0.3).with_wo(Vec3::new(0.3, 0.5, 0.812));
        time("eval, wo prepared", &|&(_, _, wi, _)| prepared.eval(wi).x);
        time("with_wo", &|&(h, wo, _, _)| HairBsdf::new(&m, h).with_wo(wo).ap_pdf[1]);
    }
}
