//! The torus's geometry: bounds, exact ray intersection and a preview mesh.

use grsh_engine::glam::{DVec3, Vec3};
use grsh_engine::{Aabb, CustomGeometry, CustomHit, EngineError, Result, TriangleMesh};

use crate::roots::{first_root, Poly};

/// Segments around the y axis in [`TorusGeometry::tessellate`]'s preview mesh.
pub const PREVIEW_MAJOR_SEGMENTS: u32 = 48;
/// Segments around the tube in [`TorusGeometry::tessellate`]'s preview mesh.
pub const PREVIEW_MINOR_SEGMENTS: u32 = 24;

/// A ring torus around the y axis, centred at the origin: the points at distance
/// `minor_radius` from the circle of radius `major_radius` in the xz plane. Its implicit
/// form is `(sqrt(x² + z²) − R)² + y² = r²`.
///
/// It is one part. [`CustomGeometry::intersect`] solves the ray–torus quartic exactly, in
/// `f64` (see [`TorusGeometry::intersect_f64`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TorusGeometry {
    major: f64,
    minor: f64,
}

impl TorusGeometry {
    /// A torus with ring radius `major_radius` and tube radius `minor_radius`, both finite
    /// and positive, with `minor_radius < major_radius` (so that the torus has a hole).
    pub fn new(major_radius: f64, minor_radius: f64) -> Result<TorusGeometry> {
        for (name, value) in [("major_radius", major_radius), ("minor_radius", minor_radius)] {
            if !value.is_finite() {
                return Err(EngineError::Param(format!("`{name}` must be a finite number, got {value}")));
            }
            if value <= 0.0 {
                return Err(EngineError::Param(format!("`{name}` must be greater than 0, got {value}")));
            }
        }
        if minor_radius >= major_radius {
            return Err(EngineError::Param(format!(
                "`minor_radius` ({minor_radius}) must be smaller than `major_radius` ({major_radius}); \
                 a tube at least as thick as the ring would close the torus's hole"
            )));
        }
        Ok(TorusGeometry { major: major_radius, minor: minor_radius })
    }

    /// The distance from the centre to the tube's centre line.
    pub fn major_radius(&self) -> f64 {
        self.major
    }

    /// The tube's radius.
    pub fn minor_radius(&self) -> f64 {
        self.minor
    }

    /// The signed Euclidean distance from `p` to the surface: negative inside the tube.
    pub fn signed_distance(&self, p: DVec3) -> f64 {
        let ring = (p.x * p.x + p.z * p.z).sqrt() - self.major;
        (ring * ring + p.y * p.y).sqrt() - self.minor
    }

    /// The outward unit normal at surface point `p`: `p − R·normalize(p.x, 0, p.z)`, the
    /// direction from the nearest point of the tube's centre line, scaled to unit length.
    pub fn normal_at(&self, p: DVec3) -> DVec3 {
        let radial = DVec3::new(p.x, 0.0, p.z);
        let len = radial.length();
        // On the torus `len >= R − r > 0`; anywhere on the y axis every direction is
        // equally good, so pick +x.
        let centre_line = if len > 0.0 { radial * (self.major / len) } else { DVec3::new(self.major, 0.0, 0.0) };
        (p - centre_line).normalize_or_zero()
    }

