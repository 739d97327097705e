//! Growing strands: follicles, field evaluation, the cantilever model, collision and
//! clipping.

use std::f64::consts::TAU;
use std::sync::Arc;
use std::time::Instant;

use grsh_engine::glam::{DVec3, Vec3};
use grsh_engine::{Collider, CurveSet, EngineError, FieldError, Result, Returns, ScriptFn, StrandRoots};
use rayon::prelude::*;

use crate::follicles::{meridian_south, surface_normal, Follicle, Layout};
use crate::rng::SplitMix64;
use grsh_engine::spatial::PointGrid;

use crate::spec::{param_error, Fields, HairSpec, NumberField, Plane, PlanesField, VectorField};

/// How often a point found inside a collider is resolved and re-measured before the
/// tangent-step fallback.
const RESOLVE_TRIES: usize = 4;
/// Outward bias of the fallback's tangent step (a fraction of the segment length).
const FALLBACK_LIFT: f64 = 1e-3;

/// What one growth measured.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GrowStats {
    /// Follicles of the distribution, before clipping.
    pub follicles: u64,
    /// Strands grown (follicles whose root was not clipped away).
    pub strands: u64,
    /// Line segments in all strands.
    pub segments: u64,
    /// Strands removed because their root lay on a cut side.
    pub removed: u64,
    /// Strands truncated by a clipping plane.
    pub truncated: u64,
    /// Strand points that collision moved out of a collider.
    pub collisions: u64,
    /// Wall time of the whole growth, seconds.
    pub seconds: f64,
    /// Wall time spent inside script functions, seconds.
    pub script_seconds: f64,
    /// Calls of `ScriptFunction::call` or `call_rows`.
    pub script_calls: u64,
    /// Argument rows passed to script functions (one per evaluated value).
    pub script_rows: u64,
    /// Guide strands grown (0 without `guides`): the others follow them.
    pub guides: u64,
}

/// Grown strands, in the hair's object space, in `f64`.
#[derive(Clone, Debug, Default)]
pub struct Strands {
    /// Points of all strands, concatenated; each strand starts at its root.
    pub points: Vec<DVec3>,
    /// Index into `points` of each strand's root; strand `i` ends where `i + 1` starts.
    pub starts: Vec<u32>,
    /// The follicle of each strand.
    pub follicles: Vec<Follicle>,
    /// Each strand's length after jitter: its polyline length unless it was clipped.
    pub lengths: Vec<f64>,
    /// Each strand's flexural rigidity after jitter.
    pub rigidities: Vec<f64>,
    /// Whether a plane truncated the strand.
    pub clipped: Vec<bool>,
    pub stats: GrowStats,
    /// With `guides`: the guide strands the others followed.
    pub guides: Option<Box<Strands>>,
}

impl Strands {
    pub fn len(&self) -> usize {
        self.starts.len()
    }

    pub fn is_empty(&self) -> bool {
        self.starts.is_empty()
    }

    /// The points of strand `i`, root first.
    pub fn strand(&self, i: usize) -> &[DVec3] {
        let start = self.starts[i] as usize;
        let end = self.starts.get(i + 1).map_or(self.points.len(), |&e| e as usize);
        &self.points[start..end]
    }

    /// Each strand's root, the scalp's outward normal there and its follicle's five
    /// arguments (`theta, phi, fx, fy, fz`), for modifiers.
    pub fn roots(&self) -> StrandRoots {
        let n = self.len();
        StrandRoots {
            positions: (0..n).map(|i| self.points[self.starts[i] as usize]).collect(),
            normals: self.follicles.iter().map(|f| f.normal).collect(),
            args: self.follicles.iter().flat_map(|f| f.args()).collect(),
            arity: 5,
        }
    }

    /// The backend-neutral curves: `f32` points, one radius, one colour for every strand.
    ///
    /// Strands are drawn and written in single precision: a point beyond what it holds
    /// (from a huge `length` or `force`) would become infinite there, and then NaN, so the
    /// conversion fails with an error naming the strand's follicle instead. The test rides
    /// on the conversion, which reads every point anyway; a separate pass over the points
    /// cost a constant-force groom a tenth of its growth time.
    pub fn to_curves(&self, radius: f32, rgba: [f32; 4]) -> Result<CurveSet> {
        let bad = std::sync::atomic::AtomicBool::new(false);
        let points: Vec<(Vec3, f32)> = self
            .points
            .par_iter()
            .with_min_len(4096)
            .map(|p| {
                let q = p.as_vec3();
                if !q.is_finite() {
                    bad.store(true, std::sync::atomic::Ordering::Relaxed);
                }
                (q, radius)
            })
            .collect();
        if bad.into_inner() {
            return Err(self.unrepresentable());
        }
        Ok(CurveSet {
            points,
            strand_starts: self.starts.clone(),
            strand_colours: vec![rgba; self.starts.len()],
            point_colours: Vec::new(),
        })
    }

