//! `grsh-hair`: the seed's hair primitive — strands covering an ellipsoidal scalp, each
//! shaped by a cantilever model (Anjyo 1992) under a force field, kept out of the head
//! by a collider and cut by clipping planes.
//!
//! It owns [`HairPlugin`] (plugin `"hair"`), which registers [`HairFactory`] (primitive
//! type `"hair"`, so scripts call `gr.hair(name, {...})`), the [`HairPrimitive`] it makes,
//! the follicle distributions, the growth ([`grow`]) and its statistics ([`GrowStats`]).
//!
//! Architecture invariant: this crate depends on `grsh-engine` (and `rayon`) alone. It
//! must not import the ellipsoid plugin, any backend, Lua, OpenGL or FFI. It gets its
//! scalp collider by *describing* the scalp to the registry
//! (`registry.collider(&ColliderShape::Ellipsoid { centre, radii })`) and never names the
//! type that implements it; script functions reach it as [`ScriptFunction`]s.
//!
//! # Using it from Lua
//!
//! ```lua
//! hair = gr.hair('hair', {radii = {0.9, 1.1, 1.0}, density = 2000, length = style_length,
//!                         force = 'style_force', clip = face_planes})
//! ```
//!
//! Field parameters (`length`, `force`, `clip`, `rigidity`) take a Lua function, the name
//! of a global function as a string (as the seed passed Tcl procedure names), or a
//! constant. Unknown keys are errors that list the valid ones.
//!
//! | parameter         | kind              | default              | units                       | meaning |
//! |-------------------|-------------------|----------------------|-----------------------------|---------|
//! | `centre`          | vector            | `{0, 0, 0}`          | scene units                 | centre of the scalp ellipsoid |
//! | `radii`           | vector            | `{1, 1, 1}`          | scene units                 | semi-axes along x, y, z; each > 0 |
//! | `density`         | number            | `2000`               | strands per unit² of scalp  | spacing `s = 1/sqrt(density)`; > 0 |
//! | `segments`        | count             | `16`                 | —                           | segments per strand, `k` ≥ 1 |
//! | `length`          | number field      | `1.0`                | scene units                 | `length_function(theta, phi, fx, fy, fz)` → strand length, > 0 |
//! | `force`           | vector field      | `{0, -1, 0}`         | force (same unit as EI/length²) | `force_function(theta, phi, fx, fy, fz, x, y, z)` → force at (x, y, z) |
//! | `clip`            | planes field      | `{}` (none)          | scene units                 | `clipping_function(theta, phi, fx, fy, fz)` → `{ {{px,py,pz},{nx,ny,nz}}, ... }` |
//! | `rigidity`        | number field      | `1.0`                | force × length² (EI)        | flexural rigidity: a number or `f(theta, phi, fx, fy, fz)`, > 0 |
//! | `pore_angle`      | number            | `20`                 | degrees, 0..90              | tilt of the root from the surface normal down the meridian |
//! | `jitter_length`   | number            | `0.1`                | fraction, [0, 1)            | length × (1 + j·U(−1, 1)) |
//! | `jitter_rigidity` | number            | `0.1`                | fraction, [0, 1)            | rigidity × (1 + j·U(−1, 1)) |
//! | `jitter_position` | number            | `0.3`                | fraction of `s`, 0..1       | follicles move up to j·s along the surface |
//! | `jitter_angle`    | number            | `5`                  | degrees, 0..90              | root direction turned by up to this, any way |
//! | `seed`            | number            | `1`                  | whole number ≥ 0            | seed of all jitter |
//! | `colour`          | vector            | `{0.35, 0.22, 0.12}` | linear RGB, each ≥ 0        | hair colour |
//! | `alpha`           | number            | `0.5`                | (0, 1]                      | pixel coverage for the blending pass |
//! | `radius`          | number            | `0.002`              | scene units, > 0            | strand radius for ray tracing and export |
//! | `collision`       | boolean           | `true`               | —                           | keep strands out of the scalp (the seed's `NO_COLLISION_DETECT` off) |
//! | `blend`           | boolean           | `true`               | —                           | pixel blending (`false`: the seed's `NO_PIXEL_BLEND`, strands opaque) |
//! | `distribution`    | text              | `"rings"`            | —                           | `"rings"` or `"icosahedron"` |
//! | `max_strands`     | count             | `2000000`            | strands                     | memory budget, checked before allocating |
//! | `guides`          | number            | `0`                  | whole number ≥ 0            | guide strands grown under the fields; the rest follow the nearest guides |
//! | `volume`          | number            | `0`                  | scene units, ≥ 0            | strands kept above the strands beneath them; 0: off |
//! | `lift`            | number            | `0`                  | 0..1                        | roots stand up (pore angle × (1 − lift)) and stiffen |
//! | `scalp`           | text              | `""`                 | OBJ file                    | a mesh scalp: follicles spread by area over its triangles; `""`: the ellipsoid |
//! | `mask`            | number field      | `1`                  | weight                      | with `scalp`: `mask(x, y, z, u, v)` (u, v: texture coordinates, else barycentric); follicles kept where > 0 |
//! | `groups`          | text              | `""`                 | names                       | with `scalp`: OBJ objects, groups or materials (space-separated) whose faces grow hair; `""`: all |
//! | `collider`        | text              | `"ellipsoid"`        | —                           | `"ellipsoid"`, `"scalp"` (the scalp mesh) or an OBJ file: what strands are kept out of |
//! | `modifiers`       | modifier list     | none                 | —                           | strand modifiers (registered by plugins) applied after growth, in order |
//!
//! # Conventions
//!
//! - **Space.** Every position, offset, force and plane is in the hair primitive's object
//!   space, the space of `centre` and `radii`; node transforms apply afterwards. y is up
//!   and the face looks along +z.
//! - **Angles.** `theta` is the polar angle from the +y pole, radians, in `[0, π]`; `phi`
//!   is the azimuth about +y, `0` at +z, increasing towards +x (`phi = π/2` is +x), in
//!   `[0, 2π)`. The follicle's offset from the centre is
//!   `(fx, fy, fz) = (rx sinθ sinφ, ry cosθ, rz sinθ cosφ)`, and its root is
//!   `centre + (fx, fy, fz)`, on the ellipsoid.
//! - **Length.** `length_function` returns the strand's length in scene units; it must be
//!   positive and finite, or growth fails naming the function, the follicle and the value.
//!   The length is then jittered; the strand's polyline has exactly that length unless a
//!   plane cuts it (collision keeps segment lengths).
//! - **Force.** `force_function(theta, phi, fx, fy, fz, x, y, z)` returns the force at the
//!   strand point `(x, y, z)` (object space, absolute, not relative to the centre) on the
//!   strand of that follicle. Only its ratio to the rigidity matters.
//! - **Clipping.** Each plane `{point, normal}` cuts away the side `(x − point)·normal > 0`.
//!   A strand is truncated where it *first* crosses into a cut side: the last point is the
//!   interpolated crossing, on the plane, and the rest is dropped. A strand whose root
//!   lies on a cut side is removed entirely (that is how styles make bald regions such as
//!   the face). The normal need not be unit length.
//! - **Cantilever.** A strand of length `L` has `k` segments of length `d = L/k`. Joint
//!   `i = 1..k` sits at `p_{i−1}` (joint 1 is the root `p_0`); `f_i` is the force at
//!   `p_{i−1}` and `f⊥` its part perpendicular to the current direction `u`;
//!   `M_i = −‖f⊥‖·d·(k−i+1)²/2` and `y_i = −½·(M_i/EI)·d²`. The segment's end is displaced
//!   by `y_i` along `f̂⊥`, `q = p_{i−1} + d·u + y_i·f̂⊥`, and the length is kept:
//!   `p_i = p_{i−1} + d·normalize(q − p_{i−1})`, and `u` becomes that direction. The
//!   initial `u_0` is the surface normal tilted by `pore_angle` towards the south pole
//!   along the meridian, then turned by up to `jitter_angle` in a random direction.
//! - **Collision.** After placing `p_i`, if a collider contains it,
//!   `Collider::resolve(p_{i−1}, p_i)` gives a replacement, the segment length `d` is
//!   re-imposed from `p_{i−1}`, and this repeats up to 4 times; if the point is still
//!   inside, the segment is laid along the tangent plane of the scalp's level surface
//!   through `p_{i−1}` (lifted by 0.1%), which lies outside a convex scalp.
//! - **Distributions.** `"rings"` (the seed's): `n_r = round(meridian length / s)` rings at
//!   `theta_j = (j + ½)·π/n_r`, evenly spaced in theta; ring `j` has
//!   `max(1, round(circumference / local meridian spacing))` strands evenly spaced in phi,
//!   shifted by `frac(j·0.618…)` of a step. `"icosahedron"`: an icosahedron inscribed in
//!   the ellipsoid, each face a triangular grid of `n` steps with
//!   `10n² + 2 ≈ area × density` points, projected onto the ellipsoid (radially in
//!   scaled space), shared vertices and edges once.
//! - **Jitter** is seeded per follicle from `seed` and the follicle's index, so the same
//!   spec and seed give bit-identical strands on any number of threads.
//!
//! # How script functions are called
//!
//! Always on the thread that called [`grow`] (script functions are not `Send`), and in
//! as few calls as the seed's signatures allow, so that the shell can batch them:
//! `length` and `rigidity` with one `call_rows` each over all follicles (5 arguments a
//! row), `clip` with one `call` per follicle (it returns a list), and `force` *joint-major*:
//! for joint `i` the 8-number rows of every strand still growing go to one `call_rows`,
//! so a strand of `k` segments costs `k` calls in all. With a constant force the strands
//! grow independently on all threads. Either way the result is bit-identical (the same
//! arithmetic in the same order per strand). The joint-major path keeps points
//! joint-major while growing and transposes them at the end, so it briefly holds two
//! copies of the points.
//!
//! # Using it from Rust
//!
//! [`grow`] takes a [`HairSpec`], the [`Fields`] (constants or any [`ScriptFunction`]) and
//! colliders, and returns [`Strands`] in `f64` with [`GrowStats`]; [`HairPrimitive::grow`]
//! wraps the result as a primitive, whose [`Primitive::statistics`] reports the stats.
//! [`CurveSet::write_mitsuba`] (in the engine, so the shell can reach it from any curve
//! primitive) exports strands in Mitsuba's curve text format. `examples/grow_speed.rs`
//! measures the standard groom.

