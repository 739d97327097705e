//! The hair pass's sorted, blended, anti-aliased strands drawn on the CPU, for when the
//! GL device is itself the CPU (Mesa's llvmpipe).
//!
//! Why: llvmpipe sets up each line on one thread, and the Hair Lighting frame of the face
//! demo draws some 373,000 wide lines (18.6 million fragments) back to front: the draw
//! took 415–515 ms of a 1.1–1.4 s frame on two cores. Here the lines are set up in
//! parallel, sorted into bands of rows (stably, so each band keeps the back-to-front
//! order) and each band is blended by one task into its own rows: the result does not
//! depend on the number of threads. On a GPU the pass draws `GL_LINES`.
//!
//! What it draws is what the wide-line program (`AA_LINE_VS`/`AA_LINE_FS` in `hair.rs`)
//! draws, up to the GL's rounding: each segment from point `i` to `i + 1` covers a
//! parallelogram `line_width` pixels across its minor axis (the GL's wide line, its ends
//! by the diamond-exit rule), its
//! flat values (the screen normal, the origin, which way the fibre's across offset grows,
//! the fibre's colour per quarter of its width) from point `i + 1` (the last vertex
//! provokes), its half width and colour interpolated along it (linearly on screen, where
//! the GL interpolates colour with perspective), each fragment's coverage the overlap of
//! the pixel's box with the strand (`covered`) and its colour the part of the fibre it
//! sees (`seen_part`), blended as `SRC_ALPHA, ONE_MINUS_SRC_ALPHA` would blend them, in
//! `f32` (the GL's framebuffer holds half floats), where it is nearer than the background.
//! The blend runs front to back (see [`WideLines::draw`]): the same sum, and pixels that
//! the strands in front have made all but opaque skip the rest. Opaque strands (the
//! seed's `NO_PIXEL_BLEND`) are painted back to front and also write their depth.

use std::sync::atomic::{AtomicUsize, Ordering};

use grsh_engine::glam::{Mat4, Vec2, Vec3, Vec4, Vec4Swizzles};
use grsh_engine::{Image, Result};
use rayon::prelude::*;

use crate::bands;
use crate::projection::Projection;
use grsh_engine::parallel::heaviest_first;

/// Rows per band: one task blends a band's segments into its rows, whose colour and depth
/// (32 rows of 760 pixels: 380 KiB) stay in the core's cache meanwhile.
const BAND_ROWS: usize = 16;

/// How many segments ahead of the one being blended a band asks the memory for.
const PREFETCH_AHEAD: usize = 8;

/// Asks for the cache lines of `value` to be loaded, without waiting for them (a hint: it
/// changes no result).
#[inline(always)]
fn prefetch<T>(value: &T) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let p = (value as *const T).cast::<i8>();
        for offset in (0..size_of::<T>()).step_by(64) {
            // SAFETY: a prefetch reads nothing and cannot fault; the addresses lie within
            // `value`, and SSE (which has the instruction) is part of every x86-64 CPU.
            unsafe { _mm_prefetch(p.wrapping_add(offset), _MM_HINT_T0) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = value;
}

/// A pixel while strands are blended: colour, window depth, and the transmittance of the
/// strands blended so far (front to back; see [`WideLines::draw`]).
type Pixel = [f32; 5];

/// Below this transmittance a pixel takes no more strands: what lies behind can change
/// it by at most this much of its brightest colour, under a tenth of an 8-bit level for
/// colours up to one.
const OPAQUE_ENOUGH: f32 = 1.0 / 4096.0;

/// Segments set up per parallel task.
const SEGMENTS_PER_TASK: usize = 2048;

/// What to draw and how.
pub(crate) struct WideLines<'a> {
    pub projection: &'a Projection,
    pub points: &'a [Vec3],
    pub radii: &'a [f32],
    /// Colour and alpha per point: the GPU fibre model's average across the fibre, or the
    /// strands' own colours.
    pub colours: &'a [[f32; 4]],
    /// The fibre model's colour per quarter of the fibre's width over its average, packed
    /// as `pack_quarter` packs them (`fibre.rs`), per point; `None` for colours the same
    /// across the fibre.
    pub quarters: Option<&'a [[u32; 4]]>,
    /// The segments' first points, back to front.
    pub order: &'a [u32],
    /// The GL line width the wide-line program would be drawn with, in pixels.
    pub line_width: f32,
    /// Opaque strands: alpha one, depth written.
    pub opaque: bool,
    /// Shaded, blended strands four steps at a time (the same bits; off only to check
    /// that in the tests).
    pub four_wide: bool,
    /// Blended segments whose tiles are all opaque enough passed over (see [`Tiles`]; the
    /// same bits; off only to check that in the tests).
    pub skip_hidden: bool,
}

/// The draw's largest buffers, kept from one frame to the next by whoever draws frame
/// after frame (the hair pass): the face demo's set-up segments are some 90 MB, and
/// allocating them afresh each frame had the kernel fault in and clear every page again,
/// 15–20 ms of a 100 ms draw on two cores. Only their capacity is kept; each draw writes
/// them whole before reading them.
#[derive(Default)]
pub(crate) struct Scratch {
    segments: Vec<Option<Segment>>,
    spans: Vec<(i32, i32)>,
    binned: Vec<u32>,
    pixels: Vec<Pixel>,
    /// How many segments' parts in a band the last draw passed over as hidden.
    hidden: usize,
}