    /// The error for the first point that single precision cannot hold.
    fn unrepresentable(&self) -> EngineError {
        const LIMIT: f64 = f32::MAX as f64;
        let Some(i) = self.points.iter().position(|p| !p.as_vec3().is_finite()) else {
            return param_error("a strand grew a point that is not finite in single precision".into());
        };
        let strand = self.starts.partition_point(|&start| start as usize <= i).saturating_sub(1);
        let Some(follicle) = self.follicles.get(strand) else {
            return param_error(format!("strand {strand} grew a point that is not finite in single precision"));
        };
        param_error(format!(
            "the strand of {} grew to {{{:.4e}, {:.4e}, {:.4e}}}, which single precision (at most {LIMIT:.3e}) cannot hold; check its `length` and `force`",
            follicle_words(follicle),
            self.points[i].x,
            self.points[i].y,
            self.points[i].z
        ))
    }
}

/// Time and calls spent in script functions.
#[derive(Default)]
struct ScriptClock {
    seconds: f64,
    calls: u64,
    rows: u64,
}

impl ScriptClock {
    fn time<T>(&mut self, rows: usize, f: impl FnOnce() -> T) -> T {
        let start = Instant::now();
        let result = f();
        self.seconds += start.elapsed().as_secs_f64();
        self.calls += 1;
        self.rows += rows as u64;
        result
    }
}

/// "the follicle at theta = …, phi = …": how messages name a follicle.
fn vector_words(v: DVec3) -> String {
    format!("{{{}, {}, {}}}", v.x, v.y, v.z)
}

fn follicle_words(f: &Follicle) -> String {
    format!(
        "the follicle at theta = {:.4}, phi = {:.4} (radians; fx, fy, fz = {:.4}, {:.4}, {:.4})",
        f.theta, f.phi, f.offset.x, f.offset.y, f.offset.z
    )
}

fn failed(key: &str, func: &ScriptFn, f: &Follicle, extra: &str, e: &FieldError) -> EngineError {
    param_error(format!("`{key}` function {} failed for {}{extra}: {e}", func.describe(), follicle_words(f)))
}

fn wrong_count(key: &str, func: &ScriptFn, got: usize, rows: usize, per_row: usize) -> EngineError {
    param_error(format!(
        "`{key}` function {} gave {got} numbers for {rows} calls; expected {per_row} per call",
        func.describe()
    ))
}

/// The clipping planes of every kept strand.
struct Clip {
    planes: Vec<Plane>,
    /// Per strand, a range of `planes`; `None` when every strand has all of them.
    ranges: Option<Vec<(u32, u32)>>,
}

impl Clip {
    #[inline]
    fn of(&self, strand: usize) -> &[Plane] {
        match &self.ranges {
            None => &self.planes,
            Some(r) => &self.planes[r[strand].0 as usize..r[strand].1 as usize],
        }
    }
}

/// Evaluates the clipping field and drops the follicles whose root is on a cut side.
fn clip_roots(
    spec: &HairSpec,
    field: &PlanesField,
    follicles: Vec<Follicle>,
    clock: &mut ScriptClock,
) -> Result<(Vec<Follicle>, Clip)> {
    let root_kept = |f: &Follicle, planes: &[Plane]| planes.iter().all(|p| p.side(spec.centre + f.offset) <= 0.0);
    match field {
        PlanesField::Const(planes) if planes.is_empty() => Ok((follicles, Clip { planes: Vec::new(), ranges: None })),
        PlanesField::Const(planes) => {
            let kept = follicles.into_par_iter().filter(|f| root_kept(f, planes)).collect();
            Ok((kept, Clip { planes: planes.clone(), ranges: None }))
        }
        PlanesField::Function(func) => {
            let mut kept = Vec::with_capacity(follicles.len());
            let mut planes = Vec::new();
            let mut ranges = Vec::with_capacity(follicles.len());
            let mut out = Vec::new();
            for f in follicles {
                out.clear();
                clock
                    .time(1, || func.call(&f.args(), Returns::Planes, &mut out))
                    .map_err(|e| failed("clip", func, &f, "", &e))?;
                if out.len() % 6 != 0 {
                    return Err(param_error(format!(
                        "`clip` function {} returned {} numbers for {}; expected 6 per plane",
                        func.describe(),
                        out.len(),
                        follicle_words(&f)
                    )));
                }
                let start = planes.len();
                for (i, c) in out.chunks_exact(6).enumerate() {
                    let plane = Plane::new(DVec3::new(c[0], c[1], c[2]), DVec3::new(c[3], c[4], c[5]));
                    if !(plane.point.is_finite() && plane.normal.is_finite() && plane.normal.length_squared() > 0.0) {
                        return Err(param_error(format!(
                            "`clip` function {} returned plane {} with point {} and normal {} for {}; a plane needs a \
                             finite point and a non-zero normal",
                            func.describe(),
                            i + 1,
                            vector_words(plane.point),
                            vector_words(plane.normal),
                            follicle_words(&f)
                        )));
                    }
                    planes.push(plane);
                }
                // A function that returns a million planes for every follicle would fill the
                // memory plane by plane: the planes kept so far are held to the budget (and
                // to the u32 ranges that index them).
                let bytes = (planes.len() * std::mem::size_of::<Plane>()) as f64;
                grsh_engine::budget::check(
                    &format!("the clipping planes of `clip` function {} ({} so far)", func.describe(), planes.len()),
                    bytes,
                    "return fewer planes per follicle",
                )?;
                if planes.len() >= u32::MAX as usize {
                    return Err(param_error(format!(
                        "`clip` function {} returned more than 2^32 - 1 planes in all",
                        func.describe()
                    )));
                }
                if root_kept(&f, &planes[start..]) {
                    ranges.push((start as u32, planes.len() as u32));
                    kept.push(f);
                } else {
                    planes.truncate(start);
                }
            }
            Ok((kept, Clip { planes, ranges: Some(ranges) }))
        }
    }
}

