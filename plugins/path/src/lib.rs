//! `grsh-path`: a unidirectional path tracer (the renderer `path`) with the Chiang et al.
//! 2016 hair BSDF ([`hair_bsdf`]), over any [`Accelerator`].
//!
//! # What it computes
//!
//! Radiance along camera rays, as Mitsuba 3's `path` integrator does, so that its images
//! can be compared with Mitsuba's pixel by pixel:
//! - **Camera**: the A4 pinhole camera; each sample is a uniformly random position in its
//!   pixel (a box filter), so a pixel is the mean radiance over its footprint.
//! - **Lights**: `gr.light` point lights give `colour × attenuation(d)` at distance `d` (with
//!   falloff {0, 0, 1} that is a physical point light of intensity `colour`, W/sr); the
//!   frame's `ambient` is the radiance of every ray that escapes (a constant environment,
//!   seen directly by camera rays that miss).
//! - **Estimator**: at each vertex, next-event estimation to one emitter chosen uniformly
//!   among the point lights and the environment (as Mitsuba chooses: one shadow ray per
//!   vertex; the environment's direction is uniform on the sphere); then a BSDF-sampled
//!   direction. Environment light reached by BSDF sampling and by light sampling is
//!   weighted by the power heuristic (multiple importance sampling). Russian roulette from `rr_depth`
//!   vertices on (probability `min(max(throughput), 0.95)`), as Mitsuba.
//! - **Depth**: `max_depth` counts path vertices as Mitsuba does: 1 shows only what camera
//!   rays see of the environment, 2 adds direct lighting, 3 one bounce, and so on.
//! - **Materials**: curves (hair) with a hair material (`gr.hair_material`) scatter with the
//!   Chiang BSDF; curves without one use the strand's own colour inverted to absorption
//!   with the default roughness. Other geometry is Lambertian with albedo `kd` (BRDF
//!   kd/π) plus, where `ks` is not black, a normalised Phong lobe `ks·(n+2)/(2π)·cos^n α`
//!   about the mirror direction (`n` the shininess).
//! - **Curves** are one-sided (the accelerator culls fibre insides, as Mitsuba does), so a
//!   path that enters a fibre leaves through it. A hit's offset across the fibre, `h`, and
//!   the fibre frame come from the hit point, the segment's axis and its tangent (root to
//!   tip). The `hair_frame` option `mitsuba` builds the frame from the normal alone instead,
//!   as Mitsuba 3.9's `linearcurve` does, to compare with its images (see [`HairFrame`]).
//!
//! # Determinism and progress
//!
//! Every random number of sample `s` of pixel `(x, y)` comes from one PCG32 stream seeded by
//! hashing `(seed, x, y, s)`, so the image does not depend on the thread count, on the order
//! tiles finish in, or on how samples are split into passes. Samples are taken in passes of
//! 1, 1, 2, 4, ... per pixel; after each pass the progress receiver gets the image so far
//! (`Progress::partial`), and between tiles the renderer checks for cancellation.

pub mod hair_bsdf;

use std::f32::consts::{FRAC_1_PI, PI, TAU};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use grsh_engine::glam::{Mat4, Vec3};
use grsh_engine::{
    CurveSet, EngineError, Geometry, HairMaterial, Hit, Image, ParamSpec, ParamValue, Pigment, PixelMeaning, Plugin,
    PointLight, Ray, Registry, RenderContext, RenderJob, RenderOutput, RenderStats, Renderer, Result, SceneGeometry,
    TraceableScene,
};
use rayon::prelude::*;

use crate::hair_bsdf::{hair_frame, offset_h, HairBsdf, HairBsdfWo, HairModel, HairParams};

/// Registers [`PathTracer`].
#[derive(Debug, Default)]
pub struct PathPlugin;

