//! The preview's thin strands rasterised on the CPU, for when the GL device is itself the
//! CPU (Mesa's llvmpipe).
//!
//! Why: on llvmpipe, one-pixel `GL_LINES` cost per line, not per pixel, and that cost is
//! paid on the one thread that bins primitives. On the face demo's dragging frame
//! (30,400 lines, 1.2 million fragments, at 760 × 565) the lines took 25–31 ms of a
//! 41–48 ms frame; a compute shader that stepped along each line and kept the nearest
//! fragment with image atomics took 8 ms a pass and needed two passes (depth, then colour
//! at that depth: llvmpipe has no 64-bit image or buffer atomics), 14.5 ms in all. This
//! module does the same stepping on the CPU, 4–6 ms on two cores with the projection,
//! and the preview merges the result into the image as it reads the framebuffer back
//! (nearest wins, as the depth test would decide). On a GPU the preview draws `GL_LINES`
//! as before: there they cost next to nothing.
//!
//! What it draws is what `GL_LINES` draws for an opaque one-pixel line, up to the GL's
//! own rounding: one fragment per pixel centre crossed along the line's major axis (the
//! start included and the end left out, so a strand's joints are drawn once), the window
//! depth of the reversed infinite projection (`near / w`, which is affine along the line
//! on screen, see `projection.rs`), the nearest fragment of each pixel kept, and the
//! colour interpolated between the ends (linearly on screen where the GL interpolates
//! with perspective; the preview's strands have one colour each, so no pixel differs).
//! Segments are clipped at the near plane as the GL clips them.
//!
//! Each pixel holds one 64-bit key, the window depth's bits above the packed colour, and
//! a fragment is merged by taking the larger key: positive floats order as their bits do,
//! so the nearest fragment wins and, at exactly equal depth, the larger colour. The
//! segments are projected in parallel, sorted into bands of rows, and each band drawn by
//! one task, so the result depends on neither the order of the segments nor the number
//! of threads.

use grsh_engine::glam::{Mat4, Vec2, Vec3, Vec4};
use rayon::prelude::*;

use crate::bands::{ceil, floor, sort_into_bands};

/// Segments projected per parallel task.
const SEGMENTS_PER_TASK: usize = 1024;

/// Rows per band: the raster is drawn band by band, each band by one task that owns its
/// rows, so no pixel needs an atomic (a locked read-modify-write per fragment serialised
/// the memory accesses: 21 ns a fragment against 2–3 here) and a band's keys (32 rows
/// of 760 pixels: 190 KiB) stay in the core's cache while its segments are drawn.
const BAND_ROWS: usize = 32;

/// About the bytes a segment takes while a frame is drawn: its projected line, and that
/// line copied into the bands it touches (one or two).
pub(crate) const BYTES_PER_SEGMENT: f64 = (size_of::<Line>() * 3) as f64;

/// A frame's nearest-fragment keys, in the GL's row order (row 0 the bottom), and the
/// segments projected for it and not yet drawn.
#[derive(Default)]
pub(crate) struct StrandRaster {
    keys: Vec<u64>,
    width: u32,
    height: u32,
    pending: Vec<Line>,
    /// The pending lines sorted into bands, a line once for each band it touches.
    binned: Vec<Line>,
}

impl std::fmt::Debug for StrandRaster {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StrandRaster")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("pending", &self.pending.len())
            .finish()
    }
}

/// RGBA8 packed with red in the low byte, alpha forced to one (the preview's strands are
/// opaque), each level rounded to nearest and halves to even, as llvmpipe mostly rounds
/// them: on the face demo 97.4 % of the preview's pixels then match `GL_LINES` exactly,
/// against 91 % with halves rounded up. The rest of a half may still go either way: on
/// llvmpipe a line's constant colour comes out of its interpolation a unit in the last
/// place off.
pub(crate) fn pack_colour(c: [f32; 4]) -> u32 {
    let byte = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round_ties_even() as u32;
    byte(c[0]) | byte(c[1]) << 8 | byte(c[2]) << 16 | 0xff << 24
}

/// The packed colour a fraction `t` of the way from `a` to `b`, channel by channel.
fn mix_colour(a: u32, b: u32, t: f32) -> u32 {
    let mut out = 0;
    for shift in [0, 8, 16, 24] {
        let (x, y) = (((a >> shift) & 0xff) as f32, ((b >> shift) & 0xff) as f32);
        out |= ((x + (y - x) * t).round().clamp(0.0, 255.0) as u32) << shift;
    }
    out
}

