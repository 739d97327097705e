//! The CPU rasteriser: segment clipping against a face's frustum (the faces' geometry is
//! the engine's `cube_faces`), and drawing a segment into a depth map as a conservative 1-texel line
//! (every texel the line passes through), widened to a capsule where the strand's
//! radius projects wider than a texel.
//!
//! Coordinates: a point `d` relative to the light has, in face `f`, the clip coordinates
//! `(x, y, w) = (right·d, up·d, dir·d)`; `x/w` and `y/w` lie in `[-1, 1]` inside the face
//! and map to texel coordinates `(x/w + 1)·res/2`; `w` is the face-axis depth the
//! finished maps store. While drawing, maps hold `1/w` instead (see [`LazyMap`]).

use grsh_engine::glam::Vec3;
use rayon::prelude::*;

// The face conventions are the engine's, shared with every cube-shaped shadow provider.
pub(crate) use grsh_engine::cube_faces::{clip_coords, clip_segment, view_projection};
pub use grsh_engine::cube_faces::{dominant_face, face_direction, FACE_COUNT, FACE_NAMES};

/// The widest a segment is drawn, in texels of radius. A strand within a few texels'
/// worth of its radius of the light would otherwise cover most of a face; its shadow is
/// cut to this width instead, which bounds the cost of one segment.
pub const MAX_WIDEN_TEXELS: f32 = 32.0;

/// One face's map while it is drawn, allocated on the first write. It holds *inverse*
/// depth, `1/w`, 0 where there is no hair, and keeps the maximum: `1/w` is what
/// interpolates linearly in screen space, so drawing needs no division per texel.
#[derive(Clone, Debug, Default)]
pub(crate) struct LazyMap(Vec<f32>);

impl LazyMap {
    #[inline]
    fn get(&mut self, res: usize) -> &mut [f32] {
        if self.0.is_empty() {
            self.0 = vec![0.0; res * res];
        }
        &mut self.0
    }

    /// Takes the texel-wise maximum of inverse depth (minimum of depth) with `other`.
    pub fn merge(&mut self, other: LazyMap) {
        if other.0.is_empty() {
            return;
        }
        if self.0.is_empty() {
            *self = other;
            return;
        }
        for (a, b) in self.0.iter_mut().zip(other.0) {
            *a = a.max(b);
        }
    }

    /// The finished map: face-axis depth per texel, `+∞` where there is no hair (empty
    /// if nothing was drawn).
    pub fn into_depths(mut self) -> Vec<f32> {
        self.0.par_iter_mut().with_min_len(1 << 16).for_each(|d| *d = 1.0 / *d);
        self.0
    }
}

/// The six faces' maps of one light while they are drawn.
#[derive(Clone, Debug, Default)]
pub(crate) struct FaceMaps(pub [LazyMap; FACE_COUNT]);

impl FaceMaps {
    pub fn merge(mut self, other: FaceMaps) -> FaceMaps {
        for (a, b) in self.0.iter_mut().zip(other.0) {
            a.merge(b);
        }
        self
    }
}

/// What every segment of one light's build shares.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Raster {
    pub res: usize,
    pub near: f32,
    pub widen: bool,
}

impl Raster {
    /// Draws the segment from `a` to `b` (positions relative to the light, with radii
    /// `ra`, `rb`) into every face it crosses.
    pub fn segment(&self, maps: &mut FaceMaps, a: Vec3, ra: f32, b: Vec3, rb: f32) {
        if !(a.is_finite() && b.is_finite()) {
            return;
        }
        let (fa, fb) = (dominant_face(a), dominant_face(b));
        if fa == fb {
            // A face's frustum is convex: both ends inside means the whole segment is.
            let (ca, cb) = (clip_coords(fa, a), clip_coords(fa, b));
            if ca.z >= self.near && cb.z >= self.near {
                self.draw(maps.0[fa].get(self.res), ca, ra, cb, rb);
                return;
            }
        }
        for face in 0..FACE_COUNT {
            let (ca, cb) = (clip_coords(face, a), clip_coords(face, b));
            if let Some((t0, t1)) = clip_segment(ca, cb, self.near) {
                // Unclipped ends stay exact, so they land in the texel a lookup finds.
                let pa = if t0 > 0.0 { ca.lerp(cb, t0) } else { ca };
                let pb = if t1 < 1.0 { ca.lerp(cb, t1) } else { cb };
                let (qa, qb) = (ra + (rb - ra) * t0, ra + (rb - ra) * t1);
                self.draw(maps.0[face].get(self.res), pa, qa, pb, qb);
            }
        }
    }