impl Scratch {
    /// Gives back memory a much larger frame left behind.
    fn trim(&mut self, segments: usize, pixels: usize) {
        if self.segments.capacity() > 2 * segments {
            *self = Scratch::default();
        } else if self.pixels.capacity() > 2 * pixels {
            self.pixels = Vec::new();
        }
    }
}

/// A segment set up for stepping along its major axis: step `k` (a column for an x-major
/// segment, a row otherwise) lies at `c = k + 0.5 − a0` from the start, where the centre
/// line is at `b0 + c·slope` across and the depth, half width and colour are their start
/// values plus `c` times their slopes.
#[derive(Clone, Copy, Debug)]
struct Segment {
    x_major: bool,
    a0: f32,
    b0: f32,
    slope: f32,
    depth0: f32,
    depth_slope: f32,
    half0: f32,
    half_slope: f32,
    colour0: Vec4,
    colour_slope: Vec4,
    origin: Vec2,
    normal: Vec2,
    inv_minor: f32,
    hsign: f32,
    quarters: [u32; 4],
    first: i32,
    last: i32,
    row_min: i32,
    row_max: i32,
    /// The columns its fragments may lie in (for a y-major segment a pixel more each way
    /// than its centre line and half its width reach, as `row_min ..= row_max` for an
    /// x-major one).
    col_min: i32,
    col_max: i32,
}

/// Pixels on a side of the tiles whose opacity a band keeps count of.
const TILE: usize = 4;

/// How many pixels of each `TILE` × `TILE` tile of a band are opaque enough to take no
/// more strands (or lie outside the image): a segment all of whose tiles are full is
/// hidden, and is passed over without stepping through its fragments, which would all
/// be refused one by one. On the face demo's Hair Lighting two thirds of the segment
/// parts a band is given blend nothing, and half of those (a third of all) lie wholly in
/// full tiles.
struct Tiles {
    full: Vec<u8>,
    across: usize,
}

impl Tiles {
    /// The tiles of a band `rows` rows high of an image `w` pixels wide, none full.
    fn new(w: usize, rows: usize) -> Tiles {
        let across = w.div_ceil(TILE);
        let mut full = vec![0u8; across * rows.div_ceil(TILE)];
        // Pixels beyond the image's right edge or the band's last row count as full.
        for (t, f) in full.iter_mut().enumerate() {
            let (tx, ty) = (t % across, t / across);
            let inside = (w - tx * TILE).min(TILE) * (rows - ty * TILE).min(TILE);
            *f = (TILE * TILE - inside) as u8;
        }
        Tiles { full, across }
    }

    /// One more pixel (column `x`, row `y` of the band) opaque enough.
    #[inline(always)]
    fn mark(&mut self, x: usize, y: usize) {
        if let Some(f) = self.full.get_mut(y / TILE * self.across + x / TILE) {
            *f += 1;
        }
    }

    /// Whether every pixel of columns `x0 ..= x1` and band rows `y0 ..= y1` is opaque
    /// enough (by whole tiles).
    #[inline(always)]
    fn all_full(&self, (x0, x1): (usize, usize), (y0, y1): (usize, usize)) -> bool {
        // An empty range is never hidden.
        if x0 > x1 || y0 > y1 {
            return false;
        }
        (y0 / TILE..=y1 / TILE).all(|ty| {
            let row = self.full.get(ty * self.across..(ty + 1) * self.across).unwrap_or_default();
            row.get(x0 / TILE..=x1 / TILE).is_some_and(|r| r.iter().all(|&f| f as usize == TILE * TILE))
        })
    }
}

/// [`bands::floor`] and [`bands::ceil`] as the `i32`s this module counts pixels in.
fn floor(x: f32) -> i32 {
    bands::floor(x) as i32
}

fn ceil(x: f32) -> i32 {
    bands::ceil(x) as i32
}

/// The GLSL `unpack_quarter` of `fibre.rs`: three 10-bit ratios in 1/256ths.
fn unpack_quarter(q: u32) -> Vec3 {
    Vec3::new((q & 1023) as f32, ((q >> 10) & 1023) as f32, ((q >> 20) & 1023) as f32) * (1.0 / 256.0)
}

/// `covered` of `hair.rs`'s `COVERAGE`: the overlap of the pixel's box across the line
/// with a strand `half_width` each side of a centre `d` away.
#[inline(always)]
fn covered(d: f32, half_width: f32) -> f32 {
    ((d + half_width).min(0.5) - (d - half_width).max(-0.5)).clamp(0.0, 1.0)
}

/// The fibre's four quarter colours as the columns of a matrix, so that [`seen_part`]
/// weighs them in a few vector operations.
#[derive(Clone, Copy)]
struct Quarters {
    colours: Mat4,
    mean: Vec3,
}

