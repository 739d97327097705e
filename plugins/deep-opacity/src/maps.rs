//! Building one light's maps from world-space strands (the two passes), and looking
//! points up in them.

use std::fmt;
use std::sync::Arc;
use std::time::Instant;

use grsh_engine::budget;
use grsh_engine::cube_faces::{
    clip_coords, clip_segment, dominant_face, near_depth, view_projection, WorldStrands, FACE_COUNT,
};
use grsh_engine::glam::{Mat4, Vec3, Vec4};
use grsh_engine::{CurveSet, EngineError, PointLight, Result, ShadowProvider};
use rayon::prelude::*;

use crate::{DeepOpacityOptions, MAX_FILTER, MAX_LAYERS, MAX_WIDTH_TEXELS};

/// Fixed-point units per texel² of coverage while maps are drawn: integer sums are the
/// same in any order, which keeps the maps independent of the thread count. 2⁻²⁰ keeps
/// the rounding of a sample far below what shows, and a `u32` then holds 4096 texels of
/// coverage, far past the point where nothing gets through.
pub const COVERAGE_SCALE: f32 = (1u32 << 20) as f32;

/// One face of a light's finished maps.
#[derive(Clone, Debug, Default)]
pub struct FaceMaps {
    /// Row-major, `resolution²` texels: the nearest face-axis depth of hair, `+∞` where
    /// none.
    pub depth: Vec<f32>,
    /// `resolution² × layers`, texel-major: the optical depth (`absorption` × coverage) of
    /// layers `0..=k` together, for each layer `k`.
    pub opacity: Vec<f32>,
}

/// How a light's maps look at the hair.
#[derive(Clone, Copy, Debug, PartialEq)]
enum View {
    /// Six 90° faces around the light: for a light among the hair, or hair around it
    /// wider than one face.
    Cube,
    /// One square frustum fitted around the hair, in face 0: `right` and `up` (divided
    /// by the tangent of its half-angle) and `axis` give a point's clip coordinates as
    /// a cube face's basis does. Its texels all fall on the hair, where a cube face's
    /// 90° mostly miss it.
    Fitted { right: Vec3, up: Vec3, axis: Vec3, zoom: f32 },
}

/// The most a fitted frustum magnifies the maps over a cube face (a half-angle of
/// `atan(1/MAX_ZOOM)` at the narrowest): beyond it a light's texels would be finer than
/// the strands' spacing, and the lookups at the strands' joints would see single strands'
/// shadows as speckle. It also bounds the build's cost, one sample per texel of each
/// strand's projected length: on the face demo's long hair (`grsh bench face`) the maps
/// took 210 ms as cube faces, 323 ms at 2×, 489 ms at 3× and 1.5 s at 4× when they were
/// built from recorded bilinear samples (about 200 ms at 3× since the lines are stepped
/// in each pass); the Mitsuba swatch (`tests/pbr_reference.rs`, 16 samples) was 0.242, 0.236 and 0.233 from
/// the reference at 2×, 3× and 4×.
const MAX_ZOOM: f32 = 3.0;

impl View {
    /// The view of `hair` (whose bounds, radii included, are `bounds`) from a light at
    /// `light`, for maps of `resolution` texels a side looked up with a tent of `filter`
    /// texels (kept free at a fitted frustum's edges): one frustum around the hair where
    /// the light lies outside its bounds and the hair fits in less than a cube face's 90°,
    /// six faces otherwise. Also the nearest and farthest distance of the hair's points
    /// from the light, found in the same pass over the points.
    fn fit(
        hair: &WorldStrands,
        (lo, hi): (Vec3, Vec3),
        light: Vec3,
        resolution: u32,
        filter: f32,
        near: f32,
    ) -> (View, (f32, f32)) {
        let centre = 0.5 * (lo + hi);
        let axis = (centre - light).normalize_or_zero();
        // A light inside the bounds (or at their centre) looks every way.
        let inside = !(lo.is_finite() && hi.is_finite())
            || axis == Vec3::ZERO
            || (light.cmpge(lo).all() && light.cmple(hi).all());
        let helper = if axis.y.abs() < 0.9 { Vec3::Y } else { Vec3::X };
        let right = axis.cross(helper).normalize_or_zero();
        let up = right.cross(axis);
        // The half-angle's tangent that holds every point, sphere around it included, and
        // the points' distances from the light.
        let (t, near_point, far_point) = hair
            .points
            .par_iter()
            .with_min_len(4096)
            .map(|p| {
                let d = p.truncate() - light;
                let distance = d.length();
                let z = axis.dot(d) - p.w;
                // Behind the light's near plane, or not a number: no frustum holds it.
                let t = if z.is_nan() || z <= near {
                    f32::INFINITY
                } else {
                    (right.dot(d).abs().max(up.dot(d).abs()) + p.w) / z
                };
                (t, distance, distance)
            })
            .reduce(|| (0.0, f32::INFINITY, 0.0), |a, b| (a.0.max(b.0), a.1.min(b.1), a.2.max(b.2)));
        let extent = (near_point, far_point);
        if inside {
            return (View::Cube, extent);
        }
        // Room at the edges for the lookup filter and the splats, then the zoom's limit.
        let margin = 1.0 + 2.0 * (filter + 2.0) / resolution as f32;
        let t = (t * margin).max(1.0 / MAX_ZOOM);
        if !(t.is_finite() && t < 1.0) {
            return (View::Cube, extent);
        }
        (View::Fitted { right: right / t, up: up / t, axis, zoom: 1.0 / t }, extent)
    }

    /// The bounds of `hair`'s points, their radii included (infinite for no points), which
    /// every light's [`View::fit`] starts from.
    fn bounds(hair: &WorldStrands) -> (Vec3, Vec3) {
        hair.points
            .par_iter()
            .with_min_len(4096)
            .map(|p| (p.truncate() - Vec3::splat(p.w), p.truncate() + Vec3::splat(p.w)))
            .reduce(|| (Vec3::INFINITY, Vec3::NEG_INFINITY), |a, b| (a.0.min(b.0), a.1.max(b.1)))
    }

    /// The face `d` (relative to the light) falls in.
    #[inline]
    fn face(&self, d: Vec3) -> usize {
        match self {
            View::Cube => dominant_face(d),
            View::Fitted { .. } => 0,
        }
    }

    /// How much larger than on a cube face a length across the view appears: a
    /// strand's projected width in texels is its diameter over its depth, times this,
    /// times half the resolution.
    #[inline]
    fn zoom(&self) -> f32 {
        match *self {
            View::Cube => 1.0,
            View::Fitted { zoom, .. } => zoom,
        }
    }