impl Plugin for PathPlugin {
    fn name(&self) -> &'static str {
        "path"
    }
    fn build(&self, registry: &mut Registry) -> Result<()> {
        registry.register_renderer(PathTracer::default())
    }
}

/// The path tracer; see the crate docs.
#[derive(Debug)]
pub struct PathTracer {
    specs: Vec<ParamSpec>,
}

impl Default for PathTracer {
    fn default() -> Self {
        PathTracer {
            specs: vec![
                ParamSpec::optional(
                    "max_depth",
                    ParamValue::Count(16),
                    "longest path in vertices, as Mitsuba counts them: 1 = only what camera rays see of the environment, 2 = direct light",
                ),
                ParamSpec::optional(
                    "rr_depth",
                    ParamValue::Count(5),
                    "vertices after which Russian roulette may end a path (unbiased)",
                ),
                ParamSpec::optional(
                    "hair_frame",
                    ParamValue::Text("fibre".into()),
                    "how a fibre hit's BSDF frame is oriented: \"fibre\" (along the fibre, cuticle scales towards the tip on every side) or \"mitsuba\" (Mitsuba 3.9's linearcurve frame, built from the normal alone, for comparing with its renders)",
                ),
            ],
        }
    }
}

/// Pixels on a side of the square tiles threads take in turn.
const TILE: u32 = 16;

/// How far a ray leaving a surface starts from it: the relative precision of `f32`
/// positions (surfaces) plus, for fibres, nothing more (insides are culled).
#[inline]
fn offset_scale(p: Vec3) -> f32 {
    1e-5 * (1.0 + p.abs().max_element())
}

// ---- random numbers -------------------------------------------------------------------------

/// PCG32 (O'Neill 2014): small, fast, and good enough for Monte Carlo.
struct Pcg(u64);

impl Pcg {
    const MUL: u64 = 6364136223846793005;
    const INC: u64 = 1442695040888963407;

    /// The stream of one sample: a hash of everything that names it.
    fn for_sample(seed: u64, x: u32, y: u32, s: u32) -> Pcg {
        let mut h = splitmix(seed ^ 0x9e37_79b9_7f4a_7c15);
        h = splitmix(h ^ (u64::from(x) | (u64::from(y) << 32)));
        h = splitmix(h ^ u64::from(s));
        let mut p = Pcg(0);
        p.next_u32();
        p.0 = p.0.wrapping_add(h);
        p.next_u32();
        p
    }

    #[inline]
    fn next_u32(&mut self) -> u32 {
        let old = self.0;
        self.0 = old.wrapping_mul(Pcg::MUL).wrapping_add(Pcg::INC);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }

    /// Uniform in [0, 1).
    #[inline]
    fn next(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }
}

#[inline]
fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

// ---- scene shading data -----------------------------------------------------------------------

/// A fibre's absorption: one for the whole instance, or each strand's own colour.
enum Absorption {
    Fixed,
    /// Shared by every instance of one prototype with the same material, so a hair
    /// drawn under thousands of parents holds one table, not thousands.
    PerStrand(Arc<Vec<Vec3>>),
}

/// What shading a curve instance needs.
struct HairShading {
    curves: Arc<CurveSet>,
    /// (strand, first point) of each segment, in accelerator part order.
    segments: SegmentTable,
    model: HairModel,
    absorption: Absorption,
    world_from_object: Mat4,
}

/// What shading a surface instance needs.
struct SurfaceShading {
    kd: Vec3,
    ks: Vec3,
    exponent: f32,
    /// Probability of sampling the diffuse lobe (by the lobes' luminance).
    p_diffuse: f32,
}

enum Shading {
    Surface(SurfaceShading),
    Hair(Box<HairShading>),
}

fn luminance(c: Vec3) -> f32 {
    c.dot(Vec3::new(0.212_671, 0.715_160, 0.072_169))
}