impl Quarters {
    fn new(packed: [u32; 4]) -> Quarters {
        let [a, b, c, d] = packed.map(|q| unpack_quarter(q).extend(0.0));
        Quarters { colours: Mat4::from_cols(a, b, c, d), mean: 0.25 * (a + b + c + d).xyz() }
    }
}

/// The quarters' edges in the across offset h: each quarter from `LOWER` to `UPPER`.
const LOWER: Vec4 = Vec4::new(-1.0, -0.5, 0.0, 0.5);
const UPPER: Vec4 = Vec4::new(-0.5, 0.0, 0.5, 1.0);

/// `seen_part` of `hair.rs`'s `COVERAGE`: the colour of the part of the fibre the pixel
/// covers over the fibre's average, each quarter weighed by its overlap with the part
/// seen; `inv` is one over the half width (at least 1e-6).
#[inline(always)]
fn seen_part(d: f32, inv: f32, sign: f32, q: &Quarters) -> Vec3 {
    let a = ((d - 0.5) * inv).clamp(-1.0, 1.0) * sign;
    let b = ((d + 0.5) * inv).clamp(-1.0, 1.0) * sign;
    let (lo, hi) = (a.min(b), a.max(b));
    let w = (Vec4::splat(hi).min(UPPER) - Vec4::splat(lo).max(LOWER)).max(Vec4::ZERO);
    let total = hi - lo;
    if total > 1e-6 {
        (q.colours * w).xyz() / total
    } else {
        q.mean
    }
}

/// `across_sign` of `hair.rs`'s `HSIGN`: whether the fibre's across offset grows along the
/// screen normal (+1) or against it (−1).
#[allow(clippy::too_many_arguments)]
fn across_sign(m: &Mat4, eye: Vec3, viewport: Vec2, p0: Vec3, p1: Vec3, radius: f32, c1: Vec4, normal: Vec2) -> f32 {
    let side = (p1 - p0).cross(eye - p1);
    let len = side.length();
    if len < 1e-12 || c1.w <= 1e-6 {
        return 1.0;
    }
    let q = p1 + side / len * radius.max(1e-4 * (eye - p1).length());
    let cq = *m * q.extend(1.0);
    if cq.w <= 1e-6 {
        return 1.0;
    }
    let s = (cq.xy() / cq.w - c1.xy() / c1.w) * viewport;
    if s.dot(normal) >= 0.0 {
        1.0
    } else {
        -1.0
    }
}

/// About how many bytes drawing `segments` segments of `points` shaded points on a
/// `width` × `height` image takes here: the set-up segments, their rows and their bands
/// (a segment touches a band or two), the pixels with the background's window depths, and
/// the shading read back. The hair pass leaves frames past the memory budget to the GL.
pub(crate) fn memory_bytes(segments: usize, points: usize, width: u32, height: u32) -> f64 {
    let pixels = f64::from(width) * f64::from(height);
    segments as f64 * (size_of::<Option<Segment>>() as f64 + 16.0) + pixels * 20.0 + points as f64 * 32.0
}