    /// How many faces there are: 0..faces() are the ones to draw.
    fn faces(&self) -> usize {
        match self {
            View::Cube => FACE_COUNT,
            View::Fitted { .. } => 1,
        }
    }

    /// `(x, y, w)` of `d` (relative to the light) in face `face`: inside the face where
    /// `|x| ≤ w` and `|y| ≤ w`.
    #[inline]
    fn clip(&self, face: usize, d: Vec3) -> Vec3 {
        match *self {
            View::Cube => clip_coords(face, d),
            View::Fitted { right, up, axis, .. } => Vec3::new(right.dot(d), up.dot(d), axis.dot(d)),
        }
    }

    /// Face `face`'s world-to-clip matrix, as [`view_projection`]'s for a cube face.
    fn view_projection(&self, face: usize, light: Vec3, near: f32) -> Mat4 {
        match *self {
            View::Cube => view_projection(face, light, near),
            View::Fitted { right, up, axis, .. } => {
                let row = |v: Vec3, c: f32| Vec4::new(v.x, v.y, v.z, c - v.dot(light));
                let (x, y, w) = (row(right, 0.0), row(up, 0.0), row(axis, 0.0));
                Mat4::from_cols(x, y, row(axis, -2.0 * near), w).transpose()
            }
        }
    }
}

/// One light's faces (a face no hair reaches is empty).
struct LightMaps {
    light: Vec3,
    near: f32,
    view: View,
    /// The layers' bounds behind the first hair depth, `layers + 1` of them from 0.
    bounds: Vec<f32>,
    faces: [FaceMaps; FACE_COUNT],
    /// Wall seconds of each part of the build, as [`PASS_NAMES`] names them.
    passes: [f64; PASSES],
}

/// How many parts [`LightMaps::render`] times.
const PASSES: usize = 5;
/// The parts of a light's build, in order: fitting the view and projecting the points,
/// binning the segments into bands, the first-depth pass, the coverage pass, and turning
/// coverage into optical depth.
pub const PASS_NAMES: [&str; PASSES] = ["setup", "binning", "depth", "coverage", "finish"];

/// Which layer a sample `delta` behind the first hair depth adds to: the last one also
/// takes everything deeper than the bounds. `bounds` are all the layers' bounds, from 0.
#[inline]
fn layer_of(bounds: &[f32], delta: f32) -> usize {
    let layers = bounds.len() - 1;
    inner_bounds_before(&bounds[1..layers], delta)
}

/// How many of the layers' inner bounds `inner` lie at or before `delta`, which is the
/// layer `delta` falls in, since the bounds increase: counted without branches, as
/// samples' layers follow no pattern a branch predictor could learn. A NaN `delta` is in
/// layer 0, and a NaN bound (the coverage pass pads its fixed-length copy with them) counts
/// for no `delta`.
#[inline(always)]
fn inner_bounds_before(inner: &[f32], delta: f32) -> usize {
    inner.iter().map(|&b| usize::from(delta >= b)).sum()
}

/// A point in a face's screen space: texel coordinates, face-axis depth, the strand's
/// projected diameter in texels, and the face.
#[derive(Clone, Copy, Debug)]
struct Screen {
    x: f32,
    y: f32,
    w: f32,
    width: f32,
    face: u32,
}

/// What every segment of one light's build shares.
struct Raster {
    res: usize,
    near: f32,
    view: View,
}

impl Raster {
    /// A point (relative to the light, radius `r`) in face `face`'s screen space.
    #[inline]
    fn to_screen(&self, c: Vec3, r: f32) -> Screen {
        let half = 0.5 * self.res as f32;
        let iw = 1.0 / c.z;
        let width = 2.0 * r * iw * half * self.view.zoom();
        Screen { x: (c.x * iw + 1.0) * half, y: (c.y * iw + 1.0) * half, w: c.z, width, face: 0 }
    }

    /// A point (relative to the light, radius `r`) in the screen space of the face it lies
    /// in, or `None` at the light (within `near`) or when not finite.
    #[inline]
    fn project(&self, d: Vec3, r: f32) -> Option<Screen> {
        let face = self.view.face(d);
        let c = self.view.clip(face, d);
        // A fitted frustum holds all the hair; anything else is clipped as it crosses.
        let inside = c.x.abs() <= c.z && c.y.abs() <= c.z;
        (c.is_finite() && c.z >= self.near && inside).then(|| Screen { face: face as u32, ..self.to_screen(c, r) })
    }

    /// Calls `emit(face, a, b)` for the part of the segment from `a` to `b` (relative to
    /// the light, radii `ra`, `rb`; `pa`, `pb` their projections) inside each face it
    /// crosses, in that face's screen space.
    #[inline]
    fn faces(
        &self,
        (a, ra, pa): (Vec3, f32, Option<Screen>),
        (b, rb, pb): (Vec3, f32, Option<Screen>),
        mut emit: impl FnMut(usize, Screen, Screen),
    ) {
        if let (Some(pa), Some(pb)) = (pa, pb) {
            // A face's frustum is convex: both ends inside means the whole segment is.
            if pa.face == pb.face {
                emit(pa.face as usize, pa, pb);
                return;
            }
        }
        if !(a.is_finite() && b.is_finite()) {
            return;
        }
        for face in 0..self.view.faces() {
            let (ca, cb) = (self.view.clip(face, a), self.view.clip(face, b));
            if let Some((t0, t1)) = clip_segment(ca, cb, self.near) {
                let qa = if t0 > 0.0 { ca.lerp(cb, t0) } else { ca };
                let qb = if t1 < 1.0 { ca.lerp(cb, t1) } else { cb };
                emit(face, self.to_screen(qa, ra + (rb - ra) * t0), self.to_screen(qb, ra + (rb - ra) * t1));
            }
        }
    }