/// A positive number per follicle: the constant, or one `call_rows` over all follicles.
fn positive_per_follicle(
    field: &NumberField,
    key: &str,
    what: &str,
    follicles: &[Follicle],
    clock: &mut ScriptClock,
) -> Result<Option<Vec<f64>>> {
    let NumberField::Function(func) = field else { return Ok(None) };
    if follicles.is_empty() {
        return Ok(Some(Vec::new()));
    }
    let rows: Vec<f64> = follicles.iter().flat_map(|f| f.args()).collect();
    let mut out = Vec::with_capacity(follicles.len());
    clock
        .time(follicles.len(), || func.call_rows(&rows, 5, Returns::Number, &mut out))
        .map_err(|(row, e)| failed(key, func, &follicles[row.min(follicles.len() - 1)], "", &e))?;
    if out.len() != follicles.len() {
        return Err(wrong_count(key, func, out.len(), follicles.len(), 1));
    }
    if let Some(i) = out.iter().position(|x| !(x.is_finite() && *x > 0.0)) {
        return Err(param_error(format!(
            "`{key}` function {} returned {} for {}; {what} must be a positive finite number",
            func.describe(),
            out[i],
            follicle_words(&follicles[i])
        )));
    }
    Ok(Some(out))
}

/// The growing end of one strand, less its last point `p_{i−1}` (which the drivers keep:
/// in a register, or in the strand's row of script arguments), to keep it small.
#[derive(Clone, Copy, Debug)]
struct StrandState {
    /// The direction of the last segment (`u_0` before the first).
    u: DVec3,
    /// Segment length `L/k`.
    d: f64,
    /// `d³/(4·EI)`: joint `i` bends by `c0·(k−i+1)²·f⊥`.
    c0: f64,
    /// Points written so far.
    n: u32,
    alive: bool,
    clipped: bool,
    collisions: u32,
    /// `cos θ` of the root's direction from the centre in scaled space (for `volume`).
    cos_root: f64,
}

/// The root, initial direction, jittered length and rigidity of one strand.
fn init_strand(spec: &HairSpec, f: &Follicle, length: f64, rigidity: f64) -> (StrandState, f64, f64) {
    let mut rng = SplitMix64::for_follicle(spec.seed, f.index as u64);
    // The first two draws are the follicle's position jitter (see `follicles`).
    rng.unit();
    rng.unit();
    let length = length * (1.0 + spec.jitter_length * rng.signed());
    let rigidity = rigidity * (1.0 + spec.jitter_rigidity * rng.signed());
    let (tilt_draw, turn_draw) = (rng.unit(), rng.unit());

    let n = f.normal;
    let south = meridian_south(spec.radii, f.theta, f.phi);
    let t = (south - n * south.dot(n)).normalize();
    let pore = if spec.lift > 0.0 { spec.pore_angle * (1.0 - spec.lift) } else { spec.pore_angle };
    let (sa, ca) = pore.to_radians().sin_cos();
    let u = n * ca + t * sa;
    let e1 = t * ca - n * sa;
    let e2 = u.cross(e1);
    let (sg, cg) = (spec.jitter_angle.to_radians() * tilt_draw.sqrt()).sin_cos();
    let (sp, cp) = (TAU * turn_draw).sin_cos();
    let u0 = u * cg + (e1 * cp + e2 * sp) * sg;

    let d = length / spec.segments as f64;
    let cos_root = (f.offset / spec.radii).normalize_or(DVec3::Y).y;
    let state = StrandState {
        u: u0,
        d,
        c0: d * d * d / (4.0 * rigidity),
        n: 1,
        alive: true,
        clipped: false,
        collisions: 0,
        cos_root,
    };
    (state, length, rigidity)
}

