//! Building one light's maps from world-space strands (the two passes), and looking
//! points up in them.

use std::fmt;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

use grsh_engine::budget;
use grsh_engine::cube_faces::{
    clip_coords, clip_segment, dominant_face, near_depth, view_projection, WorldStrands, FACE_COUNT,
};
use grsh_engine::glam::{Mat4, Vec3, Vec4};
use grsh_engine::{CurveSet, EngineError, PointLight, Result, ShadowProvider};
use rayon::prelude::*;

use crate::{DeepOpacityOptions, MAX_LAYERS, MAX_WIDTH_TEXELS};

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
/// took 210 ms as cube faces, 323 ms at 2×, 489 ms at 3× and 1.5 s at 4× (where the
/// samples overflow what the bins record, and both passes walk the segments again); the
/// Mitsuba swatch (`tests/pbr_reference.rs`, 16 samples) was 0.242, 0.236 and 0.233 from
/// the reference at 2×, 3× and 4×.
const MAX_ZOOM: f32 = 3.0;

impl View {
    /// The view of `hair` from a light at `light`, for maps of `resolution` texels a
    /// side looked up with a tent of `filter` texels (kept free at a fitted frustum's
    /// edges): one frustum around the hair where the light lies outside its bounds and
    /// the hair fits in less than a cube face's 90°, six faces otherwise.
    fn fit(hair: &WorldStrands, light: Vec3, resolution: u32, filter: f32, near: f32) -> View {
        // The hair's bounds, radii included.
        let (lo, hi) = hair
            .points
            .par_iter()
            .with_min_len(4096)
            .map(|p| (p.truncate() - Vec3::splat(p.w), p.truncate() + Vec3::splat(p.w)))
            .reduce(|| (Vec3::INFINITY, Vec3::NEG_INFINITY), |a, b| (a.0.min(b.0), a.1.max(b.1)));
        if !(lo.is_finite() && hi.is_finite()) {
            return View::Cube;
        }
        let centre = 0.5 * (lo + hi);
        let axis = (centre - light).normalize_or_zero();
        // A light inside the bounds (or at their centre) looks every way.
        let inside = light.cmpge(lo).all() && light.cmple(hi).all();
        if inside || axis == Vec3::ZERO {
            return View::Cube;
        }
        let helper = if axis.y.abs() < 0.9 { Vec3::Y } else { Vec3::X };
        let right = axis.cross(helper).normalize();
        let up = right.cross(axis);
        // The half-angle's tangent that holds every point, sphere around it included.
        let t = hair
            .points
            .par_iter()
            .with_min_len(4096)
            .map(|p| {
                let d = p.truncate() - light;
                let z = axis.dot(d) - p.w;
                // Behind the light's near plane, or not a number: no frustum holds it.
                if z.is_nan() || z <= near {
                    return f32::INFINITY;
                }
                (right.dot(d).abs().max(up.dot(d).abs()) + p.w) / z
            })
            .reduce(|| 0.0, f32::max);
        // Room at the edges for the lookup filter and the splats, then the zoom's limit.
        let margin = 1.0 + 2.0 * (filter + 2.0) / resolution as f32;
        let t = (t * margin).max(1.0 / MAX_ZOOM);
        if !(t.is_finite() && t < 1.0) {
            return View::Cube;
        }
        View::Fitted { right: right / t, up: up / t, axis, zoom: 1.0 / t }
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
}

/// Which layer a sample `delta` behind the first hair depth adds to: the last one also
/// takes everything deeper than the bounds.
/// The bounds increase, so the layer is the number of inner bounds at or before `delta`,
/// counted without branches: samples' layers follow no pattern a branch predictor could
/// learn. A NaN `delta` is in layer 0.
#[inline]
fn layer_of(bounds: &[f32], delta: f32) -> usize {
    let layers = bounds.len() - 1;
    bounds[1..layers].iter().map(|&b| usize::from(delta >= b)).sum()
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

    /// Walks a segment inside a face (clip coordinates) with one sample per texel of its
    /// projected length, split across its projected width where that exceeds a texel, and
    /// calls `splat(texel, weight, w)` for each of the (up to) four texels each sample's
    /// bilinear footprint touches inside the map: `weight` is the coverage it gives that
    /// texel (texels² of strand over a texel² of map) and `w` the sample's face-axis depth.
    #[cfg(test)]
    fn walk(&self, a: Vec3, ra: f32, b: Vec3, rb: f32, mut splat: impl FnMut(usize, f32, f32)) {
        let res = self.res;
        self.samples(self.to_screen(a, ra), self.to_screen(b, rb), |sx, sy, mass, w| {
            let (t, k) = bilinear(res, sx, sy);
            for i in 0..4 {
                if k[i] > 0.0 {
                    splat(t[i], mass * k[i], w);
                }
            }
        });
    }

    /// At least as many samples as [`Raster::samples`] gives the segment from `a` to `b`.
    #[inline]
    fn sample_count(&self, a: Screen, b: Screen) -> usize {
        let (dx, dy) = (b.x - a.x, b.y - a.y);
        let len = (dx * dx + dy * dy).sqrt();
        if !(len.is_finite() && len > 0.0) {
            return 0;
        }
        // The width along the segment lies between its ends' (clamped), or is the widest.
        let width = if a.width <= MAX_WIDTH_TEXELS && b.width <= MAX_WIDTH_TEXELS {
            a.width.max(b.width)
        } else {
            MAX_WIDTH_TEXELS
        };
        ceil(len).clamp(1, 4 * self.res) * ceil(width.max(1.0))
    }

    /// The samples of a segment inside a face (screen space): one per texel of its
    /// projected length, split across its projected width where that exceeds a texel;
    /// `sample(sx, sy, mass, w)` gets each one's screen position (in texels), the area of
    /// strand it stands for (texels²) and its face-axis depth.
    #[inline]
    fn samples(&self, a: Screen, b: Screen, mut sample: impl FnMut(f32, f32, f32, f32)) {
        let (xa, ya, xb, yb) = (a.x, a.y, b.x, b.y);
        let (dx, dy) = (xb - xa, yb - ya);
        let len = (dx * dx + dy * dy).sqrt();
        if !(len.is_finite() && len > 0.0) {
            // Pointing straight at the light: it covers about its own cross-section, which
            // its neighbours along the strand already account for.
            return;
        }
        // Bounded so that a segment across a whole face costs at most a few faces' worth.
        let steps = ceil(len).clamp(1, 4 * self.res);
        let inv = 1.0 / steps as f32;
        let step = len * inv;
        // One call of `sample` in all, so that the closure (the bins' recording, the
        // passes' drawing) is inlined here; strands thinner than a texel take the same
        // loop with one sample across (a loop of their own kept the closure a function
        // called per sample, for no time measurably saved).
        let (nx, ny) = (-dy / len, dx / len);
        for i in 0..steps {
            let t = (i as f32 + 0.5) * inv;
            // Depth and width linear along the segment rather than perspective-correct:
            // segments are short beside their distance, and it saves a division per sample.
            let width = (a.width + t * (b.width - a.width)).min(MAX_WIDTH_TEXELS);
            let (sx, sy) = (xa + t * dx, ya + t * dy);
            let w = a.w + t * (b.w - a.w);
            // Wider than a texel: spread across the strand so that no texel gets more than
            // its share. One call of `sample` for both cases, so that it is inlined once.
            let (across, m) = if width <= 1.0 {
                (1, step * width)
            } else {
                let across = ceil(width);
                (across, step * width / across as f32)
            };
            for j in 0..across {
                let (x, y) = if across == 1 {
                    (sx, sy)
                } else {
                    let o = width * ((j as f32 + 0.5) / across as f32 - 0.5);
                    (sx + o * nx, sy + o * ny)
                };
                sample(x, y, m, w);
            }
        }
    }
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

/// `⌈x⌉` for finite `x` within ±2³¹, without a libm call.
#[inline]
fn ceil_i(x: f32) -> i64 {
    let i = x as i64;
    i + i64::from((i as f32) < x)
}

/// `⌊x⌋` for `x ≥ −64`; below that, some value below −63, which the callers treat as
/// outside the map. Without a libm call: the rasteriser calls it for every sample.
#[inline]
fn floor(x: f32) -> i64 {
    (x + 64.0) as i64 - 64
}

/// The texel holding screen position `(sx, sy)`, if inside the map.
#[inline]
fn nearest(res: usize, sx: f32, sy: f32) -> Option<usize> {
    let (x, y) = (floor(sx), floor(sy));
    let r = res as i64;
    ((0..r).contains(&x) && (0..r).contains(&y)).then(|| (y * r + x) as usize)
}

/// The four texels whose centres surround screen position `(sx, sy)` and their bilinear
/// weights; a texel outside the map has weight 0 (and index 0). The passes work these out
/// once per sample in [`Sample::new`]; the tests walk segments with it.
#[cfg(test)]
fn bilinear(res: usize, sx: f32, sy: f32) -> ([usize; 4], [f32; 4]) {
    let (u, v) = (sx - 0.5, sy - 0.5);
    let (x0, y0) = (floor(u), floor(v));
    let (fu, fv) = (u - x0 as f32, v - y0 as f32);
    let (gu, gv) = (1.0 - fu, 1.0 - fv);
    let r = res as i64;
    if x0 >= 0 && y0 >= 0 && x0 + 1 < r && y0 + 1 < r {
        let t = (y0 * r + x0) as usize;
        return ([t, t + 1, t + res, t + res + 1], [gu * gv, fu * gv, gu * fv, fu * fv]);
    }
    let mut out = ([0; 4], [0.0; 4]);
    for (i, (x, y, k)) in [(x0, y0, gu * gv), (x0 + 1, y0, fu * gv), (x0, y0 + 1, gu * fv), (x0 + 1, y0 + 1, fu * fv)]
        .into_iter()
        .enumerate()
    {
        if (0..r).contains(&x) && (0..r).contains(&y) {
            out.0[i] = (y * r + x) as usize;
            out.1[i] = k;
        }
    }
    out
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
/// The most bands a segment's part is binned into one by one; one that spans more goes to
/// its face's list of wide parts, which every band of the face walks, so that the bins
/// hold at most this many entries per face a segment reaches.
const MAX_BANDS_PER_PART: usize = 2;
/// Parts with at most this many samples are binned as their samples, drawn once and read
/// by both passes; longer ones (a strand near the light) as the part itself, so that the
/// bins stay small whatever the hair.
const MAX_RECORDED_SAMPLES: usize = 16;
/// The most bytes of samples all chunks of one light's bins hold together; past that,
/// parts are binned as parts.
const MAX_RECORDED_BYTES: usize = 256 << 20;

/// Strands per chunk when segments are binned in parallel: a few chunks per thread
/// balance the load when other work shares the cores, and none smaller than about 4096
/// segments.
fn bin_chunks(hair: &WorldStrands) -> usize {
    (rayon::current_num_threads() * 4).min(hair.segment_count().div_ceil(4096)).max(1)
}

/// The rows of a face (inclusive) that the samples of a segment from `a` to `b` (screen
/// space) may write to in either pass, or `None` if none: a sample at height `sy` writes
/// its first depth to row `⌊sy⌋` and its coverage to rows `⌊sy − ½⌋` and the one after,
/// and lies within half the strand's width (at most [`MAX_WIDTH_TEXELS`]) of the segment.
/// A segment with an end that is not finite has no samples.
fn row_span(res: usize, a: Screen, b: Screen) -> Option<(usize, usize)> {
    if !(a.y.is_finite() && b.y.is_finite()) {
        return None;
    }
    // A NaN width is drawn as the widest.
    let width = if a.width <= MAX_WIDTH_TEXELS && b.width <= MAX_WIDTH_TEXELS {
        a.width.max(b.width)
    } else {
        MAX_WIDTH_TEXELS
    };
    // Beyond the texel and a half the splat reaches, room for the rounding of the samples'
    // positions along the segment.
    let margin = 0.5 * width.max(0.0) + 1.5 + 1e-6 * a.y.abs().max(b.y.abs());
    let (lo, hi) = (a.y.min(b.y) - margin, a.y.max(b.y) + margin);
    let last = res as f32 - 1.0;
    (hi >= 0.0 && lo <= last).then(|| (lo.max(0.0) as usize, hi.min(last) as usize))
}

/// Each band of each face that hair reaches (face, band, and its part of `maps`, `band_len`
/// values), for a pass to draw in parallel.
fn band_tasks<T: Send>(maps: &mut [Vec<T>; FACE_COUNT], band_len: usize) -> Vec<(usize, usize, &mut [T])> {
    maps.iter_mut()
        .enumerate()
        .flat_map(|(face, m)| m.chunks_mut(band_len).enumerate().map(move |(band, s)| (face, band, s)))
        .collect()
}

/// A segment's part inside one face, in that face's screen space.
type Part = (Screen, Screen);

/// One sample of a part inside the map, with what both passes need of it worked out once:
/// the texel it lies in, the texel at the top left of its bilinear splat and its weights
/// there, its coverage in fixed point and its face-axis depth.
#[derive(Clone, Copy, Debug)]
struct Sample {
    /// The texel (row-major index) the sample lies in.
    centre: u32,
    /// The splat's first column and row, `⌊x − ½⌋` and `⌊y − ½⌋` (−1 to `res − 1`), as
    /// the low and high halves.
    corner: u32,
    /// The splat's fractions towards the next column and row.
    fu: f32,
    fv: f32,
    /// The area of strand the sample stands for (texels²) × [`COVERAGE_SCALE`].
    q: f32,
    w: f32,
}

impl Sample {
    /// The sample at screen position `(x, y)` with `mass` texels² of strand at depth `w`,
    /// or `None` outside the map (where it writes nothing in either pass). Its fields are
    /// worked out exactly as [`nearest`] and [`bilinear`] work them out.
    #[inline]
    fn new(res: usize, x: f32, y: f32, mass: f32, w: f32) -> Option<Sample> {
        let centre = nearest(res, x, y)?;
        Some(Sample::with_centre(centre, x, y, mass, w))
    }

    /// As [`Sample::new`] for a sample known to lie in texel `centre`.
    #[inline]
    fn with_centre(centre: usize, x: f32, y: f32, mass: f32, w: f32) -> Sample {
        let (u, v) = (x - 0.5, y - 0.5);
        let (x0, y0) = (floor(u), floor(v));
        // Inside the map, both lie in −1..res, which an `i16` holds for any resolution
        // accepted.
        let corner = u32::from(x0 as i16 as u16) | (u32::from(y0 as i16 as u16) << 16);
        Sample { centre: centre as u32, corner, fu: u - x0 as f32, fv: v - y0 as f32, q: mass * COVERAGE_SCALE, w }
    }

    /// The splat's first column and row.
    #[inline]
    fn corner(&self) -> (i64, i64) {
        (i64::from(self.corner as u16 as i16), i64::from((self.corner >> 16) as u16 as i16))
    }
}

/// Calls `band` with every sample binned in band `band` of face `face`, recorded or drawn
/// from its part, a slice at a time (some of them lie outside the band: `band` keeps its
/// own rows). The per-sample work is a plain function of slices, which the compiler
/// keeps in registers, rather than a closure called per sample.
fn draw(raster: &Raster, bins: &[Bins], face: usize, band: usize, mut each: impl FnMut(&[Sample])) {
    let mut drawn = Vec::new();
    for b in bins {
        let bin = face * b.bands + band;
        for block in &b.samples[bin].0 {
            each(block);
        }
        for &(pa, pb) in b.parts[bin].iter().chain(&b.wide[face]) {
            drawn.clear();
            let res = raster.res;
            raster.samples(pa, pb, |x, y, mass, w| drawn.extend(Sample::new(res, x, y, mass, w)));
            each(&drawn);
        }
    }
}

/// Pass 1 for one band: the nearest depth of `samples` in each of its texels. `map` holds
/// the band's texels, from texel `base` of the face.
fn depth_band(base: usize, map: &mut [f32], samples: &[Sample]) {
    for s in samples {
        // Texels before the band wrap to far past its end.
        if let Some(d) = map.get_mut((s.centre as usize).wrapping_sub(base)) {
            *d = d.min(s.w);
        }
    }
}

/// Pass 2 for one band: each sample's coverage, splatted bilinearly, in its layer behind
/// the first depth `d0` of the face. `map` holds the band's texels' layers, from texel
/// `base` of the face.
fn coverage_band(
    res: usize,
    layers: usize,
    bounds: &[f32],
    d0: &[f32],
    base: usize,
    map: &mut [u32],
    samples: &[Sample],
) {
    let band_texels = map.len() / layers.max(1);
    let r = res as i64;
    let add = |map: &mut [u32], t: usize, k: usize, q: f32| {
        // Texels before the band wrap to far past its end.
        let t = t.wrapping_sub(base);
        if t < band_texels {
            if let Some(c) = map.get_mut(t * layers + k) {
                *c = c.saturating_add((q + 0.5) as u32);
            }
        }
    };
    for s in samples {
        // The layer is chosen once per sample, behind the first depth of the texel the
        // sample lies in (which the sample itself wrote to in the first pass, so it is
        // never behind the sample), and its four texels all get the sample's coverage in
        // that layer.
        let Some(&first) = d0.get(s.centre as usize) else { continue };
        let k = layer_of(bounds, s.w - first);
        let (x0, y0) = s.corner();
        let (fu, fv) = (s.fu, s.fv);
        let (gu, gv) = (1.0 - fu, 1.0 - fv);
        let weights = [gu * gv, fu * gv, gu * fv, fu * fv];
        let interior = x0 >= 0 && y0 >= 0 && x0 + 1 < r && y0 + 1 < r;
        // Texels before the band wrap to far past its end.
        let t = ((y0 * r + x0) as usize).wrapping_sub(base);
        if interior && t < band_texels && t + res + 1 < band_texels {
            // All four in the band: two pairs of neighbouring texels, one row apart.
            for (row, pair) in [(t, [weights[0], weights[1]]), (t + res, [weights[2], weights[3]])] {
                let texels = &mut map[row * layers..(row + 2) * layers];
                let amounts = pair.map(|weight| (s.q * weight + 0.5) as u32);
                for (c, amount) in [k, layers + k].into_iter().zip(amounts) {
                    texels[c] = texels[c].saturating_add(amount);
                }
            }
        } else if interior {
            let t = (y0 * r + x0) as usize;
            for (t, weight) in [t, t + 1, t + res, t + res + 1].into_iter().zip(weights) {
                add(map, t, k, s.q * weight);
            }
        } else {
            let corners = [(x0, y0), (x0 + 1, y0), (x0, y0 + 1), (x0 + 1, y0 + 1)];
            for ((x, y), weight) in corners.into_iter().zip(weights) {
                if (0..r).contains(&x) && (0..r).contains(&y) {
                    add(map, (y * r + x) as usize, k, s.q * weight);
                }
            }
        }
    }
}

/// A list of samples in blocks of a fixed size: it grows without copying what it holds.
#[derive(Debug, Default)]
struct Blocks(Vec<Vec<Sample>>);

/// Samples in a block (24 KiB).
const BLOCK: usize = 1024;

impl Blocks {
    #[inline]
    fn push(&mut self, s: Sample) {
        match self.0.last_mut() {
            Some(block) if block.len() < BLOCK => block.push(s),
            _ => {
                let mut block = Vec::with_capacity(BLOCK);
                block.push(s);
                self.0.push(block);
            }
        }
    }
}

/// One chunk's segments, clipped to each face they cross, by face and band: as their
/// samples where they have few, drawn once for both passes and read in order, or as the
/// parts themselves.
struct Bins<'p> {
    /// Face-major, `bands` a face: the samples in each band's rows.
    samples: Vec<Blocks>,
    /// Face-major, `bands` a face: the parts binned as parts whose samples may reach each
    /// band's rows.
    parts: Vec<Vec<Part>>,
    /// Per face, the parts that span more than [`MAX_BANDS_PER_PART`] bands.
    wide: [Vec<Part>; FACE_COUNT],
    /// Which faces some segment was clipped to, whether or not it has samples in the map:
    /// those are the faces that get maps.
    reached: [bool; FACE_COUNT],
    bands: usize,
    /// `log2` of the rows in a band.
    shift: u32,
    /// Samples this chunk may still record before it takes more from `pool`.
    room: usize,
    /// What all chunks of the light may still record together (entries of
    /// [`MAX_RECORDED_BYTES`]): chunks take from it as they need, [`POOL_GRANT`] at a
    /// time, since one chunk's strands (those nearest the light) may need far more than
    /// an equal share while others need little.
    pool: &'p AtomicUsize,
}

/// Entries a chunk takes from the shared pool at a time.
const POOL_GRANT: usize = 1 << 16;

impl<'p> Bins<'p> {
    fn new(bands: usize, rows: usize, pool: &'p AtomicUsize) -> Bins<'p> {
        Bins {
            samples: (0..FACE_COUNT * bands).map(|_| Blocks::default()).collect(),
            parts: vec![Vec::new(); FACE_COUNT * bands],
            wide: Default::default(),
            reached: [false; FACE_COUNT],
            bands,
            shift: rows.trailing_zeros(),
            room: 0,
            pool,
        }
    }

    /// Whether `entries` more fit in this chunk's room, taking more from the pool where
    /// they do not.
    #[inline]
    fn has_room(&mut self, entries: usize) -> bool {
        if entries <= self.room {
            return true;
        }
        let want = POOL_GRANT.max(entries - self.room);
        let got = self.pool.fetch_update(Ordering::Relaxed, Ordering::Relaxed, |left| Some(left - left.min(want)));
        self.room += want.min(got.unwrap_or(0));
        entries <= self.room
    }

    /// A segment's part in face `face`.
    #[inline]
    fn add(&mut self, raster: &Raster, face: usize, part: Part) {
        self.reached[face] = true;
        let res = raster.res;
        let count = raster.sample_count(part.0, part.1);
        // A sample is recorded once, or twice where its splat's rows lie in two bands:
        // the part goes in when twice its count fits, and takes only what it used, so
        // that the room is spent on samples rather than on the worst case. Charging the
        // worst case, from equal shares per chunk, filled the face demo's second light's
        // bins at half their bytes, and the rest of its segments (3.9 million samples)
        // were walked again in both passes: its maps took 305–345 ms, now 255–270.
        if count <= MAX_RECORDED_SAMPLES && self.has_room(2 * count) {
            let first = face * self.bands;
            let shift = self.shift;
            let samples = &mut self.samples;
            let room = &mut self.room;
            raster.samples(part.0, part.1, |x, y, mass, w| {
                // The sample goes to the band of its texel and, where its splat's other
                // row lies in the next or the previous band, to that band too.
                // As `nearest`, keeping the row.
                let (cx, cy) = (floor(x), floor(y));
                if !((0..res as i64).contains(&cx) && (0..res as i64).contains(&cy)) {
                    return;
                }
                let s = Sample::with_centre(cy as usize * res + cx as usize, x, y, mass, w);
                let centre = (cy as usize) >> shift;
                samples[first + centre].push(s);
                *room -= 1;
                let y0 = s.corner().1;
                for row in [y0, y0 + 1] {
                    if (0..res as i64).contains(&row) {
                        let band = (row as usize) >> shift;
                        if band != centre {
                            samples[first + band].push(s);
                            *room -= 1;
                        }
                    }
                }
            });
            return;
        }
        let Some((lo, hi)) = row_span(res, part.0, part.1) else { return };
        let (first, last) = (lo >> self.shift, hi >> self.shift);
        if last - first >= MAX_BANDS_PER_PART {
            self.wide[face].push(part);
        } else {
            for band in first..=last {
                self.parts[face * self.bands + band].push(part);
            }
        }
    }
}

impl LightMaps {
    fn render(light: Vec3, options: &DeepOpacityOptions, hair: &WorldStrands) -> LightMaps {
        LightMaps::render_recording(light, options, hair, MAX_RECORDED_BYTES / std::mem::size_of::<Sample>())
    }

    /// [`LightMaps::render`] with room for `recorded` samples in the bins; the maps are
    /// the same whatever it is (it decides only which samples are drawn once for both
    /// passes and which are worked out again in each).
    fn render_recording(light: Vec3, options: &DeepOpacityOptions, hair: &WorldStrands, recorded: usize) -> LightMaps {
        let res = options.resolution as usize;
        let layers = options.layers as usize;
        let near = near_depth(light);
        let view = View::fit(hair, light, options.resolution, options.filter, near);
        let raster = Raster { res, near, view };
        // The hair's depth extent from this light sets the layers' scale.
        let (lo, hi) = hair
            .points
            .par_iter()
            .with_min_len(4096)
            .map(|p| {
                let d = (p.truncate() - light).length();
                (d, d)
            })
            .reduce(|| (f32::INFINITY, 0.0), |a, b| (a.0.min(b.0), a.1.max(b.1)));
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
        // the maps do not depend on the thread count.
        let rows = band_rows(res, layers);
        let bands = res.div_ceil(rows);
        // 0. Which segments reach which band, clipped to the faces they cross.
        let chunks = bin_chunks(hair);
        let pool = AtomicUsize::new(recorded);
        let bins: Vec<Bins> = hair
            .strands
            .par_chunks(hair.strands.len().div_ceil(chunks).max(1))
            .map(|chunk| {
                let mut bins = Bins::new(bands, rows, &pool);
                for strand in chunk {
                    let at = |i: usize| {
                        let p = hair.points[i];
                        (p.truncate() - light, p.w, projected[i])
                    };
                    let mut a = at(strand.start as usize);
                    for i in strand.start as usize + 1..strand.end as usize {
                        let b = at(i);
                        raster.faces(a, b, |face, pa, pb| bins.add(&raster, face, (pa, pb)));
                        a = b;
                    }
                }
                bins
            })
            .collect();
        let reached: [bool; FACE_COUNT] = std::array::from_fn(|f| bins.iter().any(|b| b.reached[f]));
        let band_texels = rows * res;

        // 1. The nearest depth of the hair's samples per texel.
        let mut depth: [Vec<f32>; FACE_COUNT] =
            std::array::from_fn(|f| if reached[f] { vec![f32::INFINITY; res * res] } else { Vec::new() });
        band_tasks(&mut depth, band_texels).into_par_iter().for_each(|(face, band, map)| {
            let base = band * band_texels;
            draw(&raster, &bins, face, band, |samples| depth_band(base, map, samples));
        });

        // 2. Coverage per layer behind that depth, in fixed point.
        let mut coverage: [Vec<u32>; FACE_COUNT] =
            std::array::from_fn(|f| if reached[f] { vec![0; res * res * layers] } else { Vec::new() });
        band_tasks(&mut coverage, band_texels * layers).into_par_iter().for_each(|(face, band, map)| {
            let base = band * band_texels;
            let d0 = &depth[face];
            draw(&raster, &bins, face, band, |samples| coverage_band(res, layers, &bounds, d0, base, map, samples));
        });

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
        LightMaps { light, near, view, bounds, faces }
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
        let mut cum = [0.0f32; MAX_LAYERS as usize];
        let cum = &mut cum[..layers];
        let (mut depth, mut with_depth, mut total) = (0.0f32, 0.0f32, 0.0f32);
        for y in y_lo..=y_hi {
            let wy = 1.0 - ((y as f32 + 0.5 - sy).abs() / r);
            if wy <= 0.0 {
                continue;
            }
            for x in x_lo..=x_hi {
                let wx = 1.0 - ((x as f32 + 0.5 - sx).abs() / r);
                if wx <= 0.0 {
                    continue;
                }
                let k = wx * wy;
                let t = y * res + x;
                total += k;
                let d0 = face.depth[t];
                if d0.is_finite() {
                    depth += k * d0;
                    with_depth += k;
                }
                // A texel without a first depth of its own may still hold coverage that
                // spilled from its neighbours' samples.
                for (c, &o) in cum.iter_mut().zip(&face.opacity[t * layers..(t + 1) * layers]) {
                    *c += k * o;
                }
            }
        }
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
        // light's bins while it is drawn: recorded samples (bounded), and about two bands'
        // entries of a part per segment otherwise.
        let res = f64::from(options.resolution);
        let per_light = 6.0 * res * res * 4.0 * (1.0 + f64::from(options.layers));
        let points: usize = occluders.iter().map(|(c, _)| c.points.len()).sum();
        let bins = MAX_RECORDED_BYTES as f64 + points as f64 * 2.0 * std::mem::size_of::<Part>() as f64;
        budget::check("deep-opacity maps", per_light * lights.len() as f64 + bins, "lower `resolution` or `layers`")?;
        let hair = WorldStrands::new(occluders, "deep-opacity")?;
        let maps = lights.iter().map(|l| LightMaps::render(l.position.as_vec3(), &options, &hair)).collect();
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
}

/// What a straight strand's own bilinear splats add to the lookup's tent filter of radius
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
    fn bilinear_samples_deposit_a_strands_coverage_whatever_its_angle() {
        // A strand of width 0.25 texels across the map at several angles deposits
        // length × width in total.
        let raster = Raster { res: 64, near: 1e-4, view: View::Cube };
        for angle in [0.0f32, 0.1, 0.4, 0.785, 1.2] {
            let (c, s) = (angle.cos(), angle.sin());
            let (a, b) = (Vec3::new(-0.5 * c, -0.5 * s, 1.0), Vec3::new(0.5 * c, 0.5 * s, 1.0));
            let r = 0.25 / 64.0; // diameter 2r·32 = 0.25 texels
            let mut total = 0.0f64;
            raster.walk(a, r, b, r, |_, weight, w| {
                assert!((w - 1.0).abs() < 1e-6);
                total += f64::from(weight);
            });
            let expected = 32.0 * 0.25;
            assert!((total - expected).abs() < 1e-3 * expected, "angle {angle}: {total} vs {expected}");
        }
    }

    #[test]
    fn the_maps_are_the_same_whether_the_bins_record_every_sample_some_or_none() {
        // Strands of 8 to 40 texels a segment around a ball, lit from outside (one fitted
        // frustum) and from inside the hair (the cube): with room for every sample, for
        // some (the chunks race for the pool) or for none, every texel holds the same
        // bits, on one thread and on three.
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
            let render = |threads: usize, room: usize| {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
                pool.install(|| LightMaps::render_recording(light, &options, &hair, room))
            };
            let full = render(1, usize::MAX / 4);
            let bits = |m: &LightMaps| {
                m.faces
                    .iter()
                    .map(|f| f.depth.iter().chain(&f.opacity).map(|x| x.to_bits()).collect::<Vec<_>>())
                    .collect::<Vec<_>>()
            };
            let drawn: usize = full.faces.iter().map(|f| f.opacity.iter().filter(|&&o| o > 0.0).count()).sum();
            assert!(drawn > 500, "light {light}: only {drawn} texel layers drawn");
            for (threads, room) in [(1, 0), (3, 0), (1, 2000), (3, 2000), (3, 40_000), (3, usize::MAX / 4)] {
                assert!(bits(&render(threads, room)) == bits(&full), "light {light}: {threads} threads, room {room}");
            }
        }
    }
}