impl WideLines<'_> {
    /// Asks for what [`WideLines::segment`] reads of segment `i`, without waiting for it.
    #[inline(always)]
    fn prefetch_segment(&self, i: usize) {
        if let (Some(p), Some(r), Some(c)) = (self.points.get(i), self.radii.get(i), self.colours.get(i)) {
            prefetch(p);
            prefetch(r);
            prefetch(c);
        }
        if let Some(q) = self.quarters.and_then(|q| q.get(i + 1)) {
            prefetch(q);
        }
    }

    /// Segment `i` (points `i` and `i + 1`) set up, or `None` where nothing of it lies in
    /// front of the near plane, on the image, or is finite.
    fn segment(&self, i: usize, m: &Mat4, eye: Vec3, size: Vec2, pixels_per_unit: f32) -> Option<Segment> {
        let (p0, p1) = (*self.points.get(i)?, *self.points.get(i + 1)?);
        let (r0, r1) = (*self.radii.get(i)?, *self.radii.get(i + 1)?);
        let (k0, k1) = (Vec4::from_array(*self.colours.get(i)?), Vec4::from_array(*self.colours.get(i + 1)?));
        let quarters = match self.quarters {
            Some(q) => *q.get(i + 1)?,
            None => [0; 4],
        };
        let near = self.projection.near;
        let (mut a, mut b) = (*m * p0.extend(1.0), *m * p1.extend(1.0));
        let (mut ra, mut rb, mut ka, mut kb) = (r0, r1, k0, k1);
        // The direction's sign as the GL takes it, before the near plane cuts the segment.
        let c1 = b;
        if !(a.is_finite() && b.is_finite()) || (a.w < near && b.w < near) {
            return None;
        }
        if a.w < near || b.w < near {
            let t = (near - a.w) / (b.w - a.w);
            let cut = a.lerp(b, t);
            let (rc, kc) = (r0 + (r1 - r0) * t, k0.lerp(k1, t));
            if a.w < near {
                (a, ra, ka) = (cut, rc, kc);
            } else {
                (b, rb, kb) = (cut, rc, kc);
            }
        }
        let screen = |p: Vec4| (p.xy() / p.w + 1.0) * 0.5 * size;
        let (sa, sb) = (screen(a), screen(b));
        if !(sa.abs().max_element() < 1e7 && sb.abs().max_element() < 1e7) {
            return None;
        }
        let d = sb - sa;
        let len = d.length();
        let dir = if len > 1e-6 { d / len } else { Vec2::X };
        let normal = Vec2::new(-dir.y, dir.x);
        let x_major = d.x.abs() >= d.y.abs();
        let major = usize::from(!x_major);
        let da = sb[major] - sa[major];
        if da == 0.0 {
            return None;
        }
        let (a0, a1) = (sa[major], sb[major]);
        let major_size = if x_major { size.x } else { size.y } as i32;
        // The GL's diamond-exit rule: a pixel along the line is drawn where the line
        // leaves the diamond about the pixel's centre, which lies 0.5 − e on from the
        // centre along the major axis for a line passing e off it across. So each end's
        // steps start (and stop) 0.5 − e early, with e the end's own offset: measured
        // against llvmpipe's wide lines, this gives the same pixels at the strands' roots
        // and tips, where steps taken at the ends themselves left 2 % of a lock's pixels
        // 8 or more levels off.
        let early = |b: f32| (0.5 - (b - (floor(b) as f32 + 0.5)).abs()).copysign(da);
        let (e0, e1) = (early(sa[1 - major]), early(sb[1 - major]));
        let (lo, hi) = ((a0 - e0).min(a1 - e1), (a0 - e0).max(a1 - e1));
        // Pixel centres from the lower end (included) to the upper (left out), as moved.
        let first = ceil(lo - 0.5).max(0);
        let last = (ceil(hi - 0.5) - 1).min(major_size - 1);
        if first > last {
            return None;
        }
        let half_w = 0.5 * self.line_width;
        let (row_min, row_max) = if x_major {
            (floor(sa.y.min(sb.y) - half_w - 1.0).max(0), ceil(sa.y.max(sb.y) + half_w + 1.0).min(size.y as i32 - 1))
        } else {
            (first, last)
        };
        if row_min > row_max {
            return None;
        }
        let (col_min, col_max) = if x_major {
            (first, last)
        } else {
            (floor(sa.x.min(sb.x) - half_w - 1.0).max(0), ceil(sa.x.max(sb.x) + half_w + 1.0).min(size.x as i32 - 1))
        };
        if col_min > col_max {
            return None;
        }
        let half = |r: f32, w: f32| if w > 1e-6 { r * pixels_per_unit / w } else { 0.0 };
        let (ha, hb) = (half(ra, a.w), half(rb, b.w));
        let (ka, kb) = if self.opaque { (ka.xyz().extend(1.0), kb.xyz().extend(1.0)) } else { (ka, kb) };
        let inv_da = 1.0 / da;
        let hsign = if self.quarters.is_some() { across_sign(m, eye, size, p0, p1, r1, c1, normal) } else { 1.0 };
        Some(Segment {
            x_major,
            a0,
            b0: sa[1 - major],
            slope: d[1 - major] * inv_da,
            depth0: near / a.w,
            depth_slope: (near / b.w - near / a.w) * inv_da,
            half0: ha,
            half_slope: (hb - ha) * inv_da,
            colour0: ka,
            colour_slope: (kb - ka) * inv_da,
            origin: sb,
            normal,
            inv_minor: 1.0 / normal.x.abs().max(normal.y.abs()),
            hsign,
            quarters,
            first,
            last,
            row_min,
            row_max,
            col_min,
            col_max,
        })
    }

    /// Blends the segments over `background` (colour, and depth along each pixel's ray;
    /// black and infinitely far without one) into a new image.
    pub fn draw(&self, background: Option<&Image>, scratch: &mut Scratch) -> Result<Image> {
        let p = self.projection;
        let (w, h) = (p.width as usize, p.height as usize);
        let size = Vec2::new(w as f32, h as f32);
        let m = p.clip_from_world();
        let eye = p.eye();
        let ppu = p.pixels_per_unit();

        // Per pixel, in the GL's row order (row 0 the bottom): blended strands go front to
        // back, under what is there (colour `C += T·a·c`, transmittance `T *= 1 − a`), from
        // black and `T = 1`, and the background is added last (`C + T·background`): the
        // same sum as blending back to front over the background, but a pixel whose
        // strands have let almost nothing through (`T` below [`OPAQUE_ENOUGH`]) skips the
        // rest, most of the fragments of a full head of hair. Opaque strands (which write
        // depth) are painted back to front over the background itself, `T = 0`.
        scratch.trim(self.order.len(), w * h);
        let Scratch { segments, spans, binned, pixels, hidden } = scratch;
        let passed_over = AtomicUsize::new(0);
        pixels.clear();
        pixels.resize(w * h, [0.0, 0.0, 0.0, 0.0, if self.opaque { 0.0 } else { 1.0 }]);
        if let Some(bg) = background {
            let mut window = vec![0.0f32; w * h];
            p.window_depths(&bg.depth, &mut window);
            let opaque = self.opaque;
            pixels.par_chunks_mut(w).enumerate().for_each(|(gl_row, row)| {
                let y = h - 1 - gl_row;
                for (x, px) in row.iter_mut().enumerate() {
                    px[3] = window[y * w + x];
                    if opaque {
                        let c = bg.colour[y * w + x];
                        (px[0], px[1], px[2]) = (c.x, c.y, c.z);
                    }
                }
            });
        }

        // Set up, in the order given, each in its own slot (an indexed collect: no lists
        // of parts to join and copy); then each band's segments, in that order. The order
        // is back to front, so each segment's points, radii, colours and quarters lie
        // anywhere in memory: they are asked for a few segments ahead. Each segment's rows
        // come out beside it, so that the band sort (on one thread) reads 8 bytes a segment
        // rather than the whole set-up segments.
        let order = self.order;
        order
            .par_iter()
            .enumerate()
            .with_min_len(SEGMENTS_PER_TASK)
            .map(|(j, &i)| {
                if let Some(&ahead) = order.get(j + PREFETCH_AHEAD) {
                    self.prefetch_segment(ahead as usize);
                }
                let s = self.segment(i as usize, &m, eye, size, ppu);
                let span = s.as_ref().map_or((0, -1), |s| (s.row_min, s.row_max));
                (s, span)
            })
            .unzip_into_vecs(segments, spans);
        let starts =
            bands::sort_into_bands(spans, h.div_ceil(BAND_ROWS), BAND_ROWS, |&r| r, |i, _| i as u32, 0, binned);
        let shaded = self.quarters.is_some();
        let line_width = self.line_width;
        let opaque = self.opaque;
        let four_wide = self.four_wide;
        let skip_hidden = self.skip_hidden && !opaque;
        // The bands with the most segments first: the hair crowds a few of them, and in
        // rayon's halving of the bands one core waited while the other drew the last.
        let tasks: Vec<(usize, &mut [Pixel])> = pixels.chunks_mut(BAND_ROWS * w).enumerate().collect();
        heaviest_first(
            tasks,
            |&(band, _)| starts[band + 1] - starts[band],
            |(band, rows)| {
                let row0 = (band * BAND_ROWS) as i32;
                let row1 = row0 + (rows.len() / w) as i32;
                let list = &binned[starts[band]..starts[band + 1]];
                let n = list.len();
                let mut tiles = Tiles::new(w, rows.len() / w);
                let mut skipped = 0;
                for j in 0..n {
                    // Blended strands front to back: the list backwards.
                    let at = |j: usize| if opaque { list.get(j) } else { n.checked_sub(j + 1).map(|j| &list[j]) };
                    // A band's segments lie all over the list (it is in depth order): ask for
                    // one a few ahead now, or each costs a wait on memory (a seventh of the
                    // face demo's blending time).
                    if let Some(&ahead) = at(j + PREFETCH_AHEAD) {
                        prefetch(&segments[ahead as usize]);
                    }
                    if let Some(Some(s)) = at(j).map(|&i| &segments[i as usize]) {
                        // Blended strands behind strands that have made every tile they reach
                        // opaque enough: none of their fragments would be blended.
                        let (y0, y1) = (s.row_min.max(row0) - row0, s.row_max.min(row1 - 1) - row0);
                        let columns = (s.col_min.max(0) as usize, s.col_max.max(0) as usize);
                        if skip_hidden && y0 <= y1 && tiles.all_full(columns, (y0.max(0) as usize, y1.max(0) as usize))
                        {
                            skipped += 1;
                            continue;
                        }
                        draw_segment(s, rows, &mut tiles, w, row0, row1, line_width, shaded, opaque, four_wide);
                    }
                }
                passed_over.fetch_add(skipped, Ordering::Relaxed);
            },
        );
        *hidden = passed_over.into_inner();

        let mut image = Image::try_new(p.width, p.height)?;
        image.colour.par_chunks_mut(w).zip(image.depth.par_chunks_mut(w)).enumerate().for_each(
            |(y, (colour, depth))| {
                let row = &pixels[(h - 1 - y) * w..(h - y) * w];
                for (x, px) in row.iter().enumerate() {
                    let bg = background.map_or(Vec3::ZERO, |b| b.colour[y * w + x]);
                    colour[x] = Vec3::new(px[0], px[1], px[2]) + px[4] * bg;
                    depth[x] = p.engine_depth(px[3], x as u32, y as u32);
                }
            },
        );
        Ok(image)
    }
}