/// What every step needs besides its strand.
struct Env<'a> {
    k: u32,
    collision: bool,
    colliders: &'a [Arc<dyn Collider>],
    centre: DVec3,
    radii: DVec3,
    /// `spec.volume` over the scalp's mean radius: the hair layer's thickness at the
    /// bottom, in scaled units (0: off).
    volume: f64,
    lift: f64,
}

/// How much stiffer `lift = 1` makes a strand at its root: the rigidity of joint `i` is
/// multiplied by `1 + LIFT_STIFFNESS·lift·((k − i + 1)/k)⁴`.
const LIFT_STIFFNESS: f64 = 20.0;

impl<'a> Env<'a> {
    fn new(spec: &HairSpec, colliders: &'a [Arc<dyn Collider>]) -> Env<'a> {
        Env {
            k: spec.segments,
            collision: spec.collision,
            colliders,
            centre: spec.centre,
            radii: spec.radii,
            volume: spec.volume / ((spec.radii.x + spec.radii.y + spec.radii.z) / 3.0),
            lift: spec.lift,
        }
    }

    /// Keeps `p` (a segment's end, `d` from `prev`) outside the hair already beneath it:
    /// the scalp grown, in scaled space, by `volume·(cos θ_root − cos θ_p)/2` — the share
    /// of the scalp's follicles between this strand's root and `p` going down from the
    /// crown, the strands that lie under it there.
    fn above_layer(&self, st: &StrandState, prev: DVec3, mut p: DVec3) -> DVec3 {
        for _ in 0..3 {
            let q = (p - self.centre) / self.radii;
            let rho = q.length();
            let cos_p = if rho > 0.0 { q.y / rho } else { 1.0 };
            let floor = 1.0 + self.volume * ((st.cos_root - cos_p) * 0.5).max(0.0);
            if rho >= floor || rho == 0.0 {
                break;
            }
            let lifted = self.centre + (p - self.centre) * (floor / rho);
            p = prev + (lifted - prev).normalize_or(st.u) * st.d;
        }
        p
    }
}

impl Env<'_> {
    #[inline]
    fn inside(&self, p: DVec3) -> bool {
        self.colliders.iter().any(|c| c.contains(p))
    }

    /// Moves `p` (inside a collider, `d` from `prev`) out, keeping the segment length.
    fn collide(&self, prev: DVec3, mut p: DVec3, d: f64) -> DVec3 {
        for _ in 0..RESOLVE_TRIES {
            let Some(c) = self.colliders.iter().find(|c| c.contains(p)) else { return p };
            let v = c.resolve(prev, p) - prev;
            let len = v.length();
            if !(len > 1e-12 * d && len.is_finite()) {
                break;
            }
            p = prev + v * (d / len);
        }
        if !self.inside(p) {
            return p;
        }
        // Fallback: step along the tangent plane of the scalp's level surface through
        // `prev`, which lies outside the (convex) scalp, lifted a little.
        let n = surface_normal(self.radii, prev - self.centre);
        let v = p - prev;
        let t = (v - n * v.dot(n)).try_normalize().unwrap_or_else(|| n.any_orthonormal_vector());
        let q = prev + (t + n * FALLBACK_LIFT).normalize() * d;
        // A scalp that is not the convex ellipsoid (a mesh) may still hold that point: then
        // the collider's own answer, whatever the segment's length.
        match self.colliders.iter().find(|c| c.contains(q)) {
            Some(c) => c.resolve(prev, q),
            None => q,
        }
    }
}

/// Places joint `i`'s end point from `prev = p_{i−1}`: the cantilever step, then
/// collision, then clipping. Returns the strand's point `i`, if it has one (a cut exactly
/// at `p_{i−1}` adds none); while the strand stays alive that is `p_i`.
#[inline]
fn step(st: &mut StrandState, prev: DVec3, i: u32, f: DVec3, env: &Env<'_>, planes: &[Plane]) -> Option<DVec3> {
    let m = (env.k - i + 1) as f64;
    let u = st.u;
    let f_perp = f - u * f.dot(u);
    let c0 = if env.lift > 0.0 {
        let r = m / env.k as f64;
        st.c0 / (1.0 + LIFT_STIFFNESS * env.lift * r * r * r * r)
    } else {
        st.c0
    };
    // q − p_{i−1} = d·u + y_i·f̂⊥ with y_i = ‖f⊥‖·d³·(k−i+1)²/(4·EI); |q − p| ≥ d > 0.
    let q = u * st.d + f_perp * (c0 * m * m);
    let mut dir = q / q.length();
    // A step never bends the strand past the force's own direction: where the deflection
    // is many times the segment length (long, heavy hair near the root), the closed form
    // would swing the segment beyond the load, the next step would swing it back, and
    // hanging hair would zig-zag in bands. A cantilever under a load comes to rest along it.
    // The turn is atan(y_i/d) and the force lies atan2(‖f⊥‖, f·u) from u; with
    // y_i = ‖f⊥‖·c0·m² the comparison needs no trigonometry: it passes the force exactly
    // when f·u > 0 and c0·m²·(f·u) > d (a force at 90° or more from u is never passed).
    let fu = f.dot(u);
    if fu > 0.0 && c0 * m * m * fu > st.d && f_perp.length_squared() > 0.0 {
        dir = f / f.length();
    }
    settle(st, prev, prev + dir * st.d, dir, env, planes)
}

