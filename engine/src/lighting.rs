//! Phong materials and point lights, as CS488 A4 defines them.

use glam::{DVec3, Vec3};

/// A Phong material: diffuse and specular colours and the specular exponent, and for
/// hair, optionally the fibre's physical description.
///
/// The A4 ray tracer and the GL passes read `kd`, `ks` and `shininess`; the path tracer
/// reads `kd` as a Lambertian albedo and `ks`/`shininess` as a normalised glossy lobe, and
/// `hair` for the fibres it is set on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    pub kd: Vec3,
    pub ks: Vec3,
    pub shininess: f32,
    /// Set by `gr.hair_material`: what a fibre is made of.
    pub hair: Option<HairMaterial>,
}

impl Material {
    /// A Phong material with no hair description.
    pub const fn phong(kd: Vec3, ks: Vec3, shininess: f32) -> Material {
        Material { kd, ks, shininess, hair: None }
    }
}

/// How a hair fibre's pigment is given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Pigment {
    /// Melanin concentrations (Mitsuba 3's and pbrt-v4's parameters).
    Melanin { eumelanin: f32, pheomelanin: f32 },
    /// A colour the fibre should look, inverted to absorption (Chiang et al. 2016).
    Colour(Vec3),
    /// The strand's own colour (from `gr.hair` or the file), inverted per strand.
    StrandColour,
}

/// A fibre for physically based hair (Chiang et al. 2016; Mitsuba 3's `hair` BSDF):
/// pigment, longitudinal and azimuthal roughness, cuticle tilt and index of refraction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HairMaterial {
    pub pigment: Pigment,
    /// Longitudinal roughness β_m in [0, 1].
    pub roughness: f32,
    /// Azimuthal roughness β_n in [0, 1].
    pub azimuthal_roughness: f32,
    /// Cuticle scale tilt α in degrees.
    pub tilt: f32,
    /// Index of refraction of the fibre.
    pub ior: f32,
}

impl Default for HairMaterial {
    /// Mitsuba 3's defaults: a brown fibre.
    fn default() -> Self {
        HairMaterial {
            pigment: Pigment::Melanin { eumelanin: 1.3, pheomelanin: 0.2 },
            roughness: 0.3,
            azimuthal_roughness: 0.3,
            tilt: 2.0,
            ior: 1.55,
        }
    }
}

impl HairMaterial {
    /// The absorption coefficient per unit of fibre radius for melanin concentrations
    /// (d'Eon et al. 2011, as Mitsuba 3 and pbrt-v4 use them).
    pub fn melanin_sigma_a(eumelanin: f32, pheomelanin: f32) -> Vec3 {
        eumelanin * Vec3::new(0.419, 0.697, 1.37) + pheomelanin * Vec3::new(0.187, 0.4, 1.05)
    }

    /// The absorption per unit fibre radius that makes a mass of hair roughly the colour
    /// `rgb` under azimuthal roughness `b` (Chiang et al. 2016's fit, pbrt's
    /// `HairBxDF::SigmaAFromReflectance`): `σa = (ln c / (5.969 − 0.215 b + 2.532 b² −
    /// 10.73 b³ + 5.574 b⁴ + 0.245 b⁵))²`. Channels are clamped to [1e-4, 1] so black stays
    /// finite (a value that is not finite counts as white); the caller clamps `b`.
    pub fn colour_sigma_a(rgb: Vec3, b: f32) -> Vec3 {
        let denominator = 5.969 + b * (-0.215 + b * (2.532 + b * (-10.73 + b * (5.574 + b * 0.245))));
        let channel = |c: f32| {
            let c = if c.is_finite() { c.clamp(1.0e-4, 1.0) } else { 1.0 };
            let root = c.ln() / denominator;
            root * root
        };
        Vec3::new(channel(rgb.x), channel(rgb.y), channel(rgb.z))
    }

    /// This fibre's absorption per unit radius, for a strand of colour `strand`: the
    /// one function the path tracer and the interactive `fibre` shader both use.
    /// Negative or NaN concentrations count as 0.
    pub fn sigma_a(&self, strand: Vec3) -> Vec3 {
        let b = if self.azimuthal_roughness.is_finite() { self.azimuthal_roughness.clamp(0.01, 1.0) } else { 0.3 };
        match self.pigment {
            Pigment::Melanin { eumelanin, pheomelanin } => {
                HairMaterial::melanin_sigma_a(eumelanin.max(0.0), pheomelanin.max(0.0))
            }
            Pigment::Colour(c) => HairMaterial::colour_sigma_a(c, b),
            Pigment::StrandColour => HairMaterial::colour_sigma_a(strand, b),
        }
    }

    /// A colour that roughly shows this fibre in models with no absorption (the seed's
    /// shader, the GL passes): the single-scattering albedo of a straight pass through
    /// the fibre, `exp(−2σ_a)`.
    pub fn display_colour(&self, strand: Vec3) -> Vec3 {
        match self.pigment {
            Pigment::Melanin { eumelanin, pheomelanin } => {
                let s = HairMaterial::melanin_sigma_a(eumelanin, pheomelanin);
                Vec3::new((-2.0 * s.x).exp(), (-2.0 * s.y).exp(), (-2.0 * s.z).exp())
            }
            Pigment::Colour(c) => c,
            Pigment::StrandColour => strand,
        }
    }
}