    /// A segment's part inside a face (screen space, from `a` to `b`) set up for stepping
    /// along its major axis, or `None` where it has no step inside the map.
    fn line(&self, a: Screen, b: Screen) -> Option<Line> {
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let len = (dx * dx + dy * dy).sqrt();
        if !(len.is_finite() && len > 0.0 && a.w.is_finite() && b.w.is_finite()) {
            // Pointing straight at the light: it covers about its own cross-section, which
            // its neighbours along the strand already account for.
            return None;
        }
        let x_major = dx.abs() >= dy.abs();
        let (ma, mb, na, nb) = if x_major { (a.x, b.x, a.y, b.y) } else { (a.y, b.y, a.x, b.x) };
        let dm = mb - ma;
        let inv = 1.0 / dm;
        let res = self.res as i64;
        // Steps at the texel centres `k + ½` from the lower end (included) to the upper
        // (left out): a strand's segments, which share their ends, step each centre once.
        let (lo, hi) = (ma.min(mb), ma.max(mb));
        let k0 = ceil_i(lo - 0.5).max(0);
        let k1 = (ceil_i(hi - 0.5) - 1).min(res - 1);
        if k0 > k1 {
            return None;
        }
        // The width is clamped at the ends, and so everywhere between them.
        let (wa, wb) = (a.width.clamp(0.0, MAX_WIDTH_TEXELS), b.width.clamp(0.0, MAX_WIDTH_TEXELS));
        if !(wa.is_finite() && wb.is_finite()) {
            return None;
        }
        let slope = (nb - na) * inv;
        // The minor coordinate of the centre line at step k is `minor0 + (k + ½)·slope`;
        // the rows its samples write lie within a texel and a half of it, plus half the
        // strand's extent across.
        let minor0 = na - ma * slope;
        let ratio = len * inv.abs();
        let half_extent = 0.5 * wa.max(wb) * ratio;
        let spread = half_extent + 1.5;
        let (n0, n1) = (na + ((k0 as f32 + 0.5) - ma) * slope, na + ((k1 as f32 + 0.5) - ma) * slope);
        let (rows_lo, rows_hi) = if x_major {
            (floor_i(n0.min(n1) - spread).max(0), floor_i(n0.max(n1) + spread).min(res - 1))
        } else {
            (k0, k1)
        };
        if rows_lo > rows_hi {
            return None;
        }
        let depth_slope = (b.w - a.w) * inv;
        let width_slope = (wb - wa) * inv;
        Some(Line {
            x_major,
            k0: k0 as i32,
            k1: k1 as i32,
            rows: (rows_lo as u16, rows_hi as u16),
            minor0,
            slope,
            depth0: a.w - ma * depth_slope,
            depth_slope,
            width0: wa - ma * width_slope,
            width_slope,
            ratio,
            half_extent,
        })
    }
}

/// A segment's part inside one face, set up for stepping along its major axis (columns
/// for an x-major part, rows otherwise) one texel at a time: step `k` samples the strand
/// at the texel centre `k + ½` along the major axis, where its centre line is at
/// `minor0 + (k + ½)·slope` across, and its depth and projected width are their values
/// at 0 plus `k + ½` times their slopes.
///
/// Each step is one sample of the strand's area within the texel-wide slab (its width
/// times `ratio`, the length along the strand per texel along the major axis), splatted
/// linearly over the two texels across whose centres surround it, as an anti-aliased
/// line is drawn (Wu 1991): every step deposits the same amount whatever the strand's
/// angle to the grid, so thin strands leave no comb, and a step writes two texels, not
/// four as a bilinear splat does. Where the strand is wider across than a texel its step
/// is split into samples spread over that extent.
#[derive(Clone, Copy, Debug)]
struct Line {
    x_major: bool,
    k0: i32,
    k1: i32,
    /// The rows of the face (inclusive) the steps may write to, in either pass.
    rows: (u16, u16),
    minor0: f32,
    slope: f32,
    depth0: f32,
    depth_slope: f32,
    width0: f32,
    width_slope: f32,
    ratio: f32,
    /// Half the strand's widest extent across, in texels.
    half_extent: f32,
}

impl Line {
    /// The steps of the line whose samples may write to rows `row0 .. row1`.
    #[inline]
    fn steps_in(&self, row0: i64, row1: i64) -> (i32, i32) {
        if !self.x_major {
            return (self.k0.max(row0 as i32), self.k1.min(row1 as i32 - 1));
        }
        if self.slope == 0.0 {
            return (self.k0, self.k1);
        }
        // Where the centre line is within the spread of the band's rows; a step more at
        // each end for rounding.
        let spread = self.half_extent + 2.5;
        let inv = 1.0 / self.slope;
        let ka = (row0 as f32 - spread - self.minor0) * inv - 0.5;
        let kb = (row1 as f32 + spread - self.minor0) * inv - 0.5;
        let (lo, hi) = (ka.min(kb), ka.max(kb));
        let lo = if lo > self.k0 as f32 { floor_i(lo) as i32 } else { self.k0 };
        let hi = if hi < self.k1 as f32 { ceil_i(hi) as i32 } else { self.k1 };
        (lo.max(self.k0), hi.min(self.k1))
    }

    /// Calls `sample(major, minor, mass, w)` for each sample of steps `k0 ..= k1`: its
    /// texel along the major axis, its position across (in texels), the area of strand it
    /// stands for (texels²) and its face-axis depth.
    #[inline(always)]
    fn samples(&self, k0: i32, k1: i32, mut sample: impl FnMut(i32, f32, f32, f32)) {
        // An exclusive range: `k0..=k1` carries an end flag through every step.
        for k in k0..k1.saturating_add(1) {
            let c = k as f32 + 0.5;
            let minor = self.minor0 + c * self.slope;
            let w = self.depth0 + c * self.depth_slope;
            // The strand's extent across the slab, and its area there.
            let extent = (self.width0 + c * self.width_slope).max(0.0) * self.ratio;
            // One call of `sample` for thin strands and wide ones, so that the closure (a
            // pass's per-sample work) is inlined here rather than called per sample.
            let (across, m) = if extent <= 1.0 {
                (1, extent)
            } else {
                let across = ceil(extent);
                (across, extent / across as f32)
            };
            for j in 0..across {
                let minor = if across == 1 { minor } else { minor + extent * ((j as f32 + 0.5) / across as f32 - 0.5) };
                sample(k, minor, m, w);
            }
        }
    }

    /// [`Line::samples`], with the steps of a line no wider across than a texel anywhere
    /// (its width is linear between its ends; most of the hair) taken in a loop of their
    /// own, one sample a step: on the standard groom a fifth less time for the depth
    /// pass, and a fifteenth for the coverage pass (which was slower with it while its
    /// per-sample work had a loop over the layers' bounds and saturating conversions).
    #[inline(always)]
    fn samples_thin_apart(&self, k0: i32, k1: i32, mut sample: impl FnMut(i32, f32, f32, f32)) {
        if 2.0 * self.half_extent <= 1.0 {
            for k in k0..k1.saturating_add(1) {
                let c = k as f32 + 0.5;
                let extent = (self.width0 + c * self.width_slope).max(0.0) * self.ratio;
                sample(k, self.minor0 + c * self.slope, extent, self.depth0 + c * self.depth_slope);
            }
        } else {
            self.samples(k0, k1, sample);
        }
    }
}