/// One end of a segment on screen: pixel coordinates and window depth.
#[derive(Clone, Copy, Debug)]
struct ScreenPoint {
    at: Vec2,
    depth: f32,
}

/// A projected segment, ready to step along its major axis: the fragment at step `k`
/// (a column for an x-major line, a row otherwise) lies at the pixel centre
/// `c = k + 0.5`, at `minor = b0 + (c − a0)·slope` across, with depth
/// `depth0 + (c − a0)·depth_slope`.
#[derive(Clone, Copy, Debug)]
struct Line {
    x_major: bool,
    a0: f32,
    da: f32,
    b0: f32,
    slope: f32,
    depth0: f32,
    depth_slope: f32,
    ca: u32,
    cb: u32,
    /// The steps drawn, already within the image.
    first: i32,
    last: i32,
    /// The rows the line touches, within the image (for binning into bands).
    row_min: i32,
    row_max: i32,
}

/// A placeholder the band sort overwrites.
const EMPTY_LINE: Line = Line {
    x_major: true,
    a0: 0.0,
    da: 1.0,
    b0: 0.0,
    slope: 0.0,
    depth0: 0.0,
    depth_slope: 0.0,
    ca: 0,
    cb: 0,
    first: 0,
    last: -1,
    row_min: 0,
    row_max: -1,
};

impl Line {
    /// The line from `a` to `b` on a `width` × `height` image, `None` when no pixel
    /// centre along its major axis lies on it within the image.
    fn new(a: ScreenPoint, b: ScreenPoint, ca: u32, cb: u32, width: u32, height: u32) -> Option<Line> {
        let d = b.at - a.at;
        let x_major = d.x.abs() >= d.y.abs();
        let (major, major_size) = if x_major { (0, width as i64) } else { (1, height as i64) };
        let (a0, a1) = (a.at[major], b.at[major]);
        let da = a1 - a0;
        if da == 0.0 {
            return None;
        }
        // Pixel centres k + 0.5 from the start (included) to the end (left out): so two
        // segments meeting at a joint draw its pixel once, whichever way each one runs.
        let (first, last) =
            if da > 0.0 { (ceil(a0 - 0.5), ceil(a1 - 0.5) - 1) } else { (floor(a1 - 0.5) + 1, floor(a0 - 0.5)) };
        let (first, last) = (first.max(0), last.min(major_size - 1));
        if first > last {
            return None;
        }
        let (y0, y1) = (a.at.y.min(b.at.y), a.at.y.max(b.at.y));
        let (row_min, row_max) = if x_major {
            (floor(y0).max(0) as i32, floor(y1).min(height as i64 - 1) as i32)
        } else {
            (first as i32, last as i32)
        };
        if row_min > row_max {
            return None;
        }
        Some(Line {
            x_major,
            a0,
            da,
            b0: a.at[1 - major],
            slope: d[1 - major] / da,
            depth0: a.depth,
            depth_slope: (b.depth - a.depth) / da,
            ca,
            cb,
            first: first as i32,
            last: last as i32,
            row_min,
            row_max,
        })
    }
}

impl StrandRaster {
    /// Starts a `width` × `height` frame: nothing drawn, nothing pending.
    pub fn clear(&mut self, width: u32, height: u32) {
        (self.width, self.height) = (width, height);
        self.pending.clear();
    }

    /// Each pixel's key, the window depth's bits in the high 32 bits and the packed
    /// colour in the low, `0` where nothing was drawn; rows from the bottom. Valid after
    /// [`StrandRaster::finish`].
    pub fn keys(&self) -> &[u64] {
        &self.keys
    }