/// A point light with attenuation `1 / (c0 + c1·d + c2·d²)` over the surface-to-light
/// distance `d`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointLight {
    pub position: DVec3,
    pub colour: Vec3,
    pub falloff: [f32; 3],
}

impl PointLight {
    /// The attenuation factor at distance `d`. A falloff that would divide by zero or go
    /// negative is clamped, so a script cannot produce infinite light.
    pub fn attenuation(&self, d: f32) -> f32 {
        let [c0, c1, c2] = self.falloff;
        let denom = c0 + c1 * d + c2 * d * d;
        if denom > 1e-12 {
            1.0 / denom
        } else {
            0.0
        }
    }
}

/// The background every renderer shows where a ray hits nothing: a vertical sky gradient
/// over the world-space elevation of the ray, so it is not constant (the course asks for
/// that) and stays put when the camera turns. `dir.y ≥ 0`: horizon (0.78, 0.84, 0.92) to
/// zenith (0.16, 0.27, 0.52) by `sqrt(y)`; below: horizon to ground (0.32, 0.30, 0.30) by
/// `sqrt(−y)`. (The GL preview's sky shader evaluates the same formula.)
#[inline]
pub fn sky(direction: Vec3) -> Vec3 {
    let horizon = Vec3::new(0.78, 0.84, 0.92);
    let zenith = Vec3::new(0.16, 0.27, 0.52);
    let ground = Vec3::new(0.32, 0.30, 0.30);
    let y = direction.normalize_or_zero().y;
    if y >= 0.0 {
        horizon.lerp(zenith, y.sqrt())
    } else {
        horizon.lerp(ground, (-y).sqrt().min(1.0))
    }
}

/// The hair lighting model's two coefficients at a strand point (the seed's
/// `HairLightModel`, after LeBlanc et al. 1991): a fibre has no normal, so the brightest
/// of the planes containing the tangent is taken.
///
/// With θ the angle between the direction to the light and the tangent, and φ the angle
/// between the direction to the eye and the tangent, the diffuse coefficient is `sin θ`
/// and the specular base is `cos(π − φ − θ)`, clamped at 0 (raise it to the material's
/// exponent). All three vectors must be unit length; the tangent's sign does not matter
/// for the diffuse term and flips both angles for the specular one, which leaves
/// `cos(π − φ − θ)` unchanged.
#[inline]
pub fn hair_coefficients(tangent: Vec3, to_light: Vec3, to_eye: Vec3) -> (f32, f32) {
    let cos_t = tangent.dot(to_light).clamp(-1.0, 1.0);
    let cos_p = tangent.dot(to_eye).clamp(-1.0, 1.0);
    let sin_t = (1.0 - cos_t * cos_t).max(0.0).sqrt();
    let sin_p = (1.0 - cos_p * cos_p).max(0.0).sqrt();
    // cos(π − φ − θ) = −cos(φ + θ) = sin φ sin θ − cos φ cos θ.
    let spec = (sin_p * sin_t - cos_p * cos_t).max(0.0);
    (sin_t, spec)
}

/// The full hair colour at a strand point: `ambient·colour` plus, for each light that
/// reaches the point (`visible[i]`, with the light's attenuation already in
/// `light_colours[i]`), `colour·sin θ + specular·cosⁿ(π − φ − θ)`. A point in shadow
/// from every light gets the ambient term only.
pub fn hair_colour(
    colour: Vec3,
    specular: Vec3,
    exponent: f32,
    ambient: Vec3,
    tangent: Vec3,
    to_eye: Vec3,
    lights: impl IntoIterator<Item = (Vec3, Vec3)>,
) -> Vec3 {
    let mut c = ambient * colour;
    for (to_light, light_colour) in lights {
        let (diffuse, spec) = hair_coefficients(tangent, to_light, to_eye);
        c += light_colour * (colour * diffuse + specular * spec.powf(exponent));
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hair_coefficients_follow_the_formula() {
        let t = Vec3::X;
        // Light perpendicular to the fibre: full diffuse.
        let (d, _) = hair_coefficients(t, Vec3::Y, Vec3::Y);
        assert!((d - 1.0).abs() < 1e-6);
        // Light along the fibre: no diffuse.
        assert!(hair_coefficients(t, Vec3::X, Vec3::Y).0.abs() < 1e-6);
        // Mirror configuration: θ + φ = π gives the peak highlight.
        let l = Vec3::new(0.5f32.sqrt(), 0.5f32.sqrt(), 0.0);
        let e = Vec3::new(-(0.5f32.sqrt()), 0.5f32.sqrt(), 0.0);
        let (_, s) = hair_coefficients(t, l, e);
        assert!((s - 1.0).abs() < 1e-6, "{s}");
        // Against the formula at arbitrary angles.
        for (a, b) in [(0.3f32, 2.0f32), (1.0, 1.2), (2.5, 0.4)] {
            let l = Vec3::new(a.cos(), a.sin(), 0.0);
            let e = Vec3::new(b.cos(), 0.0, b.sin());
            let (d, s) = hair_coefficients(t, l, e);
            assert!((d - a.sin()).abs() < 1e-5);
            assert!((s - (std::f32::consts::PI - a - b).cos().max(0.0)).abs() < 1e-5);
        }
    }
}