fn hair_params(m: &HairMaterial, colour: Vec3) -> HairParams {
    match m.pigment {
        Pigment::Melanin { eumelanin, pheomelanin } => {
            HairParams::from_melanin(eumelanin, pheomelanin, m.roughness, m.azimuthal_roughness, m.tilt, m.ior)
        }
        Pigment::Colour(c) => HairParams::from_colour(c, m.roughness, m.azimuthal_roughness, m.tilt, m.ior),
        Pigment::StrandColour => HairParams::from_colour(colour, m.roughness, m.azimuthal_roughness, m.tilt, m.ior),
    }
}

/// A scattering event at a hit, in world directions. For fibres the BSDF has its `wo`
/// bound once per vertex ([`HairBsdfWo`]), since light sampling and BSDF sampling share it.
struct Vertex<'a> {
    p: Vec3,
    /// Outward geometric normal (for fibres, from the axis to the hit point): rays leave
    /// on its sides and surfaces scatter only on the side the ray arrived from.
    n: Vec3,
    /// The normal the surface BSDF is evaluated about, on the side of `n`: a smooth mesh's
    /// interpolated vertex normal, else `n`.
    ns: Vec3,
    /// Unit direction towards where the light goes (the previous vertex).
    wo: Vec3,
    kind: VertexKind<'a>,
}

enum VertexKind<'a> {
    Surface(&'a SurfaceShading),
    Hair { bsdf: HairBsdfWo<'a>, frame: (Vec3, Vec3, Vec3) },
}

impl Vertex<'_> {
    #[inline]
    fn local(frame: &(Vec3, Vec3, Vec3), w: Vec3) -> Vec3 {
        Vec3::new(frame.0.dot(w), frame.1.dot(w), frame.2.dot(w))
    }

    #[inline]
    fn world(frame: &(Vec3, Vec3, Vec3), l: Vec3) -> Vec3 {
        frame.0 * l.x + frame.1 * l.y + frame.2 * l.z
    }

    /// The integrand weight per solid angle (cosine inside) and the sampling density of
    /// `wi`, for light leaving towards `wo`.
    fn eval_pdf(&self, wi: Vec3) -> (Vec3, f32) {
        let wo = self.wo;
        match &self.kind {
            VertexKind::Hair { bsdf, frame } => bsdf.eval_pdf(Vertex::local(frame, wi)),
            VertexKind::Surface(s) => {
                // The side test is geometric, so no light leaks through a smooth mesh; the
                // lobes and the cosine are about the shading normal.
                let cos_i = self.ns.dot(wi);
                if self.n.dot(wi) <= 0.0 || self.n.dot(wo) <= 0.0 || cos_i <= 0.0 || self.ns.dot(wo) <= 0.0 {
                    return (Vec3::ZERO, 0.0);
                }
                let mut f = s.kd * FRAC_1_PI;
                let mut pdf = s.p_diffuse * cos_i * FRAC_1_PI;
                if s.p_diffuse < 1.0 {
                    let r = 2.0 * self.ns.dot(wo) * self.ns - wo;
                    let c = r.dot(wi).max(0.0);
                    let lobe = c.powf(s.exponent) * (s.exponent + 2.0) / TAU;
                    f += s.ks * lobe;
                    pdf += (1.0 - s.p_diffuse) * c.powf(s.exponent) * (s.exponent + 1.0) / TAU;
                }
                (f * cos_i, pdf)
            }
        }
    }

    /// A direction `wi` drawn by the BSDF, its weight (eval/pdf) and its density.
    fn sample(&self, rng: &mut Pcg) -> Option<(Vec3, Vec3, f32)> {
        let wo = self.wo;
        match &self.kind {
            VertexKind::Hair { bsdf, frame } => {
                let u = [rng.next(), rng.next(), rng.next(), rng.next()];
                let s = bsdf.sample(u)?;
                Some((Vertex::world(frame, s.wi), s.weight, s.pdf))
            }
            VertexKind::Surface(s) => {
                let (u0, u1, u2) = (rng.next(), rng.next(), rng.next());
                let wi = if u0 < s.p_diffuse {
                    // Cosine-weighted hemisphere about the normal.
                    let r = u1.sqrt();
                    let phi = TAU * u2;
                    let z = (1.0 - u1).max(0.0).sqrt();
                    let (t, b) = self.ns.any_orthonormal_pair();
                    t * (r * phi.cos()) + b * (r * phi.sin()) + self.ns * z
                } else {
                    // Phong lobe about the mirror direction.
                    let r = 2.0 * self.ns.dot(wo) * self.ns - wo;
                    let cos_a = u1.powf(1.0 / (s.exponent + 1.0));
                    let sin_a = (1.0 - cos_a * cos_a).max(0.0).sqrt();
                    let phi = TAU * u2;
                    let (t, b) = r.any_orthonormal_pair();
                    t * (sin_a * phi.cos()) + b * (sin_a * phi.sin()) + r * cos_a
                };
                let (f, pdf) = self.eval_pdf(wi);
                if pdf <= 0.0 || !pdf.is_finite() {
                    return None;
                }
                Some((wi, f / pdf, pdf))
            }
        }
    }

    /// Where a ray leaving towards `w` starts: off the surface on `w`'s side.
    #[inline]
    fn spawn(&self, w: Vec3) -> Vec3 {
        let e = offset_scale(self.p);
        if self.n.dot(w) >= 0.0 {
            self.p + self.n * e
        } else {
            self.p - self.n * e
        }
    }
}

