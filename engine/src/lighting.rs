//! Phong materials and point lights, as CS488 A4 defines them.

use glam::{DVec3, Vec3};

/// A Phong material: diffuse and specular colours and the specular exponent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Material {
    pub kd: Vec3,
    pub ks: Vec3,
    pub shininess: f32,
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