mod follicles;
mod grow;
mod rng;
mod spec;

use std::path::Path;
use std::sync::Arc;

use grsh_engine::glam::DMat4;
#[doc(no_inline)]
pub use grsh_engine::ScriptFunction;
use grsh_engine::{
    Collider, ColliderShape, CurveSet, Geometry, ModifierUse, ParamSet, ParamSpec, Plugin, Primitive, PrimitiveContext,
    PrimitiveFactory, Registry, Result, StrandRoots, TriangleMesh,
};

pub use crate::follicles::{angles_of, ellipsoid_area, mesh_candidates, surface_offset, Follicle, Layout, ScalpMesh};
pub use crate::grow::{grow, GrowStats, Strands};
pub use crate::rng::SplitMix64;
pub use crate::spec::{param_specs, Distribution, Fields, HairSpec, NumberField, Plane, PlanesField, VectorField};

/// The plugin: registers the `hair` primitive type.
#[derive(Clone, Copy, Debug, Default)]
pub struct HairPlugin;

impl Plugin for HairPlugin {
    fn name(&self) -> &'static str {
        "hair"
    }

    fn build(&self, registry: &mut Registry) -> Result<()> {
        registry.register_primitive(HairFactory::new())
    }
}

/// Makes hair primitives from checked parameters: `gr.hair(name, {...})`.
#[derive(Clone, Debug)]
pub struct HairFactory {
    params: Vec<ParamSpec>,
}

