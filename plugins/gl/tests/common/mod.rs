//! Shared helpers for the GL tests. They run on a real EGL device (llvmpipe in CI): no
//! mocks, and no skipping: without a device every test fails with the context's message.
#![allow(dead_code)]

use grsh_engine::glam::{DVec3, Vec3};
use grsh_engine::{Camera, Image};
use grsh_gl::GlContext;

/// A headless context, or a panic with the crate's install hint.
pub fn context() -> GlContext {
    GlContext::headless().unwrap_or_else(|e| panic!("{e}"))
}

/// The camera at the origin looking down −z.
pub fn camera(fov: f64) -> Camera {
    Camera { eye: DVec3::ZERO, view: DVec3::new(0.0, 0.0, -1.0), up: DVec3::Y, fov_y_degrees: fov }
}

/// Distance along the unit ray from `origin` in direction `d` (any length) to the sphere.
pub fn hit_sphere(origin: Vec3, d: Vec3, centre: Vec3, radius: f32) -> Option<f32> {
    let d = d.normalize();
    let oc = origin - centre;
    let b = oc.dot(d);
    let c = oc.length_squared() - radius * radius;
    let disc = b * b - c;
    if disc < 0.0 {
        return None;
    }
    let t = -b - disc.sqrt();
    (t > 0.0).then_some(t)
}

/// An analytically ray-cast sphere over a dark background: colour varies with the normal,
/// depth is the engine's (distance along the unit primary ray), `INFINITY` off the sphere.
pub fn sphere_image(camera: &Camera, w: u32, h: u32, centre: Vec3, radius: f32) -> Image {
    let mut img = Image::try_new(w, h).unwrap();
    let rays = camera.rays(w, h);
    let eye = camera.eye.as_vec3();
    for y in 0..h {
        for x in 0..w {
            let i = img.index(x, y);
            let d = rays.direction(x as f32 + 0.5, y as f32 + 0.5);
            match hit_sphere(eye, d, centre, radius) {
                Some(t) => {
                    let n = (eye + d.normalize() * t - centre) / radius;
                    img.colour[i] = Vec3::new(0.3, 0.5, 0.7) * (0.4 + 0.6 * n.z.max(0.0));
                    img.depth[i] = t;
                }
                None => img.colour[i] = Vec3::new(0.05, 0.1, 0.15),
            }
        }
    }
    img
}

/// The 8-bit value a linear channel is stored as.
pub fn byte(v: f32) -> u8 {
    grsh_engine::image::to_u8(v)
}

/// An image's colour as bytes (exact: read-back colours are `byte / 255`).
pub fn bytes(img: &Image) -> Vec<[u8; 3]> {
    img.colour.iter().map(|c| [byte(c.x), byte(c.y), byte(c.z)]).collect()
}

/// One colour as bytes.
pub fn bytes_of(c: Vec3) -> [u8; 3] {
    [byte(c.x), byte(c.y), byte(c.z)]
}