/// Blends the fragments of `s` in rows `row0 .. row1`, whose pixels `rows` holds.
#[allow(clippy::too_many_arguments)]
fn draw_segment(
    s: &Segment,
    rows: &mut [Pixel],
    tiles: &mut Tiles,
    w: usize,
    row0: i32,
    row1: i32,
    line_width: f32,
    shaded: bool,
    opaque: bool,
    four_wide: bool,
) {
    let (first, last) = if s.x_major { (s.first, s.last) } else { (s.first.max(row0), s.last.min(row1 - 1)) };
    // Shaded strands (the fibre model's quarters, every lit frame) four steps at a time,
    // the rest one by one: the same operations in the same order, so the same bits.
    // Opaque strands (the seed's `NO_PIXEL_BLEND`, which also write depth) take the
    // one-step loop.
    let first = if shaded && !opaque && four_wide {
        let groups = if last >= first { (last - first + 1) / 4 } else { 0 };
        for g in 0..groups {
            let k = first + 4 * g;
            if s.x_major {
                four_steps::<true>(s, rows, tiles, w, row0, row1, line_width, k);
            } else {
                four_steps::<false>(s, rows, tiles, w, row0, row1, line_width, k);
            }
        }
        first + 4 * groups
    } else {
        first
    };
    match (s.x_major, shaded) {
        (true, true) => steps::<true, true>(s, rows, tiles, w, row0, row1, line_width, opaque, first, last),
        (true, false) => steps::<true, false>(s, rows, tiles, w, row0, row1, line_width, opaque, first, last),
        (false, true) => steps::<false, true>(s, rows, tiles, w, row0, row1, line_width, opaque, first, last),
        (false, false) => steps::<false, false>(s, rows, tiles, w, row0, row1, line_width, opaque, first, last),
    }
}