    /// Draws a segment already inside the face (clip coordinates, `w ≥ near`).
    fn draw(&self, map: &mut [f32], a: Vec3, ra: f32, b: Vec3, rb: f32) {
        let half = 0.5 * self.res as f32;
        let (iwa, iwb) = (1.0 / a.z, 1.0 / b.z);
        let pa = ((a.x * iwa + 1.0) * half, (a.y * iwa + 1.0) * half, iwa);
        let pb = ((b.x * iwb + 1.0) * half, (b.y * iwb + 1.0) * half, iwb);
        line(map, self.res, pa, pb);
        if self.widen {
            let r = (ra * iwa).max(rb * iwb) * half;
            if r > 0.5 {
                capsule(map, self.res, pa, pb, r.min(MAX_WIDEN_TEXELS));
            }
        }
    }
}

/// The texel column or row holding screen coordinate `s`, clamped into the map.
#[inline]
fn cell(s: f32, res: usize) -> usize {
    // `as` saturates: negative and NaN go to 0.
    (s as usize).min(res - 1)
}

/// Keeps the nearest hair: the largest inverse depth.
#[inline]
fn write(map: &mut [f32], res: usize, x: usize, y: usize, inverse_depth: f32) {
    let t = &mut map[y * res + x];
    if inverse_depth > *t {
        *t = inverse_depth;
    }
}

/// Draws the line from `a` to `b` (screen x, screen y, 1/w) into every texel it passes
/// through (a 2-D Amanatides–Woo walk), each with the nearer depth of where the line
/// enters and leaves it. `1/w` is linear in screen space, so depth is monotonic along
/// the line and that is the nearest depth within the texel.
fn line(map: &mut [f32], res: usize, a: (f32, f32, f32), b: (f32, f32, f32)) {
    let (x0, y0, iw0) = a;
    let (x1, y1, iw1) = b;
    let inverse_depth = |t: f32| iw0 + t * (iw1 - iw0);
    let (mut ix, mut iy) = (cell(x0, res), cell(y0, res));
    let (ex, ey) = (cell(x1, res), cell(y1, res));
    let (dx, dy) = (x1 - x0, y1 - y0);
    let step_x: isize = if ex > ix {
        1
    } else if ex < ix {
        -1
    } else {
        0
    };
    let step_y: isize = if ey > iy {
        1
    } else if ey < iy {
        -1
    } else {
        0
    };
    // Parameter of the next column/row boundary, and the parameter step per column/row.
    let boundary = |i: usize, step: isize| if step > 0 { (i + 1) as f32 } else { i as f32 };
    let mut t_x = if step_x != 0 { (boundary(ix, step_x) - x0) / dx } else { f32::INFINITY };
    let mut t_y = if step_y != 0 { (boundary(iy, step_y) - y0) / dy } else { f32::INFINITY };
    let dt_x = if step_x != 0 { 1.0 / dx.abs() } else { f32::INFINITY };
    let dt_y = if step_y != 0 { 1.0 / dy.abs() } else { f32::INFINITY };
    let mut t_in = 0.0f32;
    let mut d_in = iw0;
    // Exactly one step per column and per row between the end cells, so the walk ends
    // in the end cell whatever rounding does to the crossing parameters.
    let steps = ex.abs_diff(ix) + ey.abs_diff(iy);
    for _ in 0..steps {
        let go_x = iy == ey || (ix != ex && t_x < t_y);
        let t_out = if go_x { t_x } else { t_y }.max(t_in).min(1.0);
        let d_out = inverse_depth(t_out);
        write(map, res, ix, iy, d_in.max(d_out));
        if go_x {
            ix = ix.wrapping_add_signed(step_x);
            t_x += dt_x;
        } else {
            iy = iy.wrapping_add_signed(step_y);
            t_y += dt_y;
        }
        (t_in, d_in) = (t_out, d_out);
    }
    write(map, res, ex, ey, d_in.max(iw1));
}