impl HairFactory {
    pub fn new() -> HairFactory {
        HairFactory { params: param_specs() }
    }
}

impl Default for HairFactory {
    fn default() -> HairFactory {
        HairFactory::new()
    }
}

impl PrimitiveFactory for HairFactory {
    fn type_name(&self) -> &str {
        "hair"
    }

    fn summary(&self) -> &str {
        "hair strands over an ellipsoidal scalp, shaped by length, force and clipping functions"
    }

    fn params(&self) -> &[ParamSpec] {
        &self.params
    }

    /// Checks the parameters, asks the registry for the scalp's collider (when
    /// `collision` is on), grows the strands now and returns the primitive.
    fn create(&self, params: &ParamSet, ctx: &PrimitiveContext<'_>) -> Result<Arc<dyn Primitive>> {
        let (spec, fields) = HairSpec::from_params(params)?;
        let mesh_collider = |mesh: TriangleMesh, what: &str| {
            ctx.registry.mesh_collider(&Arc::new(mesh)).map_err(|e| {
                grsh_engine::EngineError::Param(format!(
                    "`collider` is {what}, but {e}; register the mesh-collider plugin, or set collider = 'ellipsoid'"
                ))
            })
        };
        let colliders = if !spec.collision {
            Vec::new()
        } else {
            match params.text("collider")? {
                "ellipsoid" => {
                    let shape = ColliderShape::Ellipsoid { centre: spec.centre, radii: spec.radii };
                    let scalp = ctx.registry.collider(&shape).map_err(|e| {
                        grsh_engine::EngineError::Param(format!(
                            "`collision` is on, but no collider factory handles the scalp ellipsoid ({e}); register \
                             the ellipsoid plugin, or set collision = false"
                        ))
                    })?;
                    vec![scalp]
                }
                "scalp" => {
                    let Some(scalp) = &spec.scalp else {
                        return Err(grsh_engine::EngineError::Param(
                            "`collider = 'scalp'` needs a mesh scalp (`scalp = 'file.obj'`)".into(),
                        ));
                    };
                    vec![mesh_collider(scalp.mesh.clone(), "'scalp'")?]
                }
                file => {
                    let mesh = grsh_engine::obj::load_obj(Path::new(file))
                        .map_err(|e| grsh_engine::EngineError::Param(format!("`collider` {file:?}: {e}")))?;
                    vec![mesh_collider(mesh, &format!("{file:?}"))?]
                }
            }
        };
        let hair = HairPrimitive::grow(spec, &fields, &colliders)?;
        let modifiers = params.modifiers("modifiers")?;
        if modifiers.is_empty() {
            return Ok(Arc::new(hair));
        }
        Ok(Arc::new(hair.modified(modifiers)?))
    }
}