/// Steps `k .. k + 4` of a shaded, blended segment `s` (in rows `row0 .. row1`), one in
/// each lane of a `Vec4`: [`steps`]'s arithmetic, operation for operation, so each
/// fragment gets the same bits; only the pixels are read and written one by one. The
/// lanes' steps are different columns (or rows), so no two write the same pixel.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn four_steps<const X: bool>(
    s: &Segment,
    rows: &mut [Pixel],
    tiles: &mut Tiles,
    w: usize,
    row0: i32,
    row1: i32,
    line_width: f32,
    k: i32,
) {
    let q = Quarters::new(s.quarters);
    let half_line = 0.5 * line_width;
    let across_step = if X { s.normal.y } else { s.normal.x } * s.inv_minor;
    let ks = [k, k + 1, k + 2, k + 3];
    let c = Vec4::from_array(ks.map(|k| k as f32 + 0.5)) - Vec4::splat(s.a0);
    let centre = Vec4::splat(s.b0) + c * s.slope;
    let mut lo = [0i32; 4];
    let mut hi = [0i32; 4];
    for l in 0..4 {
        // As `steps` works them out: `centre − half_line − 0.5` and `centre + half_line − 0.5`.
        let (a, b) = (ceil(centre[l] - half_line - 0.5), ceil(centre[l] + half_line - 0.5) - 1);
        (lo[l], hi[l]) = if X { (a.max(row0), b.min(row1 - 1)) } else { (a.max(0), b.min(w as i32 - 1)) };
    }
    let depth = Vec4::splat(s.depth0) + c * s.depth_slope;
    let half_width = (Vec4::splat(s.half0) + c * s.half_slope).max(Vec4::ZERO) * s.inv_minor;
    let inv_half = Vec4::ONE / half_width.max(Vec4::splat(1e-6));
    // The colour's channels, a lane a step: `colour0 + colour_slope * c` per channel.
    let channel = |i: usize| Vec4::splat(s.colour0[i]) + Vec4::splat(s.colour_slope[i]) * c;
    let (red, green, blue, alpha) = (channel(0), channel(1), channel(2), channel(3));
    let f =
        |l: usize, m: i32| if X { (ks[l] as f32 + 0.5, m as f32 + 0.5) } else { (m as f32 + 0.5, ks[l] as f32 + 0.5) };
    let mut across = Vec4::ZERO;
    for l in 0..4 {
        let (fx, fy) = f(l, lo[l]);
        across[l] = ((fx - s.origin.x) * s.normal.x + (fy - s.origin.y) * s.normal.y) * s.inv_minor;
    }
    let runs = (0..4).map(|l| hi[l] - lo[l] + 1).max().unwrap_or(0);
    let cols = q.colours;
    let (sign, step) = (Vec4::splat(s.hsign), Vec4::splat(across_step));
    for j in 0..runs {
        let d = across;
        across += step;
        // The lanes with a fragment here that is in front of the background and not yet
        // behind enough strands to be hidden; none, and the step's arithmetic is skipped.
        let mut live = [usize::MAX; 4];
        let mut any = false;
        for l in 0..4 {
            let m = lo[l] + j;
            if m > hi[l] {
                continue;
            }
            let at =
                if X { (m - row0) as usize * w + ks[l] as usize } else { (ks[l] - row0) as usize * w + m as usize };
            let Some(px) = rows.get(at) else { continue };
            if depth[l].partial_cmp(&px[3]) != Some(std::cmp::Ordering::Greater) || px[4] < OPAQUE_ENOUGH {
                continue;
            }
            live[l] = at;
            any = true;
        }
        if !any {
            continue;
        }
        // `covered`.
        let coverage = ((d + half_width).min(Vec4::splat(0.5)) - (d - half_width).max(Vec4::splat(-0.5)))
            .clamp(Vec4::ZERO, Vec4::ONE);
        // `seen_part`: each quarter's overlap with the part of h the pixel sees.
        let a = ((d - Vec4::splat(0.5)) * inv_half).clamp(Vec4::splat(-1.0), Vec4::ONE) * sign;
        let b = ((d + Vec4::splat(0.5)) * inv_half).clamp(Vec4::splat(-1.0), Vec4::ONE) * sign;
        let (lo_h, hi_h) = (a.min(b), a.max(b));
        let part = |i: usize| (hi_h.min(Vec4::splat(UPPER[i])) - lo_h.max(Vec4::splat(LOWER[i]))).max(Vec4::ZERO);
        let (w0, w1, w2, w3) = (part(0), part(1), part(2), part(3));
        let total = hi_h - lo_h;
        // Mat4 × Vec4 as glam sums it: the columns in order.
        let seen = |i: usize| {
            Vec4::splat(cols.x_axis[i]) * w0
                + Vec4::splat(cols.y_axis[i]) * w1
                + Vec4::splat(cols.z_axis[i]) * w2
                + Vec4::splat(cols.w_axis[i]) * w3
        };
        let (sr, sg, sb) = (seen(0) / total, seen(1) / total, seen(2) / total);
        let cov_alpha = alpha * coverage;
        for l in 0..4 {
            if live[l] == usize::MAX || coverage[l] <= 0.0 {
                continue;
            }
            let seen = if total[l] > 1e-6 { Vec3::new(sr[l], sg[l], sb[l]) } else { q.mean };
            let rgb = Vec3::new(red[l], green[l], blue[l]) * seen;
            if under(&mut rows[live[l]], rgb, cov_alpha[l]) {
                tiles.mark(live[l] % w, live[l] / w);
            }
        }
    }
}