/// Per-render constants.
struct Scene<'a> {
    trace: &'a dyn TraceableScene,
    instances: Vec<Shading>,
    lights: &'a [PointLight],
    ambient: Vec3,
    max_depth: u32,
    rr_depth: u32,
    hair_frame: HairFrame,
}

/// How the BSDF frame of a fibre hit is oriented (the renderer's `hair_frame`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum HairFrame {
    /// Along the fibre, from tip to root, the same on every side of it: the physical choice,
    /// since cuticle scales point the same way all round a hair.
    Fibre,
    /// Mitsuba 3.9's: its `linearcurve` leaves `dp_du` zero, so the shading frame comes from
    /// the normal alone (Duff et al. 2017's orthonormal basis) and the BSDF's longitudinal
    /// axis is that basis' second vector. For fibres along y that is ±y, its sign following
    /// the normal's z: the tilt flips between a fibre's two sides, and fibres across y get an
    /// axis that is not theirs. Only for comparing with Mitsuba's images.
    Mitsuba,
}

impl HairFrame {
    const NAMES: [&'static str; 2] = ["fibre", "mitsuba"];

    fn from_name(name: &str) -> Option<HairFrame> {
        match name {
            "fibre" => Some(HairFrame::Fibre),
            "mitsuba" => Some(HairFrame::Mitsuba),
            _ => None,
        }
    }
}

/// Mitsuba's `coordinate_system(n)` (Duff et al. 2017, "Building an orthonormal basis,
/// revisited"): the second vector `t` of the basis (s, t, n); `s = t × n`.
#[inline]
fn duff_t(n: Vec3) -> Vec3 {
    let sign = if n.z.is_sign_negative() { -1.0 } else { 1.0 };
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    Vec3::new(b, sign + n.y * n.y * a, -n.y)
}

/// The power heuristic (β = 2).
#[inline]
fn mis(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 {
        a2 / (a2 + b2)
    } else {
        0.0
    }
}

const ENV_PDF: f32 = 1.0 / (4.0 * PI);

fn uniform_sphere(u0: f32, u1: f32) -> Vec3 {
    let z = 1.0 - 2.0 * u0;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = TAU * u1;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// One tile's result of a pass: its corner, each pixel's radiance sum and nearest depth,
/// and its counters.
type TileResult = (u32, u32, Vec<(Vec3, f32)>, Counts);

/// (strand, first point) of every segment of a curve set, in accelerator part order.
type SegmentTable = Arc<Vec<(u32, u32)>>;

/// Counters of one tile.
#[derive(Default, Clone, Copy)]
struct Counts {
    rays: u64,
    shadow_rays: u64,
}

impl Scene<'_> {
    /// The scattering event at `hit` of `ray`, or `None` where the hit has nothing to shade.
    fn vertex(&self, ray: &Ray, hit: &Hit) -> Option<Vertex<'_>> {
        let p = ray.origin + ray.direction * hit.t;
        let wo = -ray.direction.normalize();
        match self.instances.get(hit.instance as usize)? {
            Shading::Surface(s) => {
                let n = hit.normal.normalize_or_zero();
                if n == Vec3::ZERO {
                    return None;
                }
                let ns = hit.shading_normal.normalize_or_zero();
                let ns = if ns == Vec3::ZERO { n } else { ns };
                // Shade the side the ray arrives from (meshes have no inside); the
                // accelerator gives both normals on one side, so they turn together.
                let (n, ns) = if n.dot(ray.direction) > 0.0 { (-n, -ns) } else { (n, ns) };
                Some(Vertex { p, n, ns, wo, kind: VertexKind::Surface(s) })
            }
            Shading::Hair(h) => {
                let &(strand, first) = h.segments.get(hit.part as usize)?;
                let a = h.world_from_object.transform_point3(h.curves.points[first as usize].0);
                let b = h.world_from_object.transform_point3(h.curves.points[first as usize + 1].0);
                let axis = b - a;
                let len2 = axis.length_squared();
                if len2 <= 0.0 {
                    return None;
                }
                let t = ((p - a).dot(axis) / len2).clamp(0.0, 1.0);
                let n = (p - (a + axis * t)).normalize_or_zero();
                let n = if n == Vec3::ZERO { -ray.direction.normalize() } else { n };
                // With `fibre` the BSDF's frame runs from tip to root: in that orientation
                // its tilt shifts R towards the root, as cuticle scales do, and it is the
                // one Mitsuba 3.9's frame takes on the side of a hanging fibre that faces
                // +z (the swatch reference at max_depth 2: 0.4 % apart this way, 30 % the
                // other). Mitsuba flips it on the far side (see `HairFrame::Mitsuba`),
                // which is why light that crosses the swatch comes out 2 % redder there.
                let tangent = match self.hair_frame {
                    HairFrame::Fibre => -axis / len2.sqrt(),
                    HairFrame::Mitsuba => duff_t(n),
                };
                let d = ray.direction.normalize();
                let frame = hair_frame(tangent, n);
                let mut bsdf = HairBsdf::new(&h.model, offset_h(d, tangent, n));
                if let Absorption::PerStrand(s) = &h.absorption {
                    bsdf = bsdf.with_sigma_a(s[strand as usize]);
                }
                let bsdf = bsdf.with_wo(Vertex::local(&frame, wo));
                Some(Vertex { p, n, ns: n, wo, kind: VertexKind::Hair { bsdf, frame } })
            }
        }
    }

