//! The interactive `fibre` model (`grsh_engine::fibre`, a real-time fit) against the
//! physically based Chiang BSDF it fits (this crate's, which matches Mitsuba 3's `hair`
//! to 1e-6), both for one unshadowed fibre seen whole: the exact BSDF averaged over the
//! offset `h` across the fibre, which is what a pixel covering the fibre sees, against the
//! fit's single scattering. The geometry is the `swatch` reference's (a lock hanging
//! along −y, its light up-front-left, the eye straight on): the fit's error here is the
//! interactive swatch's (`tests/pbr_reference.rs`).

use grsh_engine::fibre::{attenuations, longitudinal_width, radiance, FibreParams};
use grsh_engine::glam::Vec3;
use grsh_engine::HairMaterial;
use grsh_path::hair_bsdf::{HairBsdf, HairModel, HairParams};

/// The fit's single scattering over the exact BSDF's, per channel, at points of the
/// swatch's lock from its top (`y` = 0.8) to its tips (−0.8).
fn fit_over_exact() -> Vec<(f32, f32, Vec3)> {
    let model = HairModel::new(&HairParams::default());
    let p = FibreParams::new(Some(&HairMaterial::default()), Vec3::ONE);
    let light = Vec3::new(-2.0, 2.0, 3.0);
    let eye = Vec3::new(0.0, 0.0, 4.5);
    // Root to tip.
    let t = Vec3::NEG_Y;
    let mut out = Vec::new();
    for y in [0.8f32, 0.4, 0.0, -0.4, -0.8] {
        for x in [-0.4f32, 0.0, 0.4] {
            let at = Vec3::new(x, y, 0.0);
            let (l, v) = ((light - at).normalize(), (eye - at).normalize());
            // The path tracer's `fibre` frame runs from tip to root (its tilt puts R
            // towards the root, as this model's does); the BSDF depends on the azimuths'
            // difference only, so the roll of the frame about it is free.
            let (ax, ay) = (-t, Vec3::Z);
            let az = ax.cross(ay);
            let local = |w: Vec3| Vec3::new(w.dot(ax), w.dot(ay), w.dot(az));
            let n = 2000;
            let exact = (0..n)
                .map(|k| HairBsdf::new(&model, -1.0 + (k as f32 + 0.5) * 2.0 / n as f32).eval(local(v), local(l)))
                .sum::<Vec3>()
                / n as f32;
            // The fit at full transmittance less its multiple scattering there: [F8]'s
            // backscattering, with T_f = T^(1 − a_f) = 1 and d_b = 0.7 (the
            // forward-scattered part, d_f (T_f − T), is 0 at T = 1).
            let (sin_i, sin_o) = (t.dot(l), t.dot(v));
            let theta_h = 0.5 * (sin_i.asin() + sin_o.asin());
            let cos_d = (0.5 * (sin_o.asin() - sin_i.asin())).cos();
            let s = longitudinal_width(p.roughness);
            let spread = std::f32::consts::SQRT_2 * s;
            let g = (-(2.0 * theta_h).powi(2) / (2.0 * spread * spread)).exp()
                / (spread * (2.0 * std::f32::consts::PI).sqrt());
            let (_, _, big_a_b) = attenuations(&p);
            let multiple = 0.7 * big_a_b * g / (std::f32::consts::PI * cos_d.max(0.2)) * (1.0 - sin_i * sin_i).sqrt();
            let single = radiance(&p, t, v, l, Vec3::ONE, 1.0) - multiple;
            println!(
                "y {y:5.1} x {x:5.1}: theta_i {:6.1}, theta_o {:6.1}: exact {:.5?}, fit {:.5?}, fit/exact {:.3?}",
                sin_i.asin().to_degrees(),
                sin_o.asin().to_degrees(),
                exact.to_array(),
                single.to_array(),
                (single / exact).to_array()
            );
            out.push((x, y, single / exact));
        }
    }
    out
}

/// Measured 0.99 to 1.03 of the exact BSDF. With Gaussian lobes in θ_i + θ_o and
/// Marschner's `cos θ_i / cos² θ_d` instead of d'Eon's lobes ([F2], [F5]) it was 0.96–0.99
/// at the lock's top and 0.60–0.66 at its tips (θ_i beyond 35 degrees): the interactive
/// swatch came out darker towards the tips.
#[test]
fn the_fibre_fit_is_within_five_percent_of_chiangs_bsdf_across_the_swatch() {
    for (x, y, r) in fit_over_exact() {
        assert!(r.min_element() > 0.95 && r.max_element() < 1.05, "at ({x}, {y}) the fit over the exact BSDF is {r}");
    }
}