    /// The nearest intersection of the ray `origin + t·direction` with `t` in
    /// `[t_min, t_max]`: the ray parameter and the outward unit normal at the hit.
    ///
    /// `direction` need not be unit length. The quartic is set up along the unit direction
    /// from the ray's point closest to the torus's centre. Its coefficients are then of the
    /// torus's size, whatever the distance to the camera, so nothing cancels
    /// catastrophically. Its real roots are isolated by derivative splitting, with no
    /// closed form (see the `roots` module). Only the segment inside the torus's bounding
    /// sphere and slab, clipped to `[t_min, t_max]`, is searched. A ray that touches the
    /// surface tangentially (a double root, no sign change) counts as a hit when its
    /// closest approach is within `f32::EPSILON·(R + r)`, the precision the engine stores
    /// rays in.
    pub fn intersect_f64(&self, origin: DVec3, direction: DVec3, t_min: f64, t_max: f64) -> Option<(f64, DVec3)> {
        let (big_r, small_r) = (self.major, self.minor);
        let length = direction.length();
        if !(length > 0.0 && length.is_finite() && origin.is_finite()) || t_min.is_nan() || t_max.is_nan() {
            return None;
        }
        if t_min > t_max {
            return None;
        }
        let u = direction / length;
        // Shift the origin to the ray's point closest to the centre; `s` measures signed
        // distance from there, so the original parameter is `t = (s + shift) / length`.
        let shift = -origin.dot(u);
        let o = origin + shift * u;
        let outer = big_r + small_r;
        // Bounding sphere |p| <= R + r, slightly inflated so that rounding never clips a root.
        let reach = outer * (1.0 + 1e-9);
        let c0 = o.length_squared();
        if c0 > reach * reach {
            return None;
        }
        let half_chord = (reach * reach - c0).sqrt();
        let mut lo = (t_min * length - shift).max(-half_chord);
        let mut hi = (t_max * length - shift).min(half_chord);
        // Slab |y| <= r.
        let slab = small_r + outer * 1e-9;
        if u.y != 0.0 {
            let (a, b) = ((-slab - o.y) / u.y, (slab - o.y) / u.y);
            lo = lo.max(a.min(b));
            hi = hi.min(a.max(b));
        } else if o.y.abs() > slab {
            return None;
        }
        if lo.is_nan() || hi.is_nan() || lo > hi {
            return None;
        }

        // |p(s)|² = s² + 2 m s + c0 with m = o·u (zero up to rounding, kept for accuracy).
        // Torus: (|p|² + R² − r²)² − 4R²(x² + z²) = 0.
        let m = o.dot(u);
        let k = c0 + big_r * big_r - small_r * small_r;
        let four_r2 = 4.0 * big_r * big_r;
        let (uxz2, oxz_uxz, oxz2) = (u.x * u.x + u.z * u.z, o.x * u.x + o.z * u.z, o.x * o.x + o.z * o.z);
        // (s² + 2ms + k)² = s⁴ + 4m s³ + (4m² + 2k) s² + 4mk s + k².
        let quartic = Poly {
            c: [
                k * k - four_r2 * oxz2,
                4.0 * m * k - 2.0 * four_r2 * oxz_uxz,
                4.0 * m * m + 2.0 * k - four_r2 * uxz2,
                4.0 * m,
                1.0,
            ],
            degree: 4,
        };
        let touch_tolerance = f64::from(f32::EPSILON) * outer;
        let touches = |s: f64| self.signed_distance(o + s * u).abs() <= touch_tolerance;
        let s = first_root(&quartic, lo, hi, outer * 1e-15, touches)?;
        let t = ((s + shift) / length).clamp(t_min, t_max);
        Some((t, self.normal_at(o + s * u)))
    }

    /// A `major_segments × minor_segments` quad grid over the surface, two triangles per
    /// quad, wound counter-clockwise seen from outside.
    pub fn mesh(&self, major_segments: u32, minor_segments: u32) -> TriangleMesh {
        let (nu, nv) = (major_segments.max(3), minor_segments.max(3));
        let mut positions = Vec::with_capacity((nu * nv) as usize);
        for i in 0..nu {
            let (sin_u, cos_u) = (std::f64::consts::TAU * f64::from(i) / f64::from(nu)).sin_cos();
            for j in 0..nv {
                let (sin_v, cos_v) = (std::f64::consts::TAU * f64::from(j) / f64::from(nv)).sin_cos();
                let ring = self.major + self.minor * cos_v;
                positions.push(DVec3::new(ring * cos_u, self.minor * sin_v, ring * sin_u).as_vec3());
            }
        }
        let index = |i: u32, j: u32| (i % nu) * nv + (j % nv);
        let mut triangles = Vec::with_capacity(2 * (nu * nv) as usize);
        for i in 0..nu {
            for j in 0..nv {
                let (a, b, c, d) = (index(i, j), index(i + 1, j), index(i + 1, j + 1), index(i, j + 1));
                triangles.push([a, d, b]);
                triangles.push([b, d, c]);
            }
        }
        TriangleMesh { positions, triangles, normals: Vec::new() }
    }
}

/// Rounds a non-negative `f64` to the nearest `f32` at or above it, so that bounds stored
/// in `f32` never cut off the surface.
fn round_up(x: f64) -> f32 {
    let y = x as f32;
    if f64::from(y) < x {
        f32::from_bits(y.to_bits() + 1)
    } else {
        y
    }
}

impl CustomGeometry for TorusGeometry {
    fn part_count(&self) -> usize {
        1
    }

    /// `[−(R + r), R + r] × [−r, r] × [−(R + r), R + r]`, rounded outwards to `f32`.
    fn bounds(&self, _part: usize) -> Aabb {
        let outer = round_up(self.major + self.minor);
        let half_height = round_up(self.minor);
        let max = Vec3::new(outer, half_height, outer);
        Aabb::new(-max, max)
    }

    fn intersect(&self, _part: usize, origin: Vec3, direction: Vec3, t_min: f32, t_max: f32) -> Option<CustomHit> {
        let (t, normal) =
            self.intersect_f64(origin.as_dvec3(), direction.as_dvec3(), f64::from(t_min), f64::from(t_max))?;
        // `t` lies in [t_min, t_max], which are `f32`s, so rounding keeps it there.
        Some(CustomHit { t: t as f32, normal: normal.as_vec3() })
    }

    fn tessellate(&self) -> Option<TriangleMesh> {
        Some(self.mesh(PREVIEW_MAJOR_SEGMENTS, PREVIEW_MINOR_SEGMENTS))
    }
}