    /// Radiance along a camera ray; also the distance to its first hit.
    fn radiance(&self, camera_ray: Ray, rng: &mut Pcg, counts: &mut Counts) -> (Vec3, f32) {
        let mut ray = camera_ray;
        let mut throughput = Vec3::ONE;
        let mut result = Vec3::ZERO;
        let mut prev_pdf = 0.0f32;
        let mut prev_delta = true;
        let mut first_depth = f32::INFINITY;
        let env = self.ambient.max_element() > 0.0;
        let mut depth = 0u32;
        loop {
            counts.rays += 1;
            let hit = self.trace.intersect(&ray, 0.0, f32::INFINITY);
            let Some(hit) = hit else {
                if env {
                    let emitters = (self.lights.len() + 1) as f32;
                    let w = if prev_delta { 1.0 } else { mis(prev_pdf, ENV_PDF / emitters) };
                    result += throughput * self.ambient * w;
                }
                break;
            };
            if depth == 0 {
                first_depth = hit.t * ray.direction.length();
            }
            if depth + 1 >= self.max_depth {
                break;
            }
            let Some(v) = self.vertex(&ray, &hit) else { break };

            // Next-event estimation to one emitter, chosen uniformly among the point lights
            // and the environment (as Mitsuba chooses): one shadow ray per vertex.
            let emitters = self.lights.len() + usize::from(env);
            if emitters > 0 {
                let pick = ((rng.next() * emitters as f32) as usize).min(emitters - 1);
                let (u0, u1) = (rng.next(), rng.next());
                let count = emitters as f32;
                if let Some(light) = self.lights.get(pick) {
                    let to = light.position.as_vec3() - v.p;
                    let d = to.length();
                    if d > 0.0 && d.is_finite() {
                        let wi = to / d;
                        let (f, _) = v.eval_pdf(wi);
                        if f.max_element() > 0.0 {
                            let origin = v.spawn(wi);
                            counts.shadow_rays += 1;
                            let dist = (light.position.as_vec3() - origin).length();
                            if !self.trace.occluded(&Ray { origin, direction: wi }, 0.0, dist * (1.0 - 1e-4)) {
                                result += throughput * f * light.colour * (light.attenuation(d) * count);
                            }
                        }
                    }
                } else {
                    let wi = uniform_sphere(u0, u1);
                    let (f, pdf) = v.eval_pdf(wi);
                    if f.max_element() > 0.0 {
                        counts.shadow_rays += 1;
                        if !self.trace.occluded(&Ray { origin: v.spawn(wi), direction: wi }, 0.0, f32::INFINITY) {
                            let light_pdf = ENV_PDF / count;
                            result += throughput * f * self.ambient * (mis(light_pdf, pdf) / light_pdf);
                        }
                    }
                }
            }

            // The next direction.
            let Some((wi, weight, pdf)) = v.sample(rng) else { break };
            throughput *= weight;
            prev_pdf = pdf;
            prev_delta = false;
            ray = Ray { origin: v.spawn(wi), direction: wi };
            depth += 1;
            let t_max = throughput.max_element();
            if !(t_max > 0.0 && t_max.is_finite()) {
                break;
            }
            if depth >= self.rr_depth {
                let q = t_max.min(0.95);
                if rng.next() >= q {
                    break;
                }
                throughput /= q;
            }
        }
        (result, first_depth)
    }
}