/// The rest of a step once the segment's end `p = prev + d·dir` is chosen: collision,
/// then clipping (see [`step`]). Always inlined: it runs for every point of every strand,
/// and as a call of its own it cost a constant-force groom a tenth of its growth time.
#[inline(always)]
fn settle(st: &mut StrandState, prev: DVec3, p: DVec3, dir: DVec3, env: &Env<'_>, planes: &[Plane]) -> Option<DVec3> {
    let mut p = p;
    let mut moved = false;
    if env.volume > 0.0 {
        let q = env.above_layer(st, prev, p);
        moved = q != p;
        p = q;
    }
    if env.collision && env.inside(p) {
        p = env.collide(prev, p, st.d);
        moved = true;
        st.collisions += 1;
    }
    let mut cut: Option<(f64, &Plane)> = None;
    for plane in planes {
        let s = plane.side(p);
        if s > 0.0 {
            // `prev` is on the kept side (≤ 0), so the crossing is at t in [0, 1).
            let s0 = plane.side(prev);
            let t = s0 / (s0 - s);
            if cut.is_none_or(|(best, _)| t < best) {
                cut = Some((t, plane));
            }
        }
    }
    if let Some((t, plane)) = cut {
        st.alive = false;
        st.clipped = true;
        if t > 0.0 {
            let x = prev + (p - prev) * t;
            st.n += 1;
            return Some(x - plane.normal * (plane.side(x) / plane.normal.length_squared()));
        }
        return None;
    }
    st.n += 1;
    st.u = if moved { (p - prev).normalize_or(dir) } else { dir };
    Some(p)
}

/// Grows the strands of `spec` under `fields`, keeping them out of `colliders` when
/// `spec.collision` is on (then at least one collider is required).
///
/// Script functions are called on this thread only: `length`, `rigidity` with one
/// `call_rows` each over all follicles, `clip` with one `call` per follicle, and `force`
/// with one `call_rows` per joint index over all strands still growing (`segments`
/// calls). Constant fields need no calls, and then strands grow in parallel.
pub fn grow(spec: &HairSpec, fields: &Fields, colliders: &[Arc<dyn Collider>]) -> Result<Strands> {
    let start = Instant::now();
    spec.validate()?;
    fields.validate()?;
    if spec.collision && colliders.is_empty() {
        return Err(param_error(
            "`collision` is on but no collider was given (register the ellipsoid plugin, or set collision = false)"
                .into(),
        ));
    }
    let mut clock = ScriptClock::default();
    let follicles = match &spec.scalp {
        Some(scalp) => scalp.follicles.clone(),
        None => Layout::plan(spec)?.follicles(spec),
    };
    let follicle_count = follicles.len() as u64;
    check_budget(follicle_count, spec.segments)?;
    let (follicles, clip) = clip_roots(spec, &fields.clip, follicles, &mut clock)?;
    let removed = follicle_count - follicles.len() as u64;
    let guides = spec.guides as usize;
    let mut strands = if guides > 0 && guides < follicles.len() {
        grow_guided(spec, fields, colliders, follicles, clip, &mut clock)?
    } else {
        grow_kept(spec, fields, colliders, follicles, &clip, &mut clock)?
    };
    let stats = &mut strands.stats;
    stats.follicles = follicle_count;
    stats.removed += removed;
    stats.seconds = start.elapsed().as_secs_f64();
    stats.script_seconds = clock.seconds;
    stats.script_calls = clock.calls;
    stats.script_rows = clock.rows;
    Ok(strands)
}

/// Checks `strands` strands of `segments` segments against the memory budget
/// ([`grsh_engine::budget`]) before their follicles and points are allocated.
pub(crate) fn check_budget(strands: u64, segments: u32) -> Result<()> {
    // A point costs its f64 position while growing, the f32 curve point and radius, and
    // the per-joint colours, depths and sort keys a frame makes of it; a follicle
    // about as much again.
    const BYTES_PER_POINT: f64 = 96.0;
    grsh_engine::budget::check(
        &format!("{strands} strands of {segments} segments"),
        strands as f64 * (f64::from(segments) + 2.0) * BYTES_PER_POINT,
        "lower `density` or `segments`",
    )
}