    /// Projects the segments `segments` (pairs of indices into `points`, as for
    /// `GL_LINES`) of points in object space, with `clip_from_object` the projection
    /// (reversed infinite depth: clip `z` is `near` for every point, see
    /// `projection.rs`) and `colours` each point's packed colour ([`pack_colour`]), to
    /// be drawn by [`StrandRaster::finish`]. Segments with an index out of range or a
    /// coordinate that is not finite are left out, as the GL leaves out what it cannot
    /// draw.
    pub fn draw(
        &mut self,
        clip_from_object: &Mat4,
        points: &[(Vec3, f32)],
        colours: &[u32],
        segments: &[u32],
        near: f32,
    ) {
        let (width, height) = (self.width, self.height);
        let size = Vec2::new(width as f32, height as f32);
        let m = *clip_from_object;
        let chunks: Vec<Vec<Line>> = segments
            .par_chunks(2 * SEGMENTS_PER_TASK)
            .map(|chunk| {
                let mut out = Vec::with_capacity(chunk.len() / 2);
                for pair in chunk.chunks_exact(2) {
                    let (a, b) = (pair[0] as usize, pair[1] as usize);
                    let (Some(pa), Some(pb)) = (points.get(a), points.get(b)) else { continue };
                    let (Some(&ca), Some(&cb)) = (colours.get(a), colours.get(b)) else { continue };
                    let clip_a = m * pa.0.extend(1.0);
                    let clip_b = m * pb.0.extend(1.0);
                    if let Some((sa, sb, ca, cb)) = clip_and_project(clip_a, clip_b, ca, cb, near, size) {
                        out.extend(Line::new(sa, sb, ca, cb, width, height));
                    }
                }
                out
            })
            .collect();
        for c in chunks {
            self.pending.extend(c);
        }
    }

    /// Draws every pending segment: the keys are cleared and drawn band by band.
    pub fn finish(&mut self) {
        let (width, height) = (self.width as usize, self.height as usize);
        // Each band clears its own rows below; only a new size needs new memory.
        if self.keys.len() != width * height {
            self.keys = vec![0; width * height];
        }
        if width == 0 || height == 0 {
            self.pending.clear();
            return;
        }
        // Each band's lines, copied together by a counting sort over the bands each line
        // touches: a band then reads its lines in one sweep. (Indices into the pending
        // list instead cost a cache miss per line and band, a third of the frame's
        // stepping time on the face demo.)
        let bands = height.div_ceil(BAND_ROWS);
        let starts = sort_into_bands(
            &self.pending,
            bands,
            BAND_ROWS,
            |l| (l.row_min, l.row_max),
            |_, l| *l,
            EMPTY_LINE,
            &mut self.binned,
        );
        let binned = &self.binned;
        self.keys.par_chunks_mut(BAND_ROWS * width).enumerate().for_each(|(band, keys)| {
            keys.fill(0);
            let row0 = band * BAND_ROWS;
            let rows = keys.len() / width;
            for l in &binned[starts[band]..starts[band + 1]] {
                draw_in_band(l, keys, width, row0 as i32, rows as i32);
            }
        });
        self.pending.clear();
    }
}

/// Draws the fragments of `l` in rows `row0 .. row0 + rows`, whose keys `keys` holds.
fn draw_in_band(l: &Line, keys: &mut [u64], width: usize, row0: i32, rows: i32) {
    let row1 = row0 + rows;
    let (first, last, minor_size) = if l.x_major {
        // The columns whose fragments fall in the band: the minor coordinate moves
        // monotonically with k, so solve for the band's edges (a step wider each side;
        // the check per fragment below decides).
        let (mut lo, mut hi) = (l.first, l.last);
        if l.slope != 0.0 {
            let c_at = |row: i32| (row as f32 - l.b0) / l.slope + l.a0 - 0.5;
            let (p, q) = (c_at(row0), c_at(row1));
            let (p, q) = (p.min(q), p.max(q));
            // Far beyond the image (a line nearly parallel to the band) the bounds saturate.
            lo = lo.max(floor(p.clamp(-1e9, 1e9)).clamp(i32::MIN as i64 + 1, i32::MAX as i64) as i32 - 1);
            hi = hi.min(ceil(q.clamp(-1e9, 1e9)).clamp(i32::MIN as i64, i32::MAX as i64 - 1) as i32 + 1);
        }
        (lo, hi, rows)
    } else {
        (l.first.max(row0), l.last.min(row1 - 1), width as i32)
    };
    if l.x_major {
        steps::<true>(l, keys, width, row0 as f32, first, last, minor_size);
    } else {
        steps::<false>(l, keys, width, row0 as f32, first, last, minor_size);
    }
}