impl Renderer for PathTracer {
    fn name(&self) -> &str {
        "path"
    }

    fn summary(&self) -> &str {
        "physically based path tracer: Chiang hair BSDF on the strands, Lambert + normalised Phong surfaces, point lights and the ambient environment, progressive"
    }

    fn params(&self) -> &[ParamSpec] {
        &self.specs
    }

    fn pixel_meaning(&self) -> PixelMeaning {
        PixelMeaning::Radiance
    }

    fn renders_windows(&self) -> bool {
        true
    }

    fn render(&self, job: &RenderJob<'_>, ctx: &RenderContext<'_>) -> Result<RenderOutput> {
        job.camera.validate().map_err(EngineError::InvalidScene)?;
        let mut image = Image::try_new(job.width, job.height)?;
        let max_depth = u32::try_from(ctx.params.count("max_depth")?).unwrap_or(u32::MAX);
        let rr_depth = u32::try_from(ctx.params.count("rr_depth")?).unwrap_or(u32::MAX);
        let frame_name = ctx.params.text("hair_frame")?;
        let hair_frame = HairFrame::from_name(frame_name).ok_or_else(|| {
            EngineError::Param(format!(
                "`hair_frame` must be one of {}, got {frame_name:?}",
                HairFrame::NAMES.map(|n| format!("\"{n}\"")).join(", ")
            ))
        })?;

        let build_start = Instant::now();
        let geometry = SceneGeometry::from_flat(job.scene)?;
        let built;
        let trace: &dyn TraceableScene = match ctx.prebuilt {
            Some(s) => s,
            None => {
                built = ctx.accelerator.build(&geometry)?;
                built.as_ref()
            }
        };
        let instances = shading(job, &geometry);
        let build_seconds = build_start.elapsed().as_secs_f64();
        let scene =
            Scene { trace, instances, lights: job.lights, ambient: job.ambient, max_depth, rr_depth, hair_frame };

        let trace_start = Instant::now();
        ctx.accelerator.prepare_thread();
        rayon::broadcast(|_| ctx.accelerator.prepare_thread());
        let gen = job.camera.rays(job.width, job.height);
        let spp = job.options.samples_per_pixel.max(1);
        let seed = job.options.seed;
        let (w, h) = (job.width, job.height);
        // A window (a tile of a larger render) keeps the tiles it meets and, in them, its
        // own pixels: every sample's random numbers come from (seed, x, y, s) alone.
        let window = job.window.unwrap_or(grsh_engine::PixelRect::whole(w, h));
        let tiles: Vec<(u32, u32)> = (0..h.div_ceil(TILE))
            .flat_map(|ty| (0..w.div_ceil(TILE)).map(move |tx| (tx * TILE, ty * TILE)))
            .filter(|&(x0, y0)| window.meets(x0, y0, TILE, TILE))
            .collect();

        // Passes of 1, 1, 2, 4, ... samples, so a window sees the picture early.
        let mut passes = Vec::new();
        let mut done = 0u32;
        let mut next = 1u32;
        while done < spp {
            let n = next.min(spp - done);
            passes.push((done, n));
            done += n;
            if passes.len() > 1 {
                next = next.saturating_mul(2);
            }
        }
        let mut sum = vec![Vec3::ZERO; (w as usize) * (h as usize)];
        let mut depth = vec![f32::INFINITY; sum.len()];
        let mut counts = Counts::default();
        ctx.progress.start("path tracing", u64::from(spp) * tiles.len() as u64);
        let cancelled = AtomicBool::new(false);
        for &(first, n) in &passes {
            let results: Vec<TileResult> = tiles
                .par_iter()
                .map(|&(x0, y0)| {
                    if cancelled.load(Ordering::Relaxed) || ctx.progress.cancelled() {
                        cancelled.store(true, Ordering::Relaxed);
                        return (x0, y0, Vec::new(), Counts::default());
                    }
                    let tw = TILE.min(w - x0);
                    let th = TILE.min(h - y0);
                    let mut c = Counts::default();
                    let mut px = Vec::with_capacity((tw * th) as usize);
                    for y in y0..y0 + th {
                        for x in x0..x0 + tw {
                            let mut s_sum = Vec3::ZERO;
                            let mut d_min = f32::INFINITY;
                            if !window.contains(x, y) {
                                px.push((Vec3::ZERO, f32::INFINITY));
                                continue;
                            }
                            for s in first..first + n {
                                let mut rng = Pcg::for_sample(seed, x, y, s);
                                let fx = x as f32 + rng.next();
                                let fy = y as f32 + rng.next();
                                let ray = Ray { origin: gen.origin, direction: gen.direction(fx, fy) };
                                let (l, d) = scene.radiance(ray, &mut rng, &mut c);
                                // A sample that went wrong numerically counts as black
                                // rather than poisoning the pixel.
                                if l.is_finite() {
                                    s_sum += l;
                                }
                                d_min = d_min.min(d);
                            }
                            px.push((s_sum, d_min));
                        }
                    }
                    ctx.progress.advance(u64::from(n));
                    (x0, y0, px, c)
                })
                .collect();
            if cancelled.load(Ordering::Relaxed) {
                ctx.progress.finish();
                return Err(EngineError::Cancelled);
            }
            for (x0, y0, px, c) in results {
                counts.rays += c.rays;
                counts.shadow_rays += c.shadow_rays;
                let tw = TILE.min(w - x0);
                for (i, (l, d)) in px.into_iter().enumerate() {
                    let x = x0 + i as u32 % tw;
                    let y = y0 + i as u32 / tw;
                    let idx = (y as usize) * (w as usize) + x as usize;
                    sum[idx] += l;
                    depth[idx] = depth[idx].min(d);
                }
            }
            let scale = 1.0 / (first + n) as f32;
            for (i, s) in sum.iter().enumerate() {
                image.colour[i] = *s * scale;
                image.depth[i] = depth[i];
            }
            if first + n < spp {
                ctx.progress.partial(&image, first + n);
            }
        }
        ctx.progress.finish();
        let stats = RenderStats {
            build_seconds,
            trace_seconds: trace_start.elapsed().as_secs_f64(),
            primary_rays: u64::from(window.width) * u64::from(window.height) * u64::from(spp),
            shadow_rays: counts.shadow_rays,
            threads: rayon::current_num_threads(),
        };
        Ok(RenderOutput { image, stats })
    }
}