/// Grown hair: its curves (in `f32`, what backends read), the spec it came from, the
/// growth statistics, and what modifiers need (each strand's root, normal and follicle
/// arguments, the colliders that keep modified strands out of the scalp). Script
/// functions are not kept: the strands are grown once, eagerly.
#[derive(Clone)]
pub struct HairPrimitive {
    spec: HairSpec,
    curves: Arc<CurveSet>,
    stats: GrowStats,
    /// The strands' follicles, and the roots modifiers read, made from them the first
    /// time a modifier asks: hair grown without modifiers (the common case, and every
    /// interactive regrowth) never pays for the table.
    follicles: Arc<Vec<Follicle>>,
    roots: std::sync::OnceLock<Arc<StrandRoots>>,
    colliders: Vec<Arc<dyn Collider>>,
    /// Modifiers applied so far (each one's seed mixes in its place).
    applied: u64,
    modifier_seconds: f64,
}

impl std::fmt::Debug for HairPrimitive {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HairPrimitive")
            .field("spec", &self.spec)
            .field("strands", &self.curves.strand_count())
            .field("stats", &self.stats)
            .field("modifiers", &self.applied)
            .finish_non_exhaustive()
    }
}

impl HairPrimitive {
    /// Grows `spec` under `fields` (see [`grow`]) and keeps the result as curves.
    pub fn grow(spec: HairSpec, fields: &Fields, colliders: &[Arc<dyn Collider>]) -> Result<HairPrimitive> {
        let strands = grow(&spec, fields, colliders)?;
        let mut hair = HairPrimitive::from_strands(spec, strands)?;
        hair.colliders = colliders.to_vec();
        Ok(hair)
    }

    /// The primitive for strands grown from `spec`. With `blend` off the strands' alpha is
    /// 1 (opaque lines, the seed's `NO_PIXEL_BLEND`), so the blending pass needs no flag.
    /// Fails, naming the follicle, when a point does not fit single precision.
    pub fn from_strands(spec: HairSpec, strands: Strands) -> Result<HairPrimitive> {
        let c = spec.colour.as_vec3();
        let alpha = if spec.blend { spec.alpha as f32 } else { 1.0 };
        let curves = Arc::new(strands.to_curves(spec.radius as f32, [c.x, c.y, c.z, alpha])?);
        Ok(HairPrimitive {
            spec,
            curves,
            stats: strands.stats,
            follicles: Arc::new(strands.follicles),
            roots: std::sync::OnceLock::new(),
            colliders: Vec::new(),
            applied: 0,
            modifier_seconds: 0.0,
        })
    }

    pub fn spec(&self) -> &HairSpec {
        &self.spec
    }

    pub fn curves(&self) -> &Arc<CurveSet> {
        &self.curves
    }

    pub fn stats(&self) -> &GrowStats {
        &self.stats
    }

    /// Each strand's root, scalp normal and follicle arguments. Every growth path puts a
    /// strand's root at the spec's centre plus its follicle's offset, so the roots are
    /// exactly those of the grown strands.
    pub fn roots(&self) -> &Arc<StrandRoots> {
        self.roots.get_or_init(|| {
            let centre = self.spec.centre;
            Arc::new(StrandRoots {
                positions: self.follicles.iter().map(|f| centre + f.offset).collect(),
                normals: self.follicles.iter().map(|f| f.normal).collect(),
                args: self.follicles.iter().flat_map(|f| f.args()).collect(),
                arity: 5,
            })
        })
    }