/// Fills the texels whose centres lie within `r` texels of the line from `a` to `b`
/// (screen x, screen y, 1/w), each with the depth of the nearest point of the line.
/// Row by row: a row's centre line meets the (convex) capsule in one interval, the union
/// of where it meets the two end discs and the rectangle between them.
fn capsule(map: &mut [f32], res: usize, a: (f32, f32, f32), b: (f32, f32, f32), r: f32) {
    let (x0, y0, iw0) = a;
    let (x1, y1, iw1) = b;
    let (dx, dy) = (x1 - x0, y1 - y0);
    let l2 = dx * dx + dy * dy;
    let rl = r * l2.sqrt();
    let lo_row = (y0.min(y1) - r).floor().max(0.0);
    let hi_row = (y0.max(y1) + r).floor();
    if lo_row > hi_row || lo_row >= res as f32 {
        return;
    }
    let (lo_row, hi_row) = (lo_row as usize, (hi_row as usize).min(res - 1));
    for iy in lo_row..=hi_row {
        let yc = iy as f32 + 0.5;
        let ey = yc - y0;
        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
        for (cx, cy) in [(x0, y0), (x1, y1)] {
            let e = yc - cy;
            if e.abs() <= r {
                let h = (r * r - e * e).sqrt();
                lo = lo.min(cx - h);
                hi = hi.max(cx + h);
            }
        }
        if l2 > 0.0 {
            // Offsets `x − x0` whose projection onto the line falls within the segment...
            let (mut p, mut q) = if dx != 0.0 {
                let (u, v) = (-ey * dy / dx, (l2 - ey * dy) / dx);
                (u.min(v), u.max(v))
            } else if (0.0..=l2).contains(&(ey * dy)) {
                (f32::NEG_INFINITY, f32::INFINITY)
            } else {
                (f32::INFINITY, f32::NEG_INFINITY)
            };
            // ...and whose distance from the line is at most r: |dx·ey − dy·(x − x0)| ≤ r·l.
            if dy != 0.0 {
                let (u, v) = ((dx * ey - rl) / dy, (dx * ey + rl) / dy);
                p = p.max(u.min(v));
                q = q.min(u.max(v));
            } else if (dx * ey).abs() > rl {
                (p, q) = (f32::INFINITY, f32::NEG_INFINITY);
            }
            if p <= q {
                lo = lo.min(x0 + p);
                hi = hi.max(x0 + q);
            }
        }
        let (first, last) = ((lo - 0.5).ceil().max(0.0), (hi - 0.5).floor());
        if first > last || first >= res as f32 {
            continue;
        }
        let (first, last) = (first as usize, (last as usize).min(res - 1));
        for ix in first..=last {
            let s = if l2 > 0.0 { (((ix as f32 + 0.5 - x0) * dx + ey * dy) / l2).clamp(0.0, 1.0) } else { 0.0 };
            write(map, res, ix, iy, iw0 + s * (iw1 - iw0));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Texels holding hair (maps hold inverse depth while drawn).
    fn covered(map: &[f32]) -> usize {
        map.iter().filter(|&&d| d > 0.0).count()
    }

    #[test]
    fn lines_cover_every_texel_they_pass_through() {
        let res = 32;
        let mut map = vec![0.0; res * res];
        // A shallow diagonal from (1.3, 2.6) to (20.6, 9.45): 19 columns + 7 rows crossed.
        line(&mut map, res, (1.3, 2.6, 1.0), (20.6, 9.45, 0.5));
        assert_eq!(covered(&map), 1 + 19 + 7);
        // Sample the line densely: every sample's texel is covered, at no more than its depth.
        for i in 0..=1000 {
            let t = i as f32 / 1000.0;
            let (x, y) = (1.3 + 19.3 * t, 2.6 + 6.85 * t);
            let w = 1.0 / (1.0 + t * (0.5 - 1.0));
            let d = 1.0 / map[y as usize * res + x as usize];
            assert!(d <= w * (1.0 + 1e-5), "t {t}: {d} > {w}");
        }
        // Lines that leave the map are clamped into it, without panicking.
        line(&mut map, res, (-5.0, 40.0, 1.0), (33.0, -3.0, 1.0));
        line(&mut map, res, (31.9, 31.9, 1.0), (32.0, 32.0, 1.0));
    }

    #[test]
    fn capsules_cover_a_band_of_their_radius() {
        let res = 64;
        let mut map = vec![0.0; res * res];
        capsule(&mut map, res, (10.0, 32.0, 1.0), (50.0, 32.0, 1.0), 4.0);
        // Rows 28..=35 have centres within 4 of y = 32 between the caps.
        for y in 0..res {
            let d = map[y * res + 30];
            assert_eq!(d > 0.0, (28..=35).contains(&y), "row {y}");
        }
        // The round caps reach 4 past the ends on the axis, less off it.
        assert!(map[32 * res + 53] > 0.0 && map[32 * res + 54] == 0.0);
        assert!(map[28 * res + 53] == 0.0);
        // A point-like segment (pointing at the light) is a disc.
        let mut disc = vec![0.0; res * res];
        capsule(&mut disc, res, (20.0, 20.0, 1.0), (20.0, 20.0, 0.5), 3.0);
        // Centres at ±0.5, ±1.5, ±2.5 from (20, 20): eight per quadrant within 3.
        assert_eq!(covered(&disc), 32);
    }
}