/// Walks a segment inside a face (clip coordinates, radii `ra`, `rb`) and calls
/// `splat(texel, weight, w)` for each texel its samples deposit coverage in: `weight` is
/// the coverage (texels² of strand over a texel² of map) and `w` the face-axis depth.
#[cfg(test)]
fn walk(raster: &Raster, a: Vec3, ra: f32, b: Vec3, rb: f32, mut splat: impl FnMut(usize, f32, f32)) {
    let res = raster.res as i64;
    let Some(line) = raster.line(raster.to_screen(a, ra), raster.to_screen(b, rb)) else { return };
    line.samples(line.k0, line.k1, |k, minor, mass, w| {
        let v = minor - 0.5;
        let m0 = floor_i(v);
        let f = v - m0 as f32;
        for (m, weight) in [(m0, 1.0 - f), (m0 + 1, f)] {
            if (0..res).contains(&m) {
                let (x, y) = if line.x_major { (i64::from(k), m) } else { (m, i64::from(k)) };
                splat((y * res + x) as usize, mass * weight, w);
            }
        }
    });
}

/// `⌈x⌉` for `x ≥ 0` (as a count), without a libm call.
#[inline]
fn ceil(x: f32) -> usize {
    let i = x as usize;
    i + usize::from((i as f32) < x)
}

/// `⌊x⌋` for finite `x` within ±2³¹, without a libm call.
#[inline]
fn floor_i(x: f32) -> i64 {
    let i = x as i64;
    i - i64::from((i as f32) > x)
}

/// `x` truncated towards zero, for the per-sample steps: one instruction on x86-64 (SSE2's
/// `cvttss2si`, which gives `i32::MIN` for NaN and anything out of range, where Rust's
/// saturating `as` adds compares and moves for those cases). Callers take a result
/// outside the map, as `i32::MIN` is, as nothing to draw; elsewhere `as` gives the same
/// for numbers in range.
#[inline(always)]
fn trunc_i32(x: f32) -> i32 {
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: SSE2 is part of every x86-64 target, so the intrinsics' one requirement,
        // that the CPU has the feature, always holds; they touch no memory.
        unsafe { std::arch::x86_64::_mm_cvttss_si32(std::arch::x86_64::_mm_set_ss(x)) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        x as i32
    }
}

/// `⌊x⌋` for the per-sample steps (see [`trunc_i32`]): exact for `x` within ±2³¹, and
/// outside the map otherwise.
#[inline(always)]
fn floor_sample(x: f32) -> i64 {
    let i = trunc_i32(x);
    i64::from(i) - i64::from((i as f32) > x)
}

/// `⌈x⌉` for finite `x` within ±2³¹, without a libm call.
#[inline]
fn ceil_i(x: f32) -> i64 {
    let i = x as i64;
    i + i64::from((i as f32) < x)
}

/// Rows of a face drawn by one task, a power of two: about enough that a band's maps (4
/// bytes a texel for the first depth, 4 a layer for coverage) fill a core's L2 cache, and
/// no more than [`MAX_BANDS`] bands a face.
fn band_rows(res: usize, layers: usize) -> usize {
    let row_bytes = res * 4 * (1 + layers);
    let rows = (BAND_BYTES / row_bytes.max(1)).max(res.div_ceil(MAX_BANDS)).max(1);
    // A power of two, so that a row's band is a shift: the next one up unless that is more
    // than half as many rows again.
    let up = rows.next_power_of_two();
    if up * 2 / 3 > rows {
        up / 2
    } else {
        up
    }
}

/// About how many bytes of maps a band covers.
const BAND_BYTES: usize = 256 << 10;
/// The most bands a face is drawn in.
const MAX_BANDS: usize = 64;
/// Strands per chunk when segments are binned in parallel: a few chunks per thread
/// balance the load when other work shares the cores, and none smaller than about 4096
/// segments.
fn bin_chunks(hair: &WorldStrands) -> usize {
    (rayon::current_num_threads() * 4).min(hair.segment_count().div_ceil(4096)).max(1)
}

/// Each band of each face that hair reaches (face, band, and its part of `maps`, `band_len`
/// values), for a pass to draw in parallel.
fn band_tasks<T: Send>(maps: &mut [Vec<T>; FACE_COUNT], band_len: usize) -> Vec<(usize, usize, &mut [T])> {
    maps.iter_mut()
        .enumerate()
        .flat_map(|(face, m)| m.chunks_mut(band_len).enumerate().map(move |(band, s)| (face, band, s)))
        .collect()
}

/// The texel (column, row) a sample at step `k`, `minor` across, lies in, if inside the
/// map; `X` says whether the steps are columns (an x-major line) or rows.
#[inline(always)]
fn centre<const X: bool>(res: i64, k: i32, minor: f32) -> Option<(i64, i64)> {
    let m = floor_sample(minor);
    (0..res).contains(&m).then(|| if X { (i64::from(k), m) } else { (m, i64::from(k)) })
}

/// Pass 1 for the band of rows `row0 .. row1`: the nearest depth of the samples of
/// `lines` in each of its texels. `map` holds the band's texels.
fn depth_band(res: i64, row0: i64, row1: i64, map: &mut [f32], lines: &[Line]) {
    for line in lines {
        if line.x_major {
            depth_line::<true>(res, row0, row1, map, line);
        } else {
            depth_line::<false>(res, row0, row1, map, line);
        }
    }
}

/// [`depth_band`] for one line, x-major (`X`) or not: the per-sample work specialised,
/// with no test of which it is.
#[inline(always)]
fn depth_line<const X: bool>(res: i64, row0: i64, row1: i64, map: &mut [f32], line: &Line) {
    let (k0, k1) = line.steps_in(row0, row1);
    line.samples_thin_apart(k0, k1, |k, minor, _, w| {
        let Some((x, y)) = centre::<X>(res, k, minor) else { return };
        if (row0..row1).contains(&y) {
            let d = &mut map[((y - row0) * res + x) as usize];
            *d = d.min(w);
        }
    });
}

/// Pass 2 for the band of rows `row0 .. row1`: each sample's coverage, splatted linearly
/// over the two texels across that surround it, in its layer behind the first depth of
/// the texel it lies in (`d0`, the face's). `map` holds the band's texels' layers.
#[allow(clippy::too_many_arguments)]
fn coverage_band(
    res: i64,
    layers: usize,
    bounds: &[f32],
    d0: &[f32],
    row0: i64,
    row1: i64,
    map: &mut [u32],
    lines: &[Line],
) {
    // The layers' inner bounds in an array of fixed length, padded with NaN (which no
    // depth, not even an infinite one, is at or behind): a sample's layer is then a count
    // over a loop whose trip count the compiler knows and unrolls, three compares for the
    // default four layers.
    let mut inner = [f32::NAN; MAX_LAYERS as usize - 1];
    for (i, &b) in inner.iter_mut().zip(&bounds[1..layers]) {
        *i = b;
    }
    for line in lines {
        match (line.x_major, layers <= 4) {
            (true, true) => coverage_line::<true, 3>(res, layers, &inner, d0, row0, row1, map, line),
            (false, true) => coverage_line::<false, 3>(res, layers, &inner, d0, row0, row1, map, line),
            (true, false) => {
                coverage_line::<true, { MAX_LAYERS as usize - 1 }>(res, layers, &inner, d0, row0, row1, map, line)
            }
            (false, false) => {
                coverage_line::<false, { MAX_LAYERS as usize - 1 }>(res, layers, &inner, d0, row0, row1, map, line)
            }
        }
    }
}