/// The fragments of steps `first ..= last` of `l`, for an x-major line (`X`: steps are
/// columns, the minor coordinate a row counted from `row0`) or a y-major one (steps are
/// rows from `row0`, the minor coordinate a column); made twice so that neither
/// loop tests which it is.
#[inline(always)]
fn steps<const X: bool>(l: &Line, keys: &mut [u64], width: usize, row0: f32, first: i32, last: i32, minor_size: i32) {
    let row0_i = row0 as i32;
    let same_colour = l.ca == l.cb;
    for k in first..=last {
        let c = k as f32 + 0.5 - l.a0;
        // The row counted from the band's first (exact: the two are within a factor of
        // two of each other, or `row0` is 0), so the pixel is the one a pass over the
        // whole image picks.
        let minor = l.b0 + c * l.slope;
        let minor = if X { minor - row0 } else { minor };
        // `as` truncates towards zero, which is the floor for what passes this check.
        if !(minor >= 0.0 && minor < minor_size as f32) {
            continue;
        }
        let m = minor as usize;
        // Depth and colour where the line crosses the column's (or row's) centre, as
        // llvmpipe takes them for a line (it draws one as a quad whose depth varies
        // along the major axis only); the spec's projection of the pixel centre onto
        // the line differs by at most half a pixel's worth.
        let depth = (l.depth0 + c * l.depth_slope).max(f32::MIN_POSITIVE);
        let colour = if same_colour { l.ca } else { mix_colour(l.ca, l.cb, (c / l.da).clamp(0.0, 1.0)) };
        let key = (u64::from(depth.to_bits()) << 32) | u64::from(colour);
        let at = if X { m * width + k as usize } else { (k - row0_i) as usize * width + m };
        if let Some(slot) = keys.get_mut(at) {
            *slot = (*slot).max(key);
        }
    }
}