/// Grows a strand from each of `follicles` (their roots already kept by `clip`).
fn grow_kept(
    spec: &HairSpec,
    fields: &Fields,
    colliders: &[Arc<dyn Collider>],
    follicles: Vec<Follicle>,
    clip: &Clip,
    clock: &mut ScriptClock,
) -> Result<Strands> {
    let lengths = positive_per_follicle(&fields.length, "length", "a strand length", &follicles, clock)?;
    let rigidities = positive_per_follicle(&fields.rigidity, "rigidity", "a flexural rigidity", &follicles, clock)?;
    let constant = |field: &NumberField| if let NumberField::Const(x) = field { *x } else { f64::NAN };
    let (length_const, rigidity_const) = (constant(&fields.length), constant(&fields.rigidity));

    let n = follicles.len();
    // Unzipped straight into the three arrays: a table of tuples split afterwards was
    // 3.6 MB more memory to fault in, per 50,000 strands.
    let (mut states, (lengths, rigidities)): (Vec<StrandState>, (Vec<f64>, Vec<f64>)) = (0..n)
        .into_par_iter()
        .with_min_len(1024)
        .map(|s| {
            let l = lengths.as_ref().map_or(length_const, |v| v[s]);
            let r = rigidities.as_ref().map_or(rigidity_const, |v| v[s]);
            let (st, l, r) = init_strand(spec, &follicles[s], l, r);
            (st, (l, r))
        })
        .unzip();

    let k = spec.segments;
    let k1 = k as usize + 1;
    let env = Env::new(spec, colliders);
    let mut points: Vec<DVec3>;
    match &fields.force {
        VectorField::Const(f) => {
            let f = *f;
            // A parallel fill: the pages are first touched by both threads.
            points = (0..n * k1).into_par_iter().with_min_len(4096).map(|_| DVec3::ZERO).collect();
            points.par_chunks_mut(k1).zip(states.par_iter_mut()).enumerate().with_min_len(64).for_each(
                |(s, (slot, st))| {
                    let mut p = spec.centre + follicles[s].offset;
                    slot[0] = p;
                    let planes = clip.of(s);
                    for i in 1..=k {
                        if !st.alive {
                            break;
                        }
                        if let Some(next) = step(st, p, i, f, &env, planes) {
                            slot[i as usize] = next;
                            p = next;
                        }
                    }
                },
            );
        }
        VectorField::Function(func) => {
            // Each strand's argument row (theta, phi, fx, fy, fz, x, y, z) stays in `rows`;
            // a step writes its new end point into its row, so there is no gather. Only
            // when clipping has stopped some strands are the live rows copied together.
            let mut rows: Vec<f64> = follicles
                .par_iter()
                .with_min_len(1024)
                .flat_map_iter(|f| {
                    let p = spec.centre + f.offset;
                    [f.theta, f.phi, f.offset.x, f.offset.y, f.offset.z, p.x, p.y, p.z]
                })
                .collect();
            // Points are kept joint-major while growing (`by_joint[i·n + s]` is point `i` of
            // strand `s`), so each joint's pass writes one contiguous run rather than one
            // point per strand-sized stride, and are transposed once at the end. Strided
            // writes made the passes three times slower after a Lua call (which leaves
            // the caches cold); the price is a second copy of the points for a moment.
            let mut by_joint: Vec<DVec3> = Vec::with_capacity(n * k1);
            by_joint.par_extend(follicles.par_iter().map(|f| spec.centre + f.offset));
            let mut live_rows: Vec<f64> = Vec::new();
            let mut live: Vec<u32> = Vec::new();
            let mut rank = vec![0u32; n];
            let mut forces: Vec<f64> = Vec::with_capacity(n * 3);
            let mut alive = n;
            for i in 1..=k {
                if alive == 0 {
                    break;
                }
                let all = alive == n;
                if !all {
                    live.clear();
                    live_rows.clear();
                    for (s, _) in states.iter().enumerate().filter(|(_, st)| st.alive) {
                        rank[s] = live.len() as u32;
                        live.push(s as u32);
                        live_rows.extend_from_slice(&rows[s * 8..s * 8 + 8]);
                    }
                }
                let args = if all { &rows } else { &live_rows };
                let strand_of = |row: usize| if all { row.min(n - 1) } else { live[row.min(alive - 1)] as usize };
                let at = |row: usize| {
                    let s = strand_of(row);
                    let p = DVec3::from_slice(&rows[s * 8 + 5..s * 8 + 8]);
                    (s, format!(", joint {i} of {k}, at x, y, z = {:.4}, {:.4}, {:.4}", p.x, p.y, p.z))
                };
                forces.clear();
                clock.time(alive, || func.call_rows(args, 8, Returns::Vector, &mut forces)).map_err(|(row, e)| {
                    let (s, words) = at(row);
                    failed("force", func, &follicles[s], &words, &e)
                })?;
                if forces.len() != alive * 3 {
                    return Err(wrong_count("force", func, forces.len(), alive, 3));
                }
                if let Some(bad) = forces.iter().position(|x| !x.is_finite()) {
                    let (s, words) = at(bad / 3);
                    let r = bad / 3 * 3;
                    return Err(param_error(format!(
                        "`force` function {} returned {{{}, {}, {}}} for {}{words}; a force must be finite",
                        func.describe(),
                        forces[r],
                        forces[r + 1],
                        forces[r + 2],
                        follicle_words(&follicles[s])
                    )));
                }
                let (forces, rank) = (&forces, &rank);
                let pass = states.par_iter_mut().zip(rows.par_chunks_mut(8)).enumerate().with_min_len(256).map(
                    |(s, (st, row))| {
                        if !st.alive {
                            return DVec3::ZERO;
                        }
                        let r = if all { s } else { rank[s] as usize } * 3;
                        let f = DVec3::new(forces[r], forces[r + 1], forces[r + 2]);
                        let prev = DVec3::from_slice(&row[5..8]);
                        let Some(p) = step(st, prev, i, f, &env, clip.of(s)) else { return DVec3::ZERO };
                        row[5..8].copy_from_slice(&p.to_array());
                        p
                    },
                );
                // Writes in place into the reserved capacity, touching each page once.
                by_joint.par_extend(pass);
                alive = states.iter().filter(|st| st.alive).count();
            }
            // Joints after a strand stopped growing were never pushed: read them as zero.
            let joints = by_joint.len() / n.max(1);
            points = (0..n * k1)
                .into_par_iter()
                .with_min_len(4096)
                .map(|x| {
                    let (s, j) = (x / k1, x % k1);
                    if j < joints && j < states[s].n as usize {
                        by_joint[j * n + s]
                    } else {
                        DVec3::ZERO
                    }
                })
                .collect();
        }
    }

    Ok(finish(points, k1, states, follicles, lengths, rigidities))
}

