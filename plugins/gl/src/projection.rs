//! The projection every pass draws with, and the conversions between GL window depth and
//! the engine's depth.
//!
//! x and y are exactly the engine camera's: [`Camera::projection_matrix`]'s first two rows,
//! so the centre of pixel (i, j) is where [`Camera::rays`] aims for (i + 0.5, j + 0.5).
//! Depth is *reversed and infinite*: `glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE)` with
//! clip `z = near·w_eye` and clip `w = −z_eye`, so window depth is `near / (−z_eye)`: `1`
//! on the near plane, falling to `0` at infinity, compared with `GL_GREATER`. With a
//! 32-bit float depth buffer that keeps about seven significant digits of depth at every
//! distance (a classic `[−1, 1]` projection loses most of them far away), there is no far
//! plane to clip hair, and the cleared depth `0` is exactly the engine's `INFINITY`.
//!
//! The engine's depth is the distance `t` along the primary ray's *unit* direction. The
//! ray generator's direction `d` through a pixel centre has a forward component of 1, so
//! `−z_eye = t / |d|` and window depth is `near·|d| / t`.

use glam::{DMat4, DVec4, Mat4, Vec3};
use grsh_engine::camera::RayGenerator;
use grsh_engine::{glam, Camera};
use rayon::prelude::*;

/// The default near plane distance; geometry closer to the eye than this is clipped. The
/// reversed float depth makes precision independent of it, so it can be small.
pub const DEFAULT_NEAR: f32 = 1e-3;

/// A camera's projection for one image size.
#[derive(Clone, Copy, Debug)]
pub struct Projection {
    pub camera: Camera,
    pub width: u32,
    pub height: u32,
    pub near: f32,
    rays: RayGenerator,
}

impl Projection {
    pub fn new(camera: &Camera, width: u32, height: u32, near: f32) -> Projection {
        Projection { camera: *camera, width, height, near, rays: camera.rays(width, height) }
    }

    /// Clip from eye: the camera's x and y rows, reversed infinite depth.
    pub fn clip_from_eye(&self) -> DMat4 {
        let aspect = self.width as f64 / self.height as f64;
        let p = self.camera.projection_matrix(aspect, 1.0, 2.0);
        DMat4::from_cols(
            DVec4::new(p.x_axis.x, 0.0, 0.0, 0.0),
            DVec4::new(0.0, p.y_axis.y, 0.0, 0.0),
            DVec4::new(0.0, 0.0, 0.0, -1.0),
            DVec4::new(0.0, 0.0, self.near as f64, 0.0),
        )
    }