/// [`coverage_band`] for one line, x-major (`X`) or not, with the first `INNER` of the
/// layers' inner bounds `inner` counted to choose a sample's layer.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn coverage_line<const X: bool, const INNER: usize>(
    res: i64,
    layers: usize,
    inner: &[f32; MAX_LAYERS as usize - 1],
    d0: &[f32],
    row0: i64,
    row1: i64,
    map: &mut [u32],
    line: &Line,
) {
    let (k0, k1) = line.steps_in(row0, row1);
    line.samples_thin_apart(k0, k1, |k, minor, mass, w| {
        // The layer is chosen once per sample, behind the first depth of the texel the
        // sample lies in (which the sample itself wrote to in the first pass, so it is
        // never behind the sample), and both its texels get its coverage in that layer.
        let Some((x, y)) = centre::<X>(res, k, minor) else { return };
        let Some(&first) = d0.get((y * res + x) as usize) else { return };
        let delta = w - first;
        let layer = inner_bounds_before(&inner[..INNER], delta);
        let q = mass * COVERAGE_SCALE;
        let v = minor - 0.5;
        let m0 = floor_sample(v);
        let f = v - m0 as f32;
        // The two texels written out rather than looped over.
        let mut splat = |m: i64, weight: f32| {
            let (x, y) = if X { (i64::from(k), m) } else { (m, i64::from(k)) };
            if (0..res).contains(&m) && (row0..row1).contains(&y) {
                let c = &mut map[((y - row0) * res + x) as usize * layers + layer];
                // A sample's mass is at most a texel² (see `Line::samples`), so the
                // rounded fixed-point value is within 0 ..= 2²⁰ and truncates exactly.
                *c = c.saturating_add(trunc_i32(q * weight + 0.5) as u32);
            }
        };
        splat(m0, 1.0 - f);
        splat(m0 + 1, f);
    });
}

/// One chunk's segments, clipped to each face they cross and set up as lines, in every
/// band of their face whose rows they reach.
struct Bins {
    /// Face-major, `bands` a face.
    lines: Vec<Vec<Line>>,
    /// Which faces some segment was clipped to, whether or not it has steps in the map:
    /// those are the faces that get maps.
    reached: [bool; FACE_COUNT],
    bands: usize,
    /// `log2` of the rows in a band.
    shift: u32,
}

impl Bins {
    fn new(bands: usize, rows: usize) -> Bins {
        Bins {
            lines: vec![Vec::new(); FACE_COUNT * bands],
            reached: [false; FACE_COUNT],
            bands,
            shift: rows.trailing_zeros(),
        }
    }

    /// A segment's part in face `face`, from `a` to `b` in its screen space.
    #[inline]
    fn add(&mut self, raster: &Raster, face: usize, a: Screen, b: Screen) {
        self.reached[face] = true;
        let Some(line) = raster.line(a, b) else { return };
        let (first, last) = (usize::from(line.rows.0) >> self.shift, usize::from(line.rows.1) >> self.shift);
        for band in first..=last.min(self.bands - 1) {
            self.lines[face * self.bands + band].push(line);
        }
    }
}

impl LightMaps {
    fn render(light: Vec3, options: &DeepOpacityOptions, hair: &WorldStrands, hair_bounds: (Vec3, Vec3)) -> LightMaps {
        let mut passes = [0.0; PASSES];
        let mut clock = Instant::now();
        let mut lap = |pass: usize| {
            passes[pass] = clock.elapsed().as_secs_f64();
            clock = Instant::now();
        };
        let res = options.resolution as usize;
        let layers = options.layers as usize;
        let near = near_depth(light);
        // The hair's depth extent from this light (`lo` to `hi`) sets the layers' scale.
        let (view, (lo, hi)) = View::fit(hair, hair_bounds, light, options.resolution, options.filter, near);
        let raster = Raster { res, near, view };
        let extent = if hi >= lo { hi - lo } else { 0.0 };
        let first = (options.layer_thickness * extent).max(1e-6 * (1.0 + hi));
        let bounds: Vec<f32> = (0..=layers).map(|k| first * ((1u64 << k) - 1) as f32).collect();

        // Every point projected once into the face it lies in: most segments have both
        // ends in one face and need no clipping or division of their own, in any pass.
        let projected: Vec<Option<Screen>> =
            hair.points.par_iter().with_min_len(4096).map(|p| raster.project(p.truncate() - light, p.w)).collect();

        // Each face is drawn in bands of rows, one task per band writing only its own rows
        // of the finished maps. Nothing is drawn into per-chunk maps that would have to be
        // allocated, zeroed and merged; a band's rows stay in cache while it is drawn,
        // where hair in strand order jumps across the whole face; and each texel is still
        // the minimum or the integer sum of the same samples whichever task drew them, so
        // the maps do not depend on the thread count. Both passes step the lines again
        // rather than reading recorded samples: a step costs less than storing it (the
        // face demo's lights have 5 and 8 million), and it needs no memory.
        let rows = band_rows(res, layers);
        let bands = res.div_ceil(rows);
        lap(0);
        // 0. Which segments reach which band, clipped to the faces they cross.
        let chunks = bin_chunks(hair);
        let bins: Vec<Bins> = hair
            .strands
            .par_chunks(hair.strands.len().div_ceil(chunks).max(1))
            .map(|chunk| {
                let mut bins = Bins::new(bands, rows);
                for strand in chunk {
                    let at = |i: usize| {
                        let p = hair.points[i];
                        (p.truncate() - light, p.w, projected[i])
                    };
                    let mut a = at(strand.start as usize);
                    for i in strand.start as usize + 1..strand.end as usize {
                        let b = at(i);
                        raster.faces(a, b, |face, pa, pb| bins.add(&raster, face, pa, pb));
                        a = b;
                    }
                }
                bins
            })
            .collect();
        let reached: [bool; FACE_COUNT] = std::array::from_fn(|f| bins.iter().any(|b| b.reached[f]));
        lap(1);
        let band_texels = rows * res;
        let r = res as i64;
        let band_of = |band: usize| {
            let row0 = (band * rows) as i64;
            (row0, (row0 + rows as i64).min(r))
        };

        // 1. The nearest depth of the hair's samples per texel.
        let mut depth: [Vec<f32>; FACE_COUNT] =
            std::array::from_fn(|f| if reached[f] { vec![f32::INFINITY; res * res] } else { Vec::new() });
        band_tasks(&mut depth, band_texels).into_par_iter().for_each(|(face, band, map)| {
            let (row0, row1) = band_of(band);
            for b in &bins {
                depth_band(r, row0, row1, map, &b.lines[face * bands + band]);
            }
        });
        lap(2);

        // 2. Coverage per layer behind that depth, in fixed point.
        let mut coverage: [Vec<u32>; FACE_COUNT] =
            std::array::from_fn(|f| if reached[f] { vec![0; res * res * layers] } else { Vec::new() });
        band_tasks(&mut coverage, band_texels * layers).into_par_iter().for_each(|(face, band, map)| {
            let (row0, row1) = band_of(band);
            let d0 = &depth[face];
            for b in &bins {
                coverage_band(r, layers, &bounds, d0, row0, row1, map, &b.lines[face * bands + band]);
            }
        });
        lap(3);
        drop(bins);

        // Finished: optical depth of the layers up to each one.
        let scale = options.absorption / COVERAGE_SCALE;
        let mut coverage = coverage.into_iter();
        let faces = depth.map(|d| {
            let mut c = coverage.next().unwrap_or_default();
            // In place: each texel's sums written over its coverage as `f32` bits, then the
            // buffer taken as `f32`s (a collect that reuses the allocation), so that no
            // second map of a face is allocated and faulted in.
            c.par_chunks_mut(layers).with_min_len(4096).for_each(|texel| {
                let mut sum = 0u64;
                for c in texel {
                    sum += u64::from(*c);
                    *c = (sum as f32 * scale).to_bits();
                }
            });
            let opacity: Vec<f32> = c.into_iter().map(f32::from_bits).collect();
            FaceMaps { depth: if opacity.is_empty() { Vec::new() } else { d }, opacity }
        });
        lap(4);
        LightMaps { light, near, view, bounds, faces, passes }
    }