/// Compacts strands grown `k1` points apart (clipped strands are shorter; a strand left
/// with its root alone goes) and counts what happened. Timing and follicle counts are
/// the caller's.
fn finish(
    mut points: Vec<DVec3>,
    k1: usize,
    mut states: Vec<StrandState>,
    mut follicles: Vec<Follicle>,
    mut lengths: Vec<f64>,
    mut rigidities: Vec<f64>,
) -> Strands {
    let n = states.len();
    let mut starts = Vec::with_capacity(n);
    let mut removed = 0;
    if states.iter().all(|st| st.n as usize == k1) {
        starts.extend((0..n).map(|s| (s * k1) as u32));
    } else {
        let keep: Vec<bool> = states.iter().map(|st| st.n >= 2).collect();
        let mut w = 0usize;
        for (s, st) in states.iter().enumerate() {
            if keep[s] {
                let len = st.n as usize;
                points.copy_within(s * k1..s * k1 + len, w);
                starts.push(w as u32);
                w += len;
            }
        }
        points.truncate(w);
        points.shrink_to_fit();
        if keep.iter().any(|k| !k) {
            removed += keep.iter().filter(|k| !**k).count() as u64;
            let filter = |v: &mut Vec<f64>| {
                let mut it = keep.iter();
                v.retain(|_| *it.next().unwrap());
            };
            filter(&mut lengths);
            filter(&mut rigidities);
            let mut it = keep.iter();
            follicles.retain(|_| *it.next().unwrap());
            let mut it = keep.iter();
            states.retain(|_| *it.next().unwrap());
        }
    }
    let strands = starts.len() as u64;
    let stats = GrowStats {
        strands,
        segments: points.len() as u64 - strands,
        removed,
        truncated: states.iter().filter(|st| st.clipped).count() as u64,
        collisions: states.iter().map(|st| st.collisions as u64).sum(),
        ..GrowStats::default()
    };
    let clipped = states.iter().map(|st| st.clipped).collect();
    Strands { points, starts, follicles, lengths, rigidities, clipped, stats, guides: None }
}