/// Steps `first ..= last` of [`draw_segment`] for an x-major segment (`X`: steps are
/// columns, the wide line's fragments at a step a run of rows) or a y-major one, shaded with quarters across the
/// fibre (`SHADED`) or not: four loops, none testing which it is. What a step's
/// fragments share (depth, half width, colour) is found once a step, and the offset
/// across the strand moves by a constant from one fragment to the next.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn steps<const X: bool, const SHADED: bool>(
    s: &Segment,
    rows: &mut [Pixel],
    tiles: &mut Tiles,
    w: usize,
    row0: i32,
    row1: i32,
    line_width: f32,
    opaque: bool,
    first: i32,
    last: i32,
) {
    let q = Quarters::new(s.quarters);
    let half_line = 0.5 * line_width;
    // Across the strand, per fragment along the run (a row down for X, a column along
    // otherwise), in pixels of the minor axis.
    let across_step = if X { s.normal.y } else { s.normal.x } * s.inv_minor;
    for k in first..=last {
        let c = k as f32 + 0.5 - s.a0;
        let centre = s.b0 + c * s.slope;
        let (lo, hi) = {
            let lo = ceil(centre - half_line - 0.5);
            let hi = ceil(centre + half_line - 0.5) - 1;
            if X {
                (lo.max(row0), hi.min(row1 - 1))
            } else {
                (lo.max(0), hi.min(w as i32 - 1))
            }
        };
        if lo > hi {
            continue;
        }
        let depth = s.depth0 + c * s.depth_slope;
        let half_width = (s.half0 + c * s.half_slope).max(0.0) * s.inv_minor;
        let inv_half = 1.0 / half_width.max(1e-6);
        let colour = s.colour0 + s.colour_slope * c;
        let (rgb, alpha) = (colour.xyz(), colour.w);
        // The offset across at the run's first fragment. (Cutting the run to the
        // fragments the strand covers made it slower: the runs' lengths then vary, and
        // their loop's exit is mispredicted.)
        let (fx, fy) = if X { (k as f32 + 0.5, lo as f32 + 0.5) } else { (lo as f32 + 0.5, k as f32 + 0.5) };
        let mut across = ((fx - s.origin.x) * s.normal.x + (fy - s.origin.y) * s.normal.y) * s.inv_minor;
        for m in lo..=hi {
            let at = if X { (m - row0) as usize * w + k as usize } else { (k - row0) as usize * w + m as usize };
            let d = across;
            across += across_step;
            let Some(px) = rows.get_mut(at) else { continue };
            // Nearer than what is there (GL_GREATER); a NaN depth draws nothing.
            if depth.partial_cmp(&px[3]) != Some(std::cmp::Ordering::Greater) {
                continue;
            }
            if !opaque && px[4] < OPAQUE_ENOUGH {
                continue;
            }
            let coverage = covered(d, half_width);
            if coverage <= 0.0 {
                continue;
            }
            let rgb = if SHADED { rgb * seen_part(d, inv_half, s.hsign, &q) } else { rgb };
            let a = alpha * coverage;
            if opaque {
                px[0] = rgb.x * a + px[0] * (1.0 - a);
                px[1] = rgb.y * a + px[1] * (1.0 - a);
                px[2] = rgb.z * a + px[2] * (1.0 - a);
                px[3] = depth;
            } else if under(px, rgb, a) {
                tiles.mark(at % w, at / w);
            }
        }
    }
}

/// Blends colour `rgb` with alpha `a` under what pixel `px` holds (front to back), and
/// says whether that made it opaque enough (a pixel is only blended into while it is not).
#[inline(always)]
fn under(px: &mut Pixel, rgb: Vec3, a: f32) -> bool {
    let t = px[4] * a;
    px[0] += rgb.x * t;
    px[1] += rgb.y * t;
    px[2] += rgb.z * t;
    px[4] *= 1.0 - a;
    px[4] < OPAQUE_ENOUGH
}