    /// Optical depth in front of `delta` behind the first hair, for a texel (or a
    /// filtered mix of texels) whose layers up to each one hold `cum`, less `own` of the
    /// layer `delta` falls in (the point's own strand, spread over that layer).
    #[inline]
    fn optical_depth(&self, cum: &[f32], delta: f32, own: f32) -> f32 {
        let layers = cum.len();
        if delta <= 0.0 {
            return 0.0;
        }
        let b = &self.bounds;
        if delta >= b[layers] {
            let before = if layers == 1 { 0.0 } else { cum[layers - 2] };
            return before + (cum[layers - 1] - before - own).max(0.0);
        }
        let k = layer_of(b, delta);
        let before = if k == 0 { 0.0 } else { cum[k - 1] };
        let f = ((delta - b[k]) / (b[k + 1] - b[k])).clamp(0.0, 1.0);
        before + f * (cum[k] - before - own).max(0.0)
    }

    /// The visibility of `point`; for a point on a strand of `radius` (0 for anything
    /// else), `own` is the share of the strand's projected diameter in texels that its
    /// own coverage adds to the filtered maps at its centre line ([`self_overlap`]).
    fn visibility(&self, point: Vec3, radius: f32, own: f32, options: &DeepOpacityOptions) -> f32 {
        let d = point - self.light;
        let face_index = self.view.face(d);
        let c = self.view.clip(face_index, d);
        if !(c.is_finite() && c.z > self.near) {
            return 1.0;
        }
        let face = &self.faces[face_index];
        if face.depth.is_empty() {
            return 1.0;
        }
        let res = options.resolution as usize;
        let layers = options.layers as usize;
        let half = 0.5 * options.resolution as f32;
        let iw = 1.0 / c.z;
        let (sx, sy) = ((c.x * iw + 1.0) * half, (c.y * iw + 1.0) * half);
        // A separable tent of radius `filter` over the texel centres around the point.
        let r = options.filter;
        let span = |s: f32| {
            let lo = ceil_i(s - r - 0.5).max(0);
            let hi = floor_i(s + r - 0.5).min(res as i64 - 1);
            (lo, hi)
        };
        let ((x_lo, x_hi), (y_lo, y_hi)) = (span(sx), span(sy));
        if x_hi < x_lo || y_hi < y_lo {
            return 1.0;
        }
        let (x_lo, x_hi, y_lo, y_hi) = (x_lo as usize, x_hi as usize, y_lo as usize, y_hi as usize);
        // The tent-weighted mean of the first hair depth (over texels that have one) and
        // of each layer's coverage, then one lookup in that mixed profile. Mixing depths
        // rather than looking each texel up with its own keeps a point on the lit side of
        // a slope lit: its neighbours' first depths lie nearer and farther along the slope
        // and average to about its own, where each on its own would put the point behind
        // the hair of the nearer ones.
        // The columns' weights once, not once a row; a product by 1/r, not a division, per
        // weight (every strand point looks up every light here).
        let inv_r = 1.0 / r;
        let mut wxs = [0.0f32; 2 * MAX_FILTER as usize + 2];
        for (x, wx) in (x_lo..=x_hi).zip(wxs.iter_mut()) {
            *wx = 1.0 - (x as f32 + 0.5 - sx).abs() * inv_r;
        }
        let taps = Taps { face, res, layers, xs: (x_lo, x_hi), ys: (y_lo, y_hi), wxs: &wxs[..=x_hi - x_lo], sy, inv_r };
        let mut cum = [0.0f32; MAX_LAYERS as usize];
        let cum = &mut cum[..layers];
        // Four layers (the default) are summed in the lanes of a vector, in registers: with
        // the layers' sums in an array the loop kept them in memory, a store and a load a
        // texel on the path from one texel to the next.
        let (depth, with_depth, total) = if layers == 4 {
            let (d, wd, t, c) = taps.gather(Vec4::ZERO, |c, texel, k| c + Vec4::from_slice(texel) * k);
            cum.copy_from_slice(&c.to_array());
            (d, wd, t)
        } else {
            let mut sums = [0.0f32; MAX_LAYERS as usize];
            let (d, wd, t, c) = taps.gather(&mut sums, |c, texel, k| {
                for (c, &o) in c.iter_mut().zip(texel) {
                    *c += k * o;
                }
                c
            });
            cum.copy_from_slice(&c[..layers]);
            (d, wd, t)
        };
        if with_depth <= 0.0 {
            return 1.0;
        }
        for c in cum.iter_mut() {
            *c /= total;
        }
        let d0 = depth / with_depth;
        // The strand's own samples lie at its own depth, in the layer the point falls in,
        // where the linear profile spreads them over the layer's thickness: a point would
        // be shadowed by part of its own fibre, the more so the finer the maps. The shading
        // model already has the fibre's own shadow, so its expected share of the filtered
        // coverage (its projected diameter in texels, times the filter's overlap with its
        // own splat) is left out of that layer.
        let own = options.absorption * own * (radius * iw * 2.0 * half * self.view.zoom()).min(MAX_WIDTH_TEXELS);
        let tau = self.optical_depth(cum, c.z - d0 * (1.0 + options.depth_bias), own);
        (-tau).exp().clamp(0.0, 1.0)
    }
}