    /// The image size in pixels.
    /// Where the eye is, in world space.
    pub fn eye(&self) -> Vec3 {
        self.camera.eye.as_vec3()
    }

    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Pixels a length of one world unit spans at eye depth 1 (divided by the depth, the
    /// projected size of a strand's diameter).
    pub fn pixels_per_unit(&self) -> f32 {
        (self.clip_from_eye().y_axis.y * 0.5 * self.height as f64) as f32
    }

    /// Clip from world, computed in `f64`.
    pub fn clip_from_world_f64(&self) -> DMat4 {
        self.clip_from_eye() * self.camera.view_matrix()
    }

    /// Clip from world, as the shaders take it.
    pub fn clip_from_world(&self) -> Mat4 {
        self.clip_from_world_f64().as_mat4()
    }

    /// The inverse of clip-from-world *without the eye's translation*: clip coordinates
    /// `(x_ndc, y_ndc, 1, 1)` map to a point on the near plane relative to the eye, i.e. the
    /// ray direction of that pixel (no large eye coordinates cancelling in `f32`).
    pub fn world_direction_from_clip(&self) -> Mat4 {
        let mut view = self.camera.view_matrix();
        view.w_axis = DVec4::new(0.0, 0.0, 0.0, 1.0);
        (self.clip_from_eye() * view).inverse().as_mat4()
    }

    /// Length of the (forward-component-1) ray direction through the centre of pixel
    /// `(x, y)`, row 0 the top.
    #[inline]
    pub fn ray_length(&self, x: u32, y: u32) -> f32 {
        self.rays.direction(x as f32 + 0.5, y as f32 + 0.5).length()
    }

    /// The ray generator this projection matches.
    pub fn rays(&self) -> &RayGenerator {
        &self.rays
    }

    /// Window depth of the engine depth `t` at pixel `(x, y)`: `0` for `INFINITY` (or
    /// anything not positive and finite), clamped to 1 in front of the near plane.
    #[inline]
    pub fn window_depth(&self, t: f32, x: u32, y: u32) -> f32 {
        if t.is_finite() && t > 0.0 {
            (self.near * self.ray_length(x, y) / t).min(1.0)
        } else {
            0.0
        }
    }

    /// Engine depth of window depth `w` at pixel `(x, y)`: `INFINITY` for the cleared `0`.
    #[inline]
    pub fn engine_depth(&self, w: f32, x: u32, y: u32) -> f32 {
        if w > 0.0 {
            self.near * self.ray_length(x, y) / w
        } else {
            f32::INFINITY
        }
    }

    /// [`Projection::engine_depth`] for a whole image (row 0 the top), in parallel.
    pub fn engine_depths(&self, window: &[f32], out: &mut [f32]) {
        let w = self.width as usize;
        out.par_chunks_mut(w).zip(window.par_chunks(w)).enumerate().for_each(|(y, (o, win))| {
            for (x, (o, &d)) in o.iter_mut().zip(win).enumerate() {
                *o = self.engine_depth(d, x as u32, y as u32);
            }
        });
    }

    /// [`Projection::window_depth`] for a whole image (row 0 the top), in parallel.
    pub fn window_depths(&self, engine: &[f32], out: &mut [f32]) {
        let w = self.width as usize;
        out.par_chunks_mut(w).zip(engine.par_chunks(w)).enumerate().for_each(|(y, (o, e))| {
            for (x, (o, &t)) in o.iter_mut().zip(e).enumerate() {
                *o = self.window_depth(t, x as u32, y as u32);
            }
        });
    }

    /// Distance of a world point in front of the eye along the view direction (`−z_eye`).
    #[inline]
    pub fn view_depth(&self, forward: Vec3, eye: Vec3, p: Vec3) -> f32 {
        (p - eye).dot(forward)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    fn camera() -> Camera {
        Camera {
            eye: DVec3::new(1.0, 2.0, 10.0),
            view: DVec3::new(-0.1, -0.2, -1.0),
            up: DVec3::Y,
            fov_y_degrees: 40.0,
        }
    }

    #[test]
    fn pixel_centres_project_where_the_rays_aim() {
        let (w, h) = (64, 48);
        let p = Projection::new(&camera(), w, h, 0.01);
        let m = p.clip_from_world_f64();
        let rays = camera().rays(w, h);
        for (x, y, t) in [(0.5f32, 0.5f32, 3.0f32), (63.5, 47.5, 100.0), (20.5, 30.5, 7.0)] {
            let d = rays.direction(x, y);
            let world = camera().eye + (d.as_dvec3().normalize() * t as f64);
            let c = m * world.extend(1.0);
            let (nx, ny, nz) = (c.x / c.w, c.y / c.w, c.z / c.w);
            let px = (nx + 1.0) * 0.5 * w as f64;
            let py = (1.0 - ny) * 0.5 * h as f64;
            assert!((px - x as f64).abs() < 1e-3 && (py - y as f64).abs() < 1e-3, "{px} {py} vs {x} {y}");
            let (ix, iy) = (x as u32, y as u32);
            let expect = p.window_depth(t, ix, iy) as f64;
            assert!((nz - expect).abs() < 1e-6 * expect, "{nz} vs {expect}");
            let back = p.engine_depth(nz as f32, ix, iy);
            assert!((back - t).abs() < 1e-5 * t, "{back} vs {t}");
        }
        assert_eq!(p.engine_depth(0.0, 3, 3), f32::INFINITY);
        assert_eq!(p.window_depth(f32::INFINITY, 3, 3), 0.0);
    }

    #[test]
    fn the_direction_matrix_gives_each_pixels_ray() {
        let (w, h) = (32, 20);
        let p = Projection::new(&camera(), w, h, 0.01);
        let inv = p.world_direction_from_clip();
        let rays = camera().rays(w, h);
        let (x, y) = (5.5f32, 13.5f32);
        let ndc = grsh_engine::glam::Vec4::new(x / w as f32 * 2.0 - 1.0, 1.0 - y / h as f32 * 2.0, 1.0, 1.0);
        let q = inv * ndc;
        let dir = (q.truncate() / q.w).normalize();
        let expect = rays.direction(x, y).normalize();
        assert!((dir - expect).length() < 1e-5, "{dir} vs {expect}");
    }
}