#[cfg(test)]
mod tests {
    use super::*;
    use grsh_engine::glam::DVec3;
    use grsh_engine::Camera;

    #[test]
    fn the_same_strands_give_the_same_bits_on_any_number_of_threads() {
        let camera = Camera { eye: DVec3::ZERO, view: DVec3::new(0.0, 0.0, -1.0), up: DVec3::Y, fov_y_degrees: 40.0 };
        let projection = Projection::new(&camera, 97, 71, 1e-3);
        let mut seed = 3u64;
        let mut rnd = move || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        let mut points = Vec::new();
        let mut order = Vec::new();
        for strand in 0..300 {
            // Some strands' segments are long enough for runs of four steps and more.
            let reach = if strand % 3 == 0 { 1.5 } else { 0.3 };
            let mut p = Vec3::new(3.0 * rnd(), 2.0 * rnd(), -8.0 + 2.0 * rnd());
            for k in 0..8 {
                if k < 7 {
                    order.push(points.len() as u32);
                }
                points.push(p);
                p += Vec3::new(reach * rnd(), reach * rnd(), 0.2 * rnd());
            }
        }
        // A thick lock, twelve layers of 20 strands, whose back layers lie behind pixels
        // the front ones have made opaque.
        let lock = points.len();
        for strand in 0..240 {
            let (y, z) = (-0.5 + 0.05 * (strand % 20) as f32, -6.0 - 0.01 * (strand / 20) as f32);
            for k in 0..4 {
                if k < 3 {
                    order.push(points.len() as u32);
                }
                points.push(Vec3::new(-0.6 + 0.4 * k as f32, y + 0.01 * rnd(), z));
            }
        }
        // Back to front is the caller's business; any fixed order will do here.
        order.reverse();
        let n = points.len();
        let radii: Vec<f32> = (0..n).map(|i| if i >= lock { 0.15 } else { 0.02 + 0.01 * (i % 5) as f32 }).collect();
        let colours: Vec<[f32; 4]> = (0..n).map(|i| [0.2 + 0.1 * (i % 7) as f32, 0.3, 0.4, 0.7]).collect();
        let quarters: Vec<[u32; 4]> =
            (0..n).map(|i| [256 + i as u32 % 50, 300, 200 | (256 << 10), 256 << 20]).collect();
        let mut background = Image::try_new(97, 71).unwrap();
        background.colour.fill(Vec3::splat(0.25));
        for (i, d) in background.depth.iter_mut().enumerate() {
            *d = if i % 3 == 0 { 7.5 } else { f32::INFINITY };
        }
        let draw = |threads: usize, opaque: bool, four_wide: bool, skip_hidden: bool| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let lines = WideLines {
                projection: &projection,
                points: &points,
                radii: &radii,
                colours: &colours,
                quarters: Some(&quarters),
                order: &order,
                line_width: 4.0,
                opaque,
                four_wide,
                skip_hidden,
            };
            let mut scratch = Scratch::default();
            let image = pool.install(|| lines.draw(Some(&background), &mut scratch)).unwrap();
            (image, scratch.hidden)
        };
        for opaque in [false, true] {
            let (one, hidden) = draw(1, opaque, true, true);
            assert!(one.colour.iter().filter(|c| (**c - Vec3::splat(0.25)).length() > 0.01).count() > 1000);
            // Blended strands pile up until some lie wholly behind opaque pixels.
            assert_eq!(hidden > 0, !opaque, "{hidden} segments passed over");
            // Four steps at a time or one by one, on any number of threads, hidden
            // segments passed over or not.
            for (threads, four_wide, skip) in
                [(2, true, true), (5, true, true), (1, false, true), (3, false, false), (2, true, false)]
            {
                let (other, _) = draw(threads, opaque, four_wide, skip);
                assert!(
                    one.colour == other.colour
                        && one.depth.iter().zip(&other.depth).all(|(a, b)| a.to_bits() == b.to_bits())
                );
            }
        }
    }

    #[test]
    fn seen_part_weighs_the_quarters_the_pixel_covers() {
        // Quarters 1, 2, 3, 4 (red): a pixel seeing the whole fibre gets their mean; one
        // seeing only the h > 0 half, the mean of the upper two.
        let pack = |r: f32| (r * 256.0) as u32;
        let q = Quarters::new([pack(1.0), pack(2.0), pack(3.0), pack(3.5)]);
        assert!((seen_part(0.0, 1.0 / 0.25, 1.0, &q).x - 9.5 / 4.0).abs() < 1e-5);
        // Half width 1 pixel, the pixel's box from 0 to 1: h from 0 to 1.
        assert!((seen_part(0.5, 1.0, 1.0, &q).x - 3.25).abs() < 1e-5);
        assert!((seen_part(0.5, 1.0, -1.0, &q).x - 1.5).abs() < 1e-5);
        assert_eq!(covered(0.0, 0.25), 0.5);
        assert_eq!(covered(2.0, 0.25), 0.0);
    }
}