/// The texels a lookup's tent filter covers in one face: columns `xs` and rows `ys`
/// (inclusive), the columns' weights `wxs`, and the point's row coordinate `sy`.
struct Taps<'a> {
    face: &'a FaceMaps,
    res: usize,
    layers: usize,
    xs: (usize, usize),
    ys: (usize, usize),
    wxs: &'a [f32],
    sy: f32,
    inv_r: f32,
}

impl Taps<'_> {
    /// The tent-weighted sums of the first depth (over texels that have one), of the
    /// weights of those texels and of all the weights, and `add`'s fold of each texel's
    /// layers with its weight, starting from `sums`.
    #[inline(always)]
    fn gather<A>(&self, mut sums: A, add: impl Fn(A, &[f32], f32) -> A) -> (f32, f32, f32, A) {
        let (mut depth, mut with_depth, mut total) = (0.0f32, 0.0f32, 0.0f32);
        for y in self.ys.0..=self.ys.1 {
            let wy = 1.0 - (y as f32 + 0.5 - self.sy).abs() * self.inv_r;
            if wy <= 0.0 {
                continue;
            }
            let row = y * self.res;
            for (x, &wx) in (self.xs.0..=self.xs.1).zip(self.wxs) {
                if wx <= 0.0 {
                    continue;
                }
                let k = wx * wy;
                let t = row + x;
                total += k;
                let d0 = self.face.depth[t];
                if d0.is_finite() {
                    depth += k * d0;
                    with_depth += k;
                }
                // A texel without a first depth of its own may still hold coverage that
                // spilled from its neighbours' samples.
                sums = add(sums, &self.face.opacity[t * self.layers..(t + 1) * self.layers], k);
            }
        }
        (depth, with_depth, total, sums)
    }
}

/// The provider: one light's maps per light, in the render's light order.
pub struct DeepOpacityMaps {
    lights: Vec<LightMaps>,
    options: DeepOpacityOptions,
    /// [`self_overlap`] of the options' filter.
    own: f32,
    segments: usize,
    build_seconds: f64,
}

impl fmt::Debug for DeepOpacityMaps {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("DeepOpacityMaps")
            .field("lights", &self.lights.len())
            .field("options", &self.options)
            .field("segments", &self.segments)
            .field("build_seconds", &self.build_seconds)
            .finish()
    }
}

impl DeepOpacityMaps {
    /// Renders the maps of every light from the strands of `occluders` (each curve set
    /// with its world-from-object matrix).
    pub fn build(
        lights: &[PointLight],
        occluders: &[(Arc<CurveSet>, Mat4)],
        options: DeepOpacityOptions,
    ) -> Result<DeepOpacityMaps> {
        let start = Instant::now();
        options.check()?;
        if let Some((i, l)) = lights.iter().enumerate().find(|(_, l)| !l.position.as_vec3().is_finite()) {
            return Err(EngineError::InvalidScene(format!(
                "deep-opacity: light {i} is at {}, which is not a finite f32 position",
                l.position
            )));
        }
        // The finished maps of the faces hair reaches (at most six per light), plus one
        // light's bins while it is drawn: a line per segment and face it crosses, in the
        // band or two its rows reach (three a point leaves room for strands near a light
        // that cross more).
        let res = f64::from(options.resolution);
        let per_light = 6.0 * res * res * 4.0 * (1.0 + f64::from(options.layers));
        let points: usize = occluders.iter().map(|(c, _)| c.points.len()).sum();
        // Every light's bins at once: the lights are drawn side by side.
        let bins = lights.len() as f64 * points as f64 * 3.0 * std::mem::size_of::<Line>() as f64;
        budget::check("deep-opacity maps", per_light * lights.len() as f64 + bins, "lower `resolution` or `layers`")?;
        let hair = WorldStrands::new(occluders, "deep-opacity")?;
        let bounds = View::bounds(&hair);
        // The lights side by side, each drawn in parallel itself: a light's passes end
        // with a band or two on one core (the bands' lines differ in number), which the
        // other light's work fills. On the face demo's two lights the shadows went from
        // 154–157 to 146–148 ms. Each light's maps are the same as drawn alone.
        let maps =
            lights.par_iter().map(|l| LightMaps::render(l.position.as_vec3(), &options, &hair, bounds)).collect();
        Ok(DeepOpacityMaps {
            lights: maps,
            own: self_overlap(options.filter),
            options,
            segments: hair.segment_count(),
            build_seconds: start.elapsed().as_secs_f64(),
        })
    }

    pub fn options(&self) -> &DeepOpacityOptions {
        &self.options
    }

    /// How many lights it was built for.
    pub fn light_count(&self) -> usize {
        self.lights.len()
    }

    /// Strand segments drawn (for each light).
    pub fn segment_count(&self) -> usize {
        self.segments
    }

    /// Wall seconds [`DeepOpacityMaps::build`] took, all lights together.
    pub fn build_seconds(&self) -> f64 {
        self.build_seconds
    }

    /// Wall seconds of each part of the build (named by [`PASS_NAMES`]), summed over the
    /// lights, for benchmarks that say where the build's time goes. The lights are drawn
    /// side by side, so with more than one the parts add up to more than the build.
    pub fn pass_seconds(&self) -> [f64; PASSES] {
        let mut sum = [0.0; PASSES];
        for l in &self.lights {
            sum.iter_mut().zip(&l.passes).for_each(|(s, p)| *s += p);
        }
        sum
    }

    /// The layers' bounds behind the first hair depth for light `light`, in world units
    /// of face-axis depth: `layers + 1` values from 0.
    pub fn layer_bounds(&self, light: usize) -> Option<&[f32]> {
        self.lights.get(light).map(|l| l.bounds.as_slice())
    }

    /// Face `face` of light `light` (empty maps where no hair reached it) and its
    /// world-to-clip matrix. Panics if `light` or `face` is out of range.
    pub fn face(&self, light: usize, face: usize) -> (&FaceMaps, Mat4) {
        let l = &self.lights[light];
        (&l.faces[face], l.view.view_projection(face, l.light, l.near))
    }
}

