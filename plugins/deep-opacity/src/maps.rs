//! Building one light's maps from world-space strands (the two passes), and looking
//! points up in them.

use std::fmt;
use std::ops::Range;
use std::sync::Arc;
use std::time::Instant;

use grsh_engine::budget;
use grsh_engine::cube_faces::{
    clip_coords, clip_segment, dominant_face, near_depth, view_projection, WorldStrands, FACE_COUNT,
};
use grsh_engine::glam::{Mat4, Vec3};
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

/// One light's six faces (a face no hair reaches is empty).
struct LightMaps {
    light: Vec3,
    near: f32,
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
}

impl Raster {
    /// A point (relative to the light, radius `r`) in face `face`'s screen space.
    #[inline]
    fn to_screen(&self, c: Vec3, r: f32) -> Screen {
        let half = 0.5 * self.res as f32;
        let iw = 1.0 / c.z;
        Screen { x: (c.x * iw + 1.0) * half, y: (c.y * iw + 1.0) * half, w: c.z, width: 2.0 * r * iw * half, face: 0 }
    }

    /// A point (relative to the light, radius `r`) in the screen space of the face it lies
    /// in, or `None` at the light (within `near`) or when not finite.
    #[inline]
    fn project(&self, d: Vec3, r: f32) -> Option<Screen> {
        let face = dominant_face(d);
        let c = clip_coords(face, d);
        (c.is_finite() && c.z >= self.near).then(|| Screen { face: face as u32, ..self.to_screen(c, r) })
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
        for face in 0..FACE_COUNT {
            let (ca, cb) = (clip_coords(face, a), clip_coords(face, b));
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
        let (nx, ny) = (-dy / len, dx / len);
        for i in 0..steps {
            let t = (i as f32 + 0.5) * inv;
            // Depth and width linear along the segment rather than perspective-correct:
            // segments are short beside their distance, and it saves a division per sample.
            let width = (a.width + t * (b.width - a.width)).min(MAX_WIDTH_TEXELS);
            let (sx, sy) = (xa + t * dx, ya + t * dy);
            let w = a.w + t * (b.w - a.w);
            if width <= 1.0 {
                sample(sx, sy, step * width, w);
            } else {
                // Wider than a texel: spread across the strand so that no texel gets more
                // than its share.
                let across = ceil(width);
                let m = step * width / across as f32;
                for j in 0..across {
                    let o = width * ((j as f32 + 0.5) / across as f32 - 0.5);
                    sample(sx + o * nx, sy + o * ny, m, w);
                }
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
/// weights; a texel outside the map has weight 0 (and index 0).
#[inline]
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

/// A face's map while it is drawn, allocated on the first write.
#[derive(Clone, Debug, Default)]
struct Lazy<T>(Vec<T>);

impl<T: Copy + Default> Lazy<T> {
    #[inline]
    fn get(&mut self, len: usize, fill: T) -> &mut [T] {
        if self.0.is_empty() {
            self.0 = vec![fill; len];
        }
        &mut self.0
    }

    /// Merges `other` in texel by texel with `f`.
    fn merge(mut self, other: Lazy<T>, f: impl Fn(T, T) -> T) -> Lazy<T> {
        if other.0.is_empty() {
            return self;
        }
        if self.0.is_empty() {
            return other;
        }
        for (a, b) in self.0.iter_mut().zip(other.0) {
            *a = f(*a, b);
        }
        self
    }
}

type Faces<T> = [Lazy<T>; FACE_COUNT];

fn merge_faces<T: Copy + Default>(a: Faces<T>, b: Faces<T>, f: impl Fn(T, T) -> T + Copy) -> Faces<T> {
    let mut b = b.into_iter();
    a.map(|x| x.merge(b.next().unwrap_or_default(), f))
}

impl LightMaps {
    fn render(light: Vec3, options: &DeepOpacityOptions, hair: &WorldStrands) -> LightMaps {
        let res = options.resolution as usize;
        let layers = options.layers as usize;
        let near = near_depth(light);
        let raster = Raster { res, near };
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

        // Per-chunk maps merged by minimum and by integer sum, so the maps do not depend on
        // the thread count.
        let chunk_len = hair.chunk_len(res * res * 4 * layers);
        // Every point projected once into the face it lies in: most segments have both
        // ends in one face and need no clipping or division of their own, in either pass.
        let projected: Vec<Option<Screen>> =
            hair.points.par_iter().with_min_len(4096).map(|p| raster.project(p.truncate() - light, p.w)).collect();
        let walk = |chunk: &[Range<u32>], mut emit: &mut dyn FnMut(usize, Screen, Screen)| {
            for strand in chunk {
                let at = |i: usize| {
                    let p = hair.points[i];
                    (p.truncate() - light, p.w, projected[i])
                };
                let mut a = at(strand.start as usize);
                for i in strand.start as usize + 1..strand.end as usize {
                    let b = at(i);
                    raster.faces(a, b, &mut emit);
                    a = b;
                }
            }
        };

        // 1. The nearest depth of the hair's samples per texel.
        let depth: Faces<f32> = hair
            .strands
            .par_chunks(chunk_len)
            .map(|chunk| {
                let mut maps: Faces<f32> = Default::default();
                walk(chunk, &mut |face, a, b| {
                    let map = maps[face].get(res * res, f32::INFINITY);
                    raster.samples(a, b, |sx, sy, _, w| {
                        if let Some(t) = nearest(res, sx, sy) {
                            map[t] = map[t].min(w);
                        }
                    });
                });
                maps
            })
            .reduce(Default::default, |a, b| merge_faces(a, b, f32::min));

        // 2. Coverage per layer behind that depth, in fixed point.
        let coverage: Faces<u32> = hair
            .strands
            .par_chunks(chunk_len)
            .map(|chunk| {
                let mut maps: Faces<u32> = Default::default();
                walk(chunk, &mut |face, a, b| {
                    let d0 = &depth[face].0;
                    let map = maps[face].get(res * res * layers, 0);
                    raster.samples(a, b, |sx, sy, mass, w| {
                        // The layer is chosen once per sample, behind the first depth of
                        // the texel the sample lies in (which the sample itself wrote to in
                        // the first pass, so it is never behind the sample), and its four
                        // texels all get the sample's coverage in that layer.
                        let Some(centre) = nearest(res, sx, sy) else { return };
                        let k = layer_of(&bounds, w - d0[centre]);
                        let (texels, weights) = bilinear(res, sx, sy);
                        let q = mass * COVERAGE_SCALE;
                        for (t, weight) in texels.into_iter().zip(weights) {
                            let c = &mut map[t * layers + k];
                            *c = c.saturating_add((q * weight + 0.5) as u32);
                        }
                    });
                });
                maps
            })
            .reduce(Default::default, |a, b| merge_faces(a, b, u32::saturating_add));

        // Finished: optical depth of the layers up to each one.
        let scale = options.absorption / COVERAGE_SCALE;
        let mut coverage = coverage.into_iter();
        let faces = depth.map(|d| {
            let c = coverage.next().unwrap_or_default().0;
            let mut opacity = vec![0.0f32; c.len()];
            opacity.par_chunks_mut(layers).zip(c.par_chunks(layers)).with_min_len(4096).for_each(|(o, c)| {
                let mut sum = 0u64;
                for (o, &c) in o.iter_mut().zip(c) {
                    sum += u64::from(c);
                    *o = sum as f32 * scale;
                }
            });
            FaceMaps { depth: if opacity.is_empty() { Vec::new() } else { d.0 }, opacity }
        });
        LightMaps { light, near, bounds, faces }
    }

    /// Optical depth in front of `delta` behind the first hair, for a texel (or a
    /// filtered mix of texels) whose layers up to each one hold `cum`.
    #[inline]
    fn optical_depth(&self, cum: &[f32], delta: f32) -> f32 {
        let layers = cum.len();
        if delta <= 0.0 {
            return 0.0;
        }
        let b = &self.bounds;
        if delta >= b[layers] {
            return cum[layers - 1];
        }
        let k = layer_of(b, delta);
        let before = if k == 0 { 0.0 } else { cum[k - 1] };
        let f = ((delta - b[k]) / (b[k + 1] - b[k])).clamp(0.0, 1.0);
        before + f * (cum[k] - before)
    }

    fn visibility(&self, point: Vec3, options: &DeepOpacityOptions) -> f32 {
        let d = point - self.light;
        let face_index = dominant_face(d);
        let c = clip_coords(face_index, d);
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
        let tau = self.optical_depth(cum, c.z - d0 * (1.0 + options.depth_bias));
        (-tau).exp().clamp(0.0, 1.0)
    }
}

/// The provider: one light's maps per light, in the render's light order.
pub struct DeepOpacityMaps {
    lights: Vec<LightMaps>,
    options: DeepOpacityOptions,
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
        // The finished maps of the faces hair reaches (at most six per light), plus the
        // per-chunk maps while drawing (bounded to half a gigabyte).
        let res = f64::from(options.resolution);
        let per_light = 6.0 * res * res * 4.0 * (1.0 + f64::from(options.layers));
        budget::check(
            "deep-opacity maps",
            per_light * lights.len() as f64 + f64::from(512u32 << 20),
            "lower `resolution` or `layers`",
        )?;
        let hair = WorldStrands::new(occluders, "deep-opacity")?;
        let maps = lights.iter().map(|l| LightMaps::render(l.position.as_vec3(), &options, &hair)).collect();
        Ok(DeepOpacityMaps {
            lights: maps,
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
        (&l.faces[face], view_projection(face, l.light, l.near))
    }
}

impl ShadowProvider for DeepOpacityMaps {
    /// See the crate docs; a light index out of range is lit.
    fn visibility(&self, light: usize, point: Vec3) -> f32 {
        self.lights.get(light).map_or(1.0, |l| l.visibility(point, &self.options))
    }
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
        let raster = Raster { res: 64, near: 1e-4 };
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
}
