//! Which hair the ray-traced background hides: a coarse, conservative picture of the
//! background's depth that both the pipeline (to skip lighting hair no one will see) and
//! a compositor (to skip drawing it) test strand segments against.
//!
//! For each block of [`BLOCK`]² pixels it keeps the farthest view depth of the surfaces
//! in it (infinite where a pixel has none). A segment is hidden when, over every block
//! within a margin of its screen footprint, that farthest depth is nearer than the
//! segment's nearest end: a depth-tested fragment of the segment interpolates its ends'
//! depths, so none of them can pass. In the face demo about half the hair lies behind the
//! head; llvmpipe costs a segment its pixel blocks whether or not a fragment survives, and
//! the pipeline a shadow lookup and a shadow ray per point.

use glam::Vec3;
use rayon::prelude::*;

use crate::camera::Camera;
use crate::image::Image;

/// Pixels on a side of the blocks [`DepthBlocks`] keeps one depth for.
pub const BLOCK: usize = 8;

/// A point of a strand on the screen: image pixel coordinates (row 0 the top), the view
/// depth (along the camera's forward axis), and pixels per world unit at that depth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScreenPoint {
    pub x: f32,
    pub y: f32,
    pub z: f32,
    pub pixels_per_unit: f32,
}

/// The background's farthest depth per block of pixels, with the camera that made it.
#[derive(Clone, Debug)]
pub struct DepthBlocks {
    cols: usize,
    rows: usize,
    width: f32,
    height: f32,
    farthest: Vec<f32>,
    eye: Vec3,
    right: Vec3,
    up: Vec3,
    forward: Vec3,
    half_w: f32,
    half_h: f32,
}

impl DepthBlocks {
    /// From an image's depth (the distance along each pixel's unit primary ray for
    /// `camera`, `INFINITY` where nothing was hit).
    pub fn new(camera: &Camera, image: &Image) -> DepthBlocks {
        let (w, h) = (image.width as usize, image.height as usize);
        let f = camera.frame();
        let rays = camera.rays(image.width, image.height);
        let forward = f.forward.as_vec3();
        let half_h = (camera.fov_y_degrees.to_radians() * 0.5).tan() as f32;
        let half_w = half_h * w as f32 / h.max(1) as f32;
        let cols = w.div_ceil(BLOCK);
        let rows = h.div_ceil(BLOCK);
        let mut farthest = vec![f32::NEG_INFINITY; cols * rows];
        // A row of blocks per task: the pipeline and the compositor each make these once a
        // frame, and on one thread they were 3–4 ms of the face demo's frame apiece.
        farthest.par_chunks_mut(cols.max(1)).enumerate().for_each(|(block_y, block_row)| {
            for y in block_y * BLOCK..((block_y + 1) * BLOCK).min(h) {
                for x in 0..w {
                    let t = image.depth[y * w + x];
                    let d = rays.direction(x as f32 + 0.5, y as f32 + 0.5).normalize_or_zero();
                    // No surface (or no number) hides nothing: the block keeps nothing.
                    let z = if t.is_finite() { t * d.dot(forward) } else { f32::INFINITY };
                    let b = &mut block_row[x / BLOCK];
                    *b = if z.is_nan() { f32::INFINITY } else { b.max(z) };
                }
            }
        });
        DepthBlocks {
            cols,
            rows,
            width: w as f32,
            height: h as f32,
            farthest,
            eye: camera.eye.as_vec3(),
            right: f.right.as_vec3(),
            up: f.up.as_vec3(),
            forward,
            half_w,
            half_h,
        }
    }

    /// Where world point `p` lands on the screen; `None` behind (or at) the eye.
    #[inline]
    pub fn project(&self, p: Vec3) -> Option<ScreenPoint> {
        let v = p - self.eye;
        let z = v.dot(self.forward);
        // NaN is not in front either.
        if z.is_nan() || z <= 1e-6 {
            return None;
        }
        let (r, u) = (v.dot(self.right) / z, v.dot(self.up) / z);
        Some(ScreenPoint {
            x: (r + self.half_w) * (0.5 * self.width / self.half_w),
            y: (self.half_h - u) * (0.5 * self.height / self.half_h),
            z,
            pixels_per_unit: 0.5 * self.height / (self.half_h * z),
        })
    }

    /// Whether everything drawn within `margin` pixels of the box spanned by `a` and `b`,
    /// at view depths from `nearest` on, lies behind the background, with `slack` (a
    /// fraction of the depth) left to rounding on the drawing side. Anything reaching out
    /// of the image, or not a number, is not hidden.
    #[inline]
    pub fn hides(&self, a: (f32, f32), b: (f32, f32), margin: f32, nearest: f32, slack: f32) -> bool {
        let lo_x = a.0.min(b.0) - margin;
        let hi_x = a.0.max(b.0) + margin;
        let lo_y = a.1.min(b.1) - margin;
        let hi_y = a.1.max(b.1) + margin;
        if !(lo_x >= 0.0 && lo_y >= 0.0 && hi_x < self.width && hi_y < self.height && nearest.is_finite()) {
            return false;
        }
        let limit = nearest / (1.0 + slack);
        let (c0, c1) = ((lo_x as usize) / BLOCK, ((hi_x as usize) / BLOCK).min(self.cols - 1));
        let (r0, r1) = ((lo_y as usize) / BLOCK, ((hi_y as usize) / BLOCK).min(self.rows - 1));
        (r0..=r1).all(|r| self.farthest[r * self.cols + c0..=r * self.cols + c1].iter().all(|&f| f < limit))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec3;

    #[test]
    fn a_wall_hides_what_is_behind_it_and_nothing_in_front_or_beside() {
        let camera = Camera { eye: DVec3::ZERO, view: DVec3::NEG_Z, up: DVec3::Y, fov_y_degrees: 60.0 };
        let (w, h) = (64u32, 48u32);
        let mut image = Image::try_new(w, h).unwrap();
        let rays = camera.rays(w, h);
        // A wall at z = -5 over the left half of the image only.
        for y in 0..h {
            for x in 0..w / 2 {
                let d = rays.direction(x as f32 + 0.5, y as f32 + 0.5).normalize();
                image.depth[(y * w + x) as usize] = 5.0 / -d.z;
            }
        }
        let blocks = DepthBlocks::new(&camera, &image);
        let seg = |x0: f32, x1: f32, z: f32| {
            let a = blocks.project(Vec3::new(x0, 0.0, z)).unwrap();
            let b = blocks.project(Vec3::new(x1, 0.0, z)).unwrap();
            blocks.hides((a.x, a.y), (b.x, b.y), 2.0, a.z.min(b.z), 1e-4)
        };
        assert!(seg(-3.0, -2.0, -8.0), "behind the wall");
        assert!(!seg(-3.0, -2.0, -4.0), "in front of it");
        assert!(!seg(2.0, 3.0, -8.0), "beside it, where there is no wall");
        assert!(!seg(-1.0, 1.0, -8.0), "across its edge");
        // Projection agrees with the ray generator: the centre of pixel (10, 20).
        let d = rays.direction(10.5, 20.5);
        let p = blocks.project(d * 3.0).unwrap();
        assert!((p.x - 10.5).abs() < 1e-3 && (p.y - 20.5).abs() < 1e-3, "{p:?}");
        assert!(blocks.project(Vec3::new(0.0, 0.0, 1.0)).is_none());
    }
}
