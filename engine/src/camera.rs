//! The A4 pinhole camera.

use glam::{DMat4, DVec3, Vec3};

/// `eye` is a point, `view` a direction (need not be unit length), `up` need not be
/// perpendicular to `view`; `fov_y_degrees` is the vertical field of view. Right-handed,
/// y up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub eye: DVec3,
    pub view: DVec3,
    pub up: DVec3,
    pub fov_y_degrees: f64,
}

/// Orthonormal camera frame: `forward` along the view, `right` and `up` spanning the image.
#[derive(Clone, Copy, Debug)]
pub struct CameraFrame {
    pub forward: DVec3,
    pub right: DVec3,
    pub up: DVec3,
}

impl Camera {
    /// Checks the values a script supplied.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.eye.is_finite() && self.view.is_finite() && self.up.is_finite() && self.fov_y_degrees.is_finite()) {
            return Err("camera values must be finite numbers".into());
        }
        if self.view.length_squared() == 0.0 {
            return Err("the view direction is the zero vector".into());
        }
        if self.view.cross(self.up).length_squared() <= 1e-24 * self.view.length_squared() * self.up.length_squared() {
            return Err("the up vector is zero or parallel to the view direction".into());
        }
        if !(self.fov_y_degrees > 0.0 && self.fov_y_degrees < 180.0) {
            return Err(format!("the field of view must be between 0 and 180 degrees, got {}", self.fov_y_degrees));
        }
        Ok(())
    }

    pub fn frame(&self) -> CameraFrame {
        let forward = self.view.normalize();
        let right = forward.cross(self.up).normalize();
        let up = right.cross(forward);
        CameraFrame { forward, right, up }
    }

    /// A generator of primary ray directions for a `width` × `height` image.
    pub fn rays(&self, width: u32, height: u32) -> RayGenerator {
        let f = self.frame();
        let half_h = (self.fov_y_degrees.to_radians() * 0.5).tan();
        let half_w = half_h * width as f64 / height as f64;
        RayGenerator {
            origin: self.eye.as_vec3(),
            forward: f.forward.as_vec3(),
            dx: (f.right * (2.0 * half_w / width as f64)).as_vec3(),
            dy: (f.up * (-2.0 * half_h / height as f64)).as_vec3(),
            top_left: (f.forward - f.right * half_w + f.up * half_h).as_vec3(),
        }
    }

    /// World-to-camera matrix (OpenGL convention: the camera looks down −z).
    pub fn view_matrix(&self) -> DMat4 {
        let f = self.frame();
        let (r, u, b) = (f.right, f.up, -f.forward);
        DMat4::from_cols(
            glam::DVec4::new(r.x, u.x, b.x, 0.0),
            glam::DVec4::new(r.y, u.y, b.y, 0.0),
            glam::DVec4::new(r.z, u.z, b.z, 0.0),
            glam::DVec4::new(-r.dot(self.eye), -u.dot(self.eye), -b.dot(self.eye), 1.0),
        )
    }

    /// OpenGL projection for an image of the given aspect.
    pub fn projection_matrix(&self, aspect: f64, near: f64, far: f64) -> DMat4 {
        let f = 1.0 / (self.fov_y_degrees.to_radians() * 0.5).tan();
        let nf = 1.0 / (near - far);
        DMat4::from_cols(
            glam::DVec4::new(f / aspect, 0.0, 0.0, 0.0),
            glam::DVec4::new(0.0, f, 0.0, 0.0),
            glam::DVec4::new(0.0, 0.0, (far + near) * nf, -1.0),
            glam::DVec4::new(0.0, 0.0, 2.0 * far * near * nf, 0.0),
        )
    }
}

/// Primary rays through image positions; `(x, y)` in pixels from the top-left corner, so
/// the centre of pixel (i, j) is (i + 0.5, j + 0.5).
#[derive(Clone, Copy, Debug)]
pub struct RayGenerator {
    pub origin: Vec3,
    pub forward: Vec3,
    top_left: Vec3,
    dx: Vec3,
    dy: Vec3,
}

impl RayGenerator {
    /// Direction (not unit length) through the image position `(x, y)`.
    #[inline]
    pub fn direction(&self, x: f32, y: f32) -> Vec3 {
        self.top_left + self.dx * x + self.dy * y
    }
}