/// Shading data for every instance of the scene.
fn shading(job: &RenderJob<'_>, geometry: &SceneGeometry) -> Vec<Shading> {
    // Segment tables are shared between instances of one prototype, and so are the
    // per-strand absorption tables of instances that share a material.
    let mut segments: Vec<Option<SegmentTable>> = vec![None; geometry.prototypes.len()];
    let mut absorptions: Vec<Vec<(HairMaterial, Arc<Vec<Vec3>>)>> = vec![Vec::new(); geometry.prototypes.len()];
    job.scene
        .instances
        .iter()
        .map(|inst| {
            let material = inst.surface_material();
            match &geometry.prototypes[inst.prototype] {
                Geometry::Curves(c) => {
                    let seg = segments[inst.prototype].get_or_insert_with(|| Arc::new(c.segments().collect())).clone();
                    let hm = inst
                        .material
                        .and_then(|m| m.hair)
                        .unwrap_or(HairMaterial { pigment: Pigment::StrandColour, ..HairMaterial::default() });
                    let model = HairModel::new(&hair_params(&hm, Vec3::splat(0.5)));
                    let absorption = match hm.pigment {
                        Pigment::StrandColour => {
                            let cached = &mut absorptions[inst.prototype];
                            let table = match cached.iter().find(|(m, _)| *m == hm) {
                                Some((_, table)) => table.clone(),
                                None => {
                                    let mut v: Vec<Vec3> = c
                                        .strand_colours
                                        .iter()
                                        .map(|rgba| hair_params(&hm, Vec3::new(rgba[0], rgba[1], rgba[2])).sigma_a)
                                        .collect();
                                    v.resize(v.len().max(c.strand_count()), model.sigma_a());
                                    let table = Arc::new(v);
                                    cached.push((hm, table.clone()));
                                    table
                                }
                            };
                            Absorption::PerStrand(table)
                        }
                        _ => Absorption::Fixed,
                    };
                    Shading::Hair(Box::new(HairShading {
                        curves: c.clone(),
                        segments: seg,
                        model,
                        absorption,
                        world_from_object: inst.world_from_object.as_mat4(),
                    }))
                }
                _ => {
                    let (kd, ks) = (material.kd.max(Vec3::ZERO), material.ks.max(Vec3::ZERO));
                    let (ld, ls) = (luminance(kd), luminance(ks));
                    let p_diffuse = if ld + ls > 0.0 { ld / (ld + ls) } else { 1.0 };
                    Shading::Surface(SurfaceShading { kd, ks, exponent: material.shininess.max(0.0), p_diffuse })
                }
            }
        })
        .collect()
}