impl ShadowProvider for DeepOpacityMaps {
    /// See the crate docs; a light index out of range is lit.
    fn visibility(&self, light: usize, point: Vec3) -> f32 {
        self.lights.get(light).map_or(1.0, |l| l.visibility(point, 0.0, 0.0, &self.options))
    }
    /// As [`ShadowProvider::visibility`], less the strand's own expected coverage.
    fn strand_visibility(&self, light: usize, point: Vec3, radius: f32) -> f32 {
        let radius = if radius.is_finite() { radius.max(0.0) } else { 0.0 };
        self.lights.get(light).map_or(1.0, |l| l.visibility(point, radius, self.own, &self.options))
    }
    fn build_parts(&self) -> Vec<(&'static str, f64)> {
        PASS_NAMES.into_iter().zip(self.pass_seconds()).collect()
    }
}

/// What a straight strand's own linear splats across add to the lookup's tent filter of radius
/// `r` at its centre line, per texel of its projected diameter: across the strand the
/// splats give each texel column `hat(u)` of it (`u` the column centre's offset from the
/// line, in texels), and the lookup weighs the columns by `tent_r(u)`, so the share is
/// `Σ tent_r(u) hat(u) / Σ tent_r(u)`, averaged here over where the line falls in its
/// texel. Along the strand both filters sum to the same constant, which cancels. (For a
/// strand at an angle to the grid the share differs a little; this is its mean.)
pub(crate) fn self_overlap(r: f32) -> f32 {
    const STEPS: usize = 64;
    let mut sum = 0.0f64;
    for s in 0..STEPS {
        let f = (s as f64 + 0.5) / STEPS as f64;
        let (mut num, mut den) = (0.0f64, 0.0f64);
        let reach = r.ceil() as i64 + 1;
        for i in -reach..=reach {
            let u = i as f64 + 0.5 - f;
            let tent = (1.0 - u.abs() / f64::from(r)).max(0.0);
            let hat = (1.0 - u.abs()).max(0.0);
            num += tent * hat;
            den += tent;
        }
        sum += if den > 0.0 { num / den } else { 0.0 };
    }
    (sum / STEPS as f64) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layers_double_in_thickness_and_the_last_takes_the_rest() {
        let bounds = [0.0, 1.0, 3.0, 7.0, 15.0];
        assert_eq!(layer_of(&bounds, 0.0), 0);
        assert_eq!(layer_of(&bounds, 0.99), 0);
        assert_eq!(layer_of(&bounds, 1.0), 1);
        assert_eq!(layer_of(&bounds, 6.0), 2);
        assert_eq!(layer_of(&bounds, 7.5), 3);
        assert_eq!(layer_of(&bounds, 1e9), 3);
        assert_eq!(layer_of(&[0.0, 1.0], 5.0), 0);
    }

    #[test]
    fn lines_deposit_a_strands_coverage_whatever_its_angle() {
        // A strand of width 0.25 texels, 32 texels long, across the map at several angles
        // (some steeper than 45°, some shifted off the texel grid) deposits length × width
        // in total: each step its width times the length per step, the whole strand's to
        // within a step.
        let raster = Raster { res: 64, near: 1e-4, view: View::Cube };
        for angle in [0.0f32, 0.1, 0.4, 0.785, 1.2, 2.0, -0.7] {
            for shift in [0.0f32, 0.013, 0.37] {
                let (c, s) = (angle.cos(), angle.sin());
                let o = Vec3::new(shift / 32.0, 0.5 * shift / 32.0, 0.0);
                let (a, b) = (Vec3::new(-0.5 * c, -0.5 * s, 1.0) + o, Vec3::new(0.5 * c, 0.5 * s, 1.0) + o);
                let r = 0.25 / 64.0; // diameter 2r·32 = 0.25 texels
                let mut total = 0.0f64;
                walk(&raster, a, r, b, r, |_, weight, w| {
                    assert!((w - 1.0).abs() < 1e-6);
                    total += f64::from(weight);
                });
                let expected = 32.0 * 0.25;
                let step = 0.25 / f64::from(c.abs().max(s.abs()));
                assert!((total - expected).abs() <= step + 1e-4, "angle {angle}, shift {shift}: {total} vs {expected}");
            }
        }
        // Wider than a texel across: spread over the extent, the same area.
        let mut rows = std::collections::BTreeSet::new();
        let mut total = 0.0f64;
        walk(&raster, Vec3::new(-0.5, 0.01, 1.0), 3.0 / 64.0, Vec3::new(0.5, 0.01, 1.0), 3.0 / 64.0, |t, weight, _| {
            rows.insert(t / 64);
            total += f64::from(weight);
        });
        assert!((total - 32.0 * 3.0).abs() < 1e-3, "{total}");
        assert!(rows.len() >= 4, "{rows:?}");
    }

    #[test]
    fn the_maps_are_the_same_on_any_number_of_threads() {
        // Strands of 8 to 40 texels a segment around a ball, lit from outside (one fitted
        // frustum) and from inside the hair (the cube): every texel holds the same bits
        // on one thread, two, three and five.
        let mut c = CurveSet::default();
        let mut seed = 7u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        };
        for _ in 0..600 {
            let d = Vec3::new(next(), next(), next()).normalize_or(Vec3::Y);
            let bend = Vec3::new(next(), next(), next()) * 0.3;
            c.strand_starts.push(c.points.len() as u32);
            c.strand_colours.push([1.0; 4]);
            for k in 0..12 {
                let t = k as f32 / 11.0;
                c.points.push((d * (1.0 + 0.6 * t) + bend * t * t, 0.003));
            }
        }
        let hair = WorldStrands::new(&[(Arc::new(c), Mat4::IDENTITY)], "test").unwrap();
        let options = DeepOpacityOptions { resolution: 96, ..DeepOpacityOptions::default() };
        for light in [Vec3::new(0.4, 6.0, 0.8), Vec3::new(0.1, 0.2, -0.3)] {
            let render = |threads: usize| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                pool.install(|| LightMaps::render(light, &options, &hair, View::bounds(&hair)))
            };
            let full = render(1);
            let bits = |m: &LightMaps| {
                m.faces
                    .iter()
                    .map(|f| f.depth.iter().chain(&f.opacity).map(|x| x.to_bits()).collect::<Vec<_>>())
                    .collect::<Vec<_>>()
            };
            let drawn: usize = full.faces.iter().map(|f| f.opacity.iter().filter(|&&o| o > 0.0).count()).sum();
            assert!(drawn > 500, "light {light}: only {drawn} texel layers drawn");
            for threads in [2, 3, 5] {
                assert!(bits(&render(threads)) == bits(&full), "light {light}: {threads} threads");
            }
        }
    }
}