/// A segment's ends clipped at the near plane (`w ≥ near`, the GL's `z ≤ w` with clip
/// `z = near`) and taken to pixel coordinates and window depth, with the colours at the
/// clipped ends; `None` when nothing of it is in front of the near plane or a coordinate
/// is not finite.
fn clip_and_project(
    mut a: Vec4,
    mut b: Vec4,
    mut ca: u32,
    mut cb: u32,
    near: f32,
    size: Vec2,
) -> Option<(ScreenPoint, ScreenPoint, u32, u32)> {
    if !(a.is_finite() && b.is_finite()) || (a.w < near && b.w < near) {
        return None;
    }
    if a.w < near || b.w < near {
        let t = (near - a.w) / (b.w - a.w);
        let cut = a + (b - a) * t;
        let c = mix_colour(ca, cb, t);
        if a.w < near {
            (a, ca) = (Vec4::new(cut.x, cut.y, cut.z, near), c);
        } else {
            (b, cb) = (Vec4::new(cut.x, cut.y, cut.z, near), c);
        }
    }
    let project = |p: Vec4| ScreenPoint { at: (Vec2::new(p.x, p.y) / p.w + 1.0) * 0.5 * size, depth: near / p.w };
    let (sa, sb) = (project(a), project(b));
    // Far off screen (a segment that grazes the near plane) the steps are clamped to the
    // image, but coordinates this large would lose the pixel in f32.
    let limit = 1.0e7;
    if !(sa.at.abs().max_element() < limit && sb.at.abs().max_element() < limit) {
        return None;
    }
    Some((sa, sb, ca, cb))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pixels drawn, as (x, y, depth, colour), rows from the bottom.
    fn drawn(r: &mut StrandRaster) -> Vec<(u32, u32, f32, u32)> {
        r.finish();
        let w = r.width;
        r.keys()
            .iter()
            .enumerate()
            .filter(|(_, &k)| k != 0)
            .map(|(i, &k)| (i as u32 % w, i as u32 / w, f32::from_bits((k >> 32) as u32), k as u32))
            .collect()
    }

    /// The clip matrix that takes (x, y) in pixels and `w` to clip space for a `w` × `h`
    /// image: points are given as (pixel x · w, pixel y · w, …) so that they project to
    /// the pixel asked for at eye depth `w`.
    fn pixels(w: u32, h: u32) -> Mat4 {
        // clip = (2x/W − w, 2y/H − w, near, w) for the point (x, y, w): ndc = 2x/(W w) − 1.
        Mat4::from_cols(
            Vec4::new(2.0 / w as f32, 0.0, 0.0, 0.0),
            Vec4::new(0.0, 2.0 / h as f32, 0.0, 0.0),
            Vec4::new(-1.0, -1.0, 0.0, 1.0),
            Vec4::new(0.0, 0.0, 1e-3, 0.0),
        )
    }

    fn at(x: f32, y: f32, w: f32) -> (Vec3, f32) {
        (Vec3::new(x * w, y * w, w), 0.0)
    }

    #[test]
    fn a_horizontal_segment_draws_one_pixel_per_column_from_its_start_to_before_its_end() {
        let mut r = StrandRaster::default();
        r.clear(16, 8);
        let red = pack_colour([1.0, 0.0, 0.0, 0.3]);
        r.draw(&pixels(16, 8), &[at(2.2, 3.5, 2.0), at(9.7, 3.5, 2.0)], &[red; 2], &[0, 1], 1e-3);
        let px = drawn(&mut r);
        assert_eq!(px.iter().map(|p| p.0).collect::<Vec<_>>(), (2..=9).collect::<Vec<_>>());
        assert!(px.iter().all(|p| p.1 == 3 && (p.2 - 0.5e-3).abs() < 1e-9 && p.3 == red));
        assert_eq!(red >> 24, 0xff, "opaque");
    }

    #[test]
    fn a_joint_between_two_segments_is_drawn_once_whichever_way_they_run() {
        for (a, b, c) in [(1.3, 6.5, 11.2), (11.2, 6.5, 1.3), (1.3, 6.5, 1.9)] {
            let mut r = StrandRaster::default();
            r.clear(16, 4);
            let pts = [at(a, 1.5, 1.0), at(b, 1.5, 1.0), at(c, 1.5, 1.0)];
            let count = |segments: &[u32]| {
                let mut s = StrandRaster::default();
                s.clear(16, 4);
                s.draw(&pixels(16, 4), &pts, &[7; 3], segments, 1e-3);
                drawn(&mut s).len()
            };
            let (first, second, both) = (count(&[0, 1]), count(&[1, 2]), count(&[0, 1, 1, 2]));
            r.draw(&pixels(16, 4), &pts, &[7; 3], &[0, 1, 1, 2], 1e-3);
            if (b - a) * (c - b) > 0.0 {
                assert_eq!(first + second, both, "{a} {b} {c}: the joint's pixel is drawn by one segment");
            }
            assert!(drawn(&mut r).iter().any(|p| p.0 == 6), "{a} {b} {c}: the joint is drawn");
        }
    }

    #[test]
    fn the_nearest_fragment_wins_in_any_order_and_on_any_number_of_threads() {
        // Many crossing segments at random depths: the keys are the same whatever the
        // order of the segments and however rayon splits them.
        let mut seed = 99u64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 40) as f32 / (1u64 << 24) as f32
        };
        let pts: Vec<(Vec3, f32)> = (0..4000).map(|_| at(rnd() * 64.0, rnd() * 48.0, 1.0 + 3.0 * rnd())).collect();
        let colours: Vec<u32> = (0..4000).map(|i| pack_colour([(i % 7) as f32 / 7.0, 0.5, 0.2, 1.0])).collect();
        let segments: Vec<u32> = (0..4000u32).collect();
        let reversed: Vec<u32> = segments.chunks(2).rev().flatten().copied().collect();
        let render = |segs: &[u32], threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let mut r = StrandRaster::default();
            r.clear(64, 48);
            pool.install(|| {
                r.draw(&pixels(64, 48), &pts, &colours, segs, 1e-3);
                r.finish();
            });
            r.keys().to_vec()
        };
        let one = render(&segments, 1);
        assert_eq!(one, render(&segments, 4));
        assert_eq!(one, render(&reversed, 3));
        assert!(one.iter().filter(|&&k| k != 0).count() > 1000);
    }

    #[test]
    fn a_segment_through_the_near_plane_is_cut_there_and_one_behind_the_eye_is_not_drawn() {
        let mut r = StrandRaster::default();
        r.clear(32, 8);
        let m = pixels(32, 8);
        // From eye depth 1 at pixel (4.5, 4.5) to a point behind the eye whose clip x is
        // 2: the part in front of the near plane runs from x = 4 off the right edge.
        let pts = [at(4.5, 4.5, 1.0), (Vec3::new(16.0, -4.5, -1.0), 0.0)];
        r.draw(&m, &pts, &[9; 2], &[0, 1], 1e-3);
        let px = drawn(&mut r);
        assert!(px.iter().all(|p| p.2 <= 1.0 && p.2 > 0.0 && p.1 == 4), "{px:?}");
        assert_eq!(px.iter().map(|p| p.0).collect::<Vec<_>>(), (4..32).collect::<Vec<_>>());
        let mut r = StrandRaster::default();
        r.clear(32, 8);
        r.draw(&m, &[(Vec3::new(1.0, 1.0, -1.0), 0.0), (Vec3::new(9.0, 1.0, -2.0), 0.0)], &[9; 2], &[0, 1], 1e-3);
        assert!(drawn(&mut r).is_empty());
    }

    #[test]
    fn drawing_band_by_band_gives_the_pixels_of_one_pass_over_the_image() {
        // The fragments the stepping rule gives over the whole image at once, against
        // the raster's bands (x-major lines cross many bands at shallow slopes).
        let mut seed = 5u64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 40) as f32 / (1u64 << 24) as f32
        };
        let (w, h) = (97u32, 211u32);
        let mut pts = Vec::new();
        for i in 0..600 {
            let a = at(rnd() * 120.0 - 10.0, rnd() * 240.0 - 15.0, 1.0 + rnd());
            let b = if i % 3 == 0 {
                at(a.0.x / a.0.z + 80.0 * (rnd() - 0.5), a.0.y / a.0.z + 8.0 * (rnd() - 0.5), 1.0 + rnd())
            } else {
                at(rnd() * 120.0 - 10.0, rnd() * 240.0 - 15.0, 1.0 + rnd())
            };
            pts.extend([a, b]);
        }
        let mut r = StrandRaster::default();
        r.clear(w, h);
        let segments: Vec<u32> = (0..pts.len() as u32).collect();
        r.draw(&pixels(w, h), &pts, &[77; 1200], &segments, 1e-3);
        let mut want = vec![0u64; (w * h) as usize];
        for l in &r.pending {
            for k in l.first..=l.last {
                let c = k as f32 + 0.5 - l.a0;
                let m = (l.b0 + c * l.slope).floor() as i64;
                let (x, y) = if l.x_major { (k as i64, m) } else { (m, k as i64) };
                if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                    continue;
                }
                let depth = l.depth0 + c * l.depth_slope;
                let slot = &mut want[(y * w as i64 + x) as usize];
                *slot = (*slot).max((u64::from(depth.to_bits()) << 32) | 77);
            }
        }
        assert!(r.pending.len() > 500);
        r.finish();
        let got = r.keys();
        assert!(want.iter().filter(|&&k| k != 0).count() > 5000);
        let differ: Vec<usize> = (0..want.len()).filter(|&i| want[i] != got[i]).collect();
        assert!(
            differ.is_empty(),
            "{} pixels differ, first at {:?}",
            differ.len(),
            differ.first().map(|&i| (i as u32 % w, i as u32 / w))
        );
    }

    #[test]
    fn bad_indices_and_points_that_are_not_finite_are_left_out() {
        let mut r = StrandRaster::default();
        r.clear(8, 8);
        let pts = [at(1.0, 1.0, 1.0), (Vec3::new(f32::NAN, 0.0, 1.0), 0.0), at(6.0, 6.0, 1.0)];
        r.draw(&pixels(8, 8), &pts, &[5; 3], &[0, 1, 1, 2, 0, 7, 2], 1e-3);
        assert!(drawn(&mut r).is_empty());
    }

    #[test]
    fn colours_are_packed_to_the_nearest_level_and_mixed_per_channel() {
        assert_eq!(pack_colour([1.0, 0.5, 0.0, 0.0]), 0xff00_80ff);
        // Levels and values near them round to nearest.
        for level in 0..=255u32 {
            let v = level as f32 / 255.0;
            assert_eq!(
                pack_colour([v, v + 0.4 / 255.0, (v - 0.4 / 255.0).max(0.0), 1.0]) & 0xff_ffff,
                level * 0x01_0101
            );
        }
        assert_eq!(pack_colour([2.0, -1.0, f32::NAN, 1.0]) & 0xffff, 0x00ff);
        assert_eq!(mix_colour(0x0000_00ff, 0x0000_ff00, 0.5), 0x0000_8080);
    }
}