    /// This hair with `modifiers` applied in order (see [`apply_modifiers`]).
    pub fn modified(&self, modifiers: &[ModifierUse]) -> Result<HairPrimitive> {
        let start = std::time::Instant::now();
        let mut curves = (*self.curves).clone();
        let colliders: &[Arc<dyn Collider>] = if self.spec.collision { &self.colliders } else { &[] };
        apply_modifiers(&mut curves, self.roots(), modifiers, self.spec.seed, self.applied, colliders)?;
        let mut hair = self.clone();
        hair.curves = Arc::new(curves);
        hair.applied += modifiers.len() as u64;
        hair.modifier_seconds += start.elapsed().as_secs_f64();
        Ok(hair)
    }

    /// Writes the strands in Mitsuba's curve text format, mapped by `world_from_object`,
    /// atomically (see [`CurveSet::write_mitsuba`]).
    pub fn write_strands(&self, path: &Path, world_from_object: DMat4) -> Result<()> {
        self.curves.write_mitsuba(path, world_from_object)
    }
}

/// Applies `modifiers` to `curves` in order. Modifier `i` (counting `already` applied
/// before) gets the seed `mix(seed, already + i)`. Afterwards every point a modifier
/// moved into a collider is moved back out (`Collider::resolve` from the point before
/// it), so modified hair stays outside the scalp. Errors name the modifier.
pub fn apply_modifiers(
    curves: &mut CurveSet,
    roots: &StrandRoots,
    modifiers: &[ModifierUse],
    seed: u64,
    already: u64,
    colliders: &[Arc<dyn Collider>],
) -> Result<()> {
    if roots.len() != curves.strand_count() {
        return Err(grsh_engine::EngineError::Param(format!(
            "{} strands but {} roots: modifiers need one root per strand",
            curves.strand_count(),
            roots.len()
        )));
    }
    for (i, m) in modifiers.iter().enumerate() {
        let s = SplitMix64::for_follicle(seed, u64::MAX - (already + i as u64)).next_u64();
        m.modifier.apply(curves, roots, &m.params, s).map_err(|e| {
            let message = match e {
                grsh_engine::EngineError::Param(m) => m,
                other => other.to_string(),
            };
            grsh_engine::EngineError::Param(format!("modifier `{}`: {message}", m.modifier.name()))
        })?;
        if curves.strand_count() != roots.len() {
            return Err(grsh_engine::EngineError::Param(format!(
                "modifier `{}` changed the number of strands ({} to {})",
                m.modifier.name(),
                roots.len(),
                curves.strand_count()
            )));
        }
    }
    if !colliders.is_empty() && !modifiers.is_empty() {
        use rayon::prelude::*;
        let starts = &curves.strand_starts;
        let total = curves.points.len();
        let mut strands: Vec<&mut [(grsh_engine::glam::Vec3, f32)]> = Vec::with_capacity(starts.len());
        let mut rest: &mut [(grsh_engine::glam::Vec3, f32)] = &mut curves.points;
        for s in 0..starts.len() {
            let end = starts.get(s + 1).map_or(total, |&e| e as usize);
            let (head, tail) = std::mem::take(&mut rest).split_at_mut(end - starts[s] as usize);
            strands.push(head);
            rest = tail;
        }
        strands.into_par_iter().with_min_len(64).for_each(|points| {
            for j in 1..points.len() {
                let p = points[j].0.as_dvec3();
                if let Some(c) = colliders.iter().find(|c| c.contains(p)) {
                    points[j].0 = c.resolve(points[j - 1].0.as_dvec3(), p).as_vec3();
                }
            }
        });
    }
    Ok(())
}

impl Primitive for HairPrimitive {
    fn type_name(&self) -> &str {
        "hair"
    }

    fn geometry(&self) -> Result<Geometry> {
        Ok(Geometry::Curves(self.curves.clone()))
    }

    /// The growth's [`GrowStats`], for `node:stats()` and benchmarks.
    fn statistics(&self) -> Vec<(&'static str, f64)> {
        let s = &self.stats;
        vec![
            ("strands", s.strands as f64),
            ("segments", s.segments as f64),
            ("follicles", s.follicles as f64),
            ("removed", s.removed as f64),
            ("truncated", s.truncated as f64),
            ("collisions", s.collisions as f64),
            ("seconds", s.seconds),
            ("script_seconds", s.script_seconds),
            ("script_calls", s.script_calls as f64),
            ("script_rows", s.script_rows as f64),
            ("guides", s.guides as f64),
            ("modifiers", self.applied as f64),
            ("modifier_seconds", self.modifier_seconds),
        ]
    }

    fn modify(&self, modifiers: &[ModifierUse]) -> Option<Result<Arc<dyn Primitive>>> {
        Some(self.modified(modifiers).map(|h| Arc::new(h) as Arc<dyn Primitive>))
    }
}