/// Guide strands: `spec.guides` of the kept follicles, spread through the distribution's
/// order (every (n/N)-th), grow under the fields as any strand does (so the force field is
/// called `guides × segments` times); every follicle's strand then follows the guides
/// whose roots are nearest its own: its point `j` is its root plus its own length `L`
/// (length field and jitter) times the blend of the guides' point-`j` offsets from their
/// roots per unit of their length — barycentric weights in the plane of the three nearest
/// guide roots, inverse-square distance weights where the root falls outside their
/// triangle — then collision and clipping as in growth.
fn grow_guided(
    spec: &HairSpec,
    fields: &Fields,
    colliders: &[Arc<dyn Collider>],
    follicles: Vec<Follicle>,
    clip: Clip,
    clock: &mut ScriptClock,
) -> Result<Strands> {
    let n = follicles.len();
    let g = (spec.guides as usize).clamp(1, n);
    let picks: Vec<usize> = (0..g).map(|i| (((i as f64 + 0.5) * n as f64 / g as f64) as usize).min(n - 1)).collect();
    let guide_clip = Clip {
        planes: clip.planes.clone(),
        ranges: clip.ranges.as_ref().map(|r| picks.iter().map(|&i| r[i]).collect()),
    };
    let guide_follicles: Vec<Follicle> = picks.iter().map(|&i| follicles[i]).collect();
    let guides = grow_kept(spec, fields, colliders, guide_follicles, &guide_clip, clock)?;
    if guides.is_empty() {
        return Err(param_error(format!(
            "no guide strand of {g} survived clipping; use more `guides` or fewer cutting planes"
        )));
    }
    let k = spec.segments as usize;
    let k1 = k + 1;
    // Each guide's points relative to its root, per unit of its length; past a cut the
    // guide goes on along its last segment.
    let shapes: Vec<DVec3> = (0..guides.len())
        .into_par_iter()
        .flat_map_iter(|gi| {
            let pts = guides.strand(gi);
            let length = guides.lengths[gi];
            let d = length / k as f64;
            let last = pts.len() - 1;
            let dir = (pts[last] - pts[last - 1]).normalize_or(DVec3::Y);
            (0..k1).map(move |j| {
                let p = if j <= last { pts[j] } else { pts[last] + dir * (d * (j - last) as f64) };
                (p - pts[0]) / length
            })
        })
        .collect();
    let grid = PointGrid::new((0..guides.len()).map(|gi| guides.strand(gi)[0]).collect(), 4.0);
    let lengths = positive_per_follicle(&fields.length, "length", "a strand length", &follicles, clock)?;
    let constant = if let NumberField::Const(x) = fields.length { x } else { f64::NAN };
    let env = Env::new(spec, colliders);
    // A parallel fill: the pages are first touched by both threads.
    let mut points: Vec<DVec3> = (0..n * k1).into_par_iter().with_min_len(4096).map(|_| DVec3::ZERO).collect();
    let mut states: Vec<StrandState> = Vec::with_capacity(n);
    let mut strand_lengths = vec![0.0; n];
    states.par_extend(
        points.par_chunks_mut(k1).zip(strand_lengths.par_iter_mut()).enumerate().with_min_len(64).map_init(
            Vec::new,
            |near, (s, (slot, length))| {
                let f = &follicles[s];
                let (mut st, l, _) = init_strand(spec, f, lengths.as_ref().map_or(constant, |v| v[s]), 1.0);
                *length = l;
                let root = spec.centre + f.offset;
                grid.nearest(root, 3, near);
                let weights = blend_weights(root, near, grid.points());
                slot[0] = root;
                let mut p = root;
                for j in 1..k1 {
                    if !st.alive {
                        break;
                    }
                    let mut offset = DVec3::ZERO;
                    for (w, &(_, gi)) in weights.iter().zip(near.iter()) {
                        offset += shapes[gi as usize * k1 + j] * *w;
                    }
                    let end = root + offset * l;
                    let dir = (end - p).try_normalize().unwrap_or(st.u);
                    if let Some(next) = settle(&mut st, p, end, dir, &env, clip.of(s)) {
                        slot[j] = next;
                        p = next;
                    }
                }
                st
            },
        ),
    );
    let rigidities = vec![f64::NAN; n];
    let mut strands = finish(points, k1, states, follicles, strand_lengths, rigidities);
    strands.stats.guides = guides.len() as u64;
    strands.guides = Some(Box::new(guides));
    Ok(strands)
}

/// Weights of the guides `near` (indices into `roots`, nearest first) for a strand rooted
/// at `p`: barycentric in the plane of the three roots when `p` projects inside their
/// triangle, else inverse-square distances; they sum to 1.
fn blend_weights(p: DVec3, near: &[(f64, u32)], roots: &[DVec3]) -> [f64; 3] {
    let mut w = [0.0; 3];
    if near.len() == 3 {
        let (a, b, c) = (roots[near[0].1 as usize], roots[near[1].1 as usize], roots[near[2].1 as usize]);
        let (v0, v1, v2) = (b - a, c - a, p - a);
        let (d00, d01, d11) = (v0.dot(v0), v0.dot(v1), v1.dot(v1));
        let (d20, d21) = (v2.dot(v0), v2.dot(v1));
        let det = d00 * d11 - d01 * d01;
        if det > 1e-12 * d00 * d11 {
            let v = (d11 * d20 - d01 * d21) / det;
            let u = (d00 * d21 - d01 * d20) / det;
            let bary = [1.0 - u - v, v, u];
            if bary.iter().all(|x| *x >= 0.0) {
                return bary;
            }
        }
    }
    if near[0].0 == 0.0 {
        w[0] = 1.0;
        return w;
    }
    let mut sum = 0.0;
    for (i, &(d2, _)) in near.iter().enumerate() {
        w[i] = 1.0 / d2;
        sum += w[i];
    }
    for x in &mut w {
        *x /= sum;
    }
    w
}
