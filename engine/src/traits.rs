//! The traits plugins implement, and the plain data that crosses them.

use std::sync::Arc;

use glam::{DVec3, Mat4, Vec3};

use crate::camera::Camera;
use crate::error::{EngineError, Result};
use crate::geometry::{Aabb, CurveSet, Geometry};
use crate::image::Image;
use crate::lighting::{Material, PointLight};
use crate::params::{FieldParam, ModifierUse, ParamSet, ParamSpec, ParamValue, StageParams};
use crate::progress::Progress;
use crate::scene::FlatScene;

/// A scene primitive: something that can describe its geometry to a backend.
pub trait Primitive: Send + Sync {
    /// The kind of primitive, for messages (`"sphere"`, `"mesh"`, `"torus"`).
    fn type_name(&self) -> &str;
    /// The backend-neutral description of its object-space geometry.
    fn geometry(&self) -> Result<Geometry>;
    /// Figures about how it was made (e.g. hair: strands, segments, seconds), for
    /// scripts (`node:stats()`) and benchmarks. Names are snake_case.
    fn statistics(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
    /// The primitive with `modifiers` applied to its strands, in order (`node:modify`);
    /// `None` when it has no strands to modify. Called on the script's thread.
    fn modify(&self, modifiers: &[ModifierUse]) -> Option<Result<Arc<dyn Primitive>>> {
        let _ = modifiers;
        None
    }
}

/// A ray; `direction` need not be unit length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub direction: Vec3,
}

/// The nearest hit of a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter: the hit is at `origin + t·direction`.
    pub t: f32,
    /// Index into [`SceneGeometry::instances`].
    pub instance: u32,
    /// Which triangle, sphere, segment or custom part of the prototype was hit.
    pub part: u32,
    /// Geometric normal in world space, not normalised, on whichever side the geometry
    /// defines; shading flips it towards the viewer. Renderers offset rays along it and
    /// decide which side a direction is on by it.
    pub normal: Vec3,
    /// The normal to shade with, world space, not normalised, on the side of `normal`:
    /// a smooth mesh's interpolated vertex normal ([`crate::TriangleMesh::shading_normal`]),
    /// otherwise `normal` itself.
    pub shading_normal: Vec3,
}

/// One placed copy of a prototype.
#[derive(Clone, Copy, Debug)]
pub struct InstanceDesc {
    pub prototype: usize,
    pub world_from_object: Mat4,
}

/// Everything an accelerator needs: each distinct geometry once, and the instances that
/// place it in the world.
#[derive(Clone, Debug, Default)]
pub struct SceneGeometry {
    pub prototypes: Vec<Geometry>,
    pub instances: Vec<InstanceDesc>,
}

impl SceneGeometry {
    /// Describes a flattened scene: asks each distinct primitive for its geometry once.
    pub fn from_flat(flat: &FlatScene) -> Result<SceneGeometry> {
        let prototypes = flat.prototypes.iter().map(|p| p.geometry()).collect::<Result<Vec<_>>>()?;
        let instances = flat
            .instances
            .iter()
            .map(|i| InstanceDesc { prototype: i.prototype, world_from_object: i.world_from_object.as_mat4() })
            .collect();
        Ok(SceneGeometry { prototypes, instances })
    }
}

/// A built acceleration structure, shared by all tracing threads.
pub trait TraceableScene: Send + Sync {
    /// The nearest hit with `t` in `[t_min, t_max]`.
    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32) -> Option<Hit>;
    /// Whether anything lies on the ray with `t` in `[t_min, t_max]`.
    fn occluded(&self, ray: &Ray, t_min: f32, t_max: f32) -> bool;
    /// Intersects many rays at once; backends may use packets. `hits.len() == rays.len()`.
    fn intersect_many(&self, rays: &[Ray], t_min: f32, t_max: f32, hits: &mut [Option<Hit>]) {
        for (r, h) in rays.iter().zip(hits.iter_mut()) {
            *h = self.intersect(r, t_min, t_max);
        }
    }
    /// World-space bounds of everything in the scene.
    fn bounds(&self) -> Aabb;
}

/// Builds traceable scenes from geometry descriptions.
pub trait Accelerator: Send + Sync {
    fn name(&self) -> &str;
    fn build(&self, geometry: &SceneGeometry) -> Result<Box<dyn TraceableScene>>;
    /// Called once on every thread before it traces (e.g. to set FTZ/DAZ).
    fn prepare_thread(&self) {}
}

/// A plain description of an obstacle, for [`ColliderFactory`]s: a plugin that wants a
/// collider (hair, for its scalp) describes the shape and never names the type that
/// implements the collision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ColliderShape {
    /// An axis-aligned ellipsoid in the primitive's object space.
    Ellipsoid { centre: DVec3, radii: DVec3 },
}

/// Makes colliders for the shapes it supports.
pub trait ColliderFactory: Send + Sync {
    fn name(&self) -> &str;
    /// A collider for `shape`, or `None` if this factory does not handle that shape.
    fn collider(&self, shape: &ColliderShape) -> Option<Arc<dyn Collider>>;
    /// A collider that keeps points outside the closed triangle mesh `mesh` (object
    /// space), or `None` if this factory does not make mesh colliders.
    fn mesh_collider(&self, mesh: &Arc<crate::geometry::TriangleMesh>) -> Option<Arc<dyn Collider>> {
        let _ = mesh;
        None
    }
}

/// Moves hair out of an obstacle.
pub trait Collider: Send + Sync {
    /// Given a strand segment from `from` (outside) to `to`, returns `to` if the segment
    /// stays outside, or a replacement end point outside the obstacle.
    fn resolve(&self, from: DVec3, to: DVec3) -> DVec3;
    /// Whether a world-space point lies strictly inside.
    fn contains(&self, p: DVec3) -> bool;
}

/// Tells how much light from light `light` reaches a point through geometry the ray
/// tracer does not trace itself (the hair's shadow cube).
pub trait ShadowProvider: Send + Sync {
    /// 1 when fully lit, 0 when fully shadowed.
    fn visibility(&self, light: usize, point: Vec3) -> f32;
    /// The visibility of a point on the centre line of a strand of `radius` (world
    /// units) that is itself one of the provider's occluders. A strand's shading model
    /// already accounts for the fibre's own shadow (its back half is lit through the
    /// fibre), so a provider that can tell the strand's own share of the occlusion at the
    /// point leaves it out; one that cannot returns [`ShadowProvider::visibility`].
    fn strand_visibility(&self, light: usize, point: Vec3, radius: f32) -> f32 {
        let _ = radius;
        self.visibility(light, point)
    }
    /// The parts of the provider's build and the wall seconds each took, summed over the
    /// lights (a provider that builds lights side by side gives parts that add up to more
    /// than the stage), for benchmarks that say where the shadows' time goes (`grsh bench
    /// face` prints them beside the `shadows` stage); none by default.
    fn build_parts(&self) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
}

/// Builds [`ShadowProvider`]s for the lights of a render from geometry the ray tracer
/// does not trace itself (hair strands, given in world space).
pub trait ShadowProviderFactory: Send + Sync {
    fn name(&self) -> &str;
    /// One sentence for `grsh --plugins`.
    fn summary(&self) -> &str {
        ""
    }
    /// The stage's own parameters (set from the options table or `--set`).
    fn params(&self) -> &[ParamSpec] {
        &[]
    }
    /// A provider for `lights` (indexed as in the render) casting the shadows of
    /// `occluders`, each curve set with its world-from-object matrix.
    fn build(
        &self,
        lights: &[PointLight],
        occluders: &[(Arc<CurveSet>, Mat4)],
        params: &StageParams,
    ) -> Result<Arc<dyn ShadowProvider>>;
}

/// One point of a strand to shade: where it is, which way the fibre runs, where the eye
/// is, and the strand's own colour and material.
#[derive(Clone, Copy, Debug)]
pub struct StrandPoint {
    pub position: Vec3,
    /// Unit tangent (its sign does not matter to the seed's model).
    pub tangent: Vec3,
    /// Unit direction from the point towards the eye.
    pub to_eye: Vec3,
    /// The strand's colour (linear RGB).
    pub colour: Vec3,
    /// The material the script set on the hair node, if any.
    pub material: Option<Material>,
}

/// Light arriving at a point from one light: the unit direction towards it and the
/// radiance after falloff and every shadow (surfaces and hair).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightSample {
    pub direction: Vec3,
    pub colour: Vec3,
    /// The part of `colour`'s shadowing that the hair in front gave (the shadow
    /// providers' product, 1 where there are none, at least the shader's
    /// [`StrandShader::min_transmittance`]): a model with multiple scattering reads the
    /// number of strands towards the light from it, and `colour / transmittance` is the
    /// light before the hair's shadow.
    pub transmittance: f32,
}

/// The most lights a compositor shades on the GPU; a frame with more is shaded per joint
/// on the CPU with the same shader's [`StrandShader::shade`].
pub const MAX_GPU_LIGHTS: usize = 4;

/// The most distinct fibre materials a compositor shades on the GPU in one frame.
pub const MAX_GPU_MATERIALS: usize = 16;

/// What a compositor needs to shade strands on the GPU with the model
/// [`StrandShader::gpu_model`] names: the frame's lights and eye, the fibres' materials,
/// and per point which material and how much of each light's visibility (computed on the
/// CPU: that is visibility, not shading). [`LitStrands::colours`] then hold each point's
/// absorption `σa` (per unit radius) in RGB and its alpha, not a lit colour.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GpuStrandShading {
    /// The model's name, e.g. `"fibre"`.
    pub model: String,
    pub eye: Vec3,
    pub ambient: Vec3,
    /// At most [`MAX_GPU_LIGHTS`].
    pub lights: Vec<PointLight>,
    /// At most [`MAX_GPU_MATERIALS`]; their `sigma_a` is unused (it is per point).
    pub materials: Vec<crate::fibre::FibreParams>,
    /// Per point: the index into `materials` in the low 16 bits, and bit 31 set on the
    /// last point of a strand (whose tangent looks back).
    pub point_material: Vec<u32>,
    /// Per point, one byte per light: 0 where no light arrives (a surface is in the way),
    /// otherwise `1 + round(254 T)` with `T` the hair transmittance
    /// ([`LightSample::transmittance`]).
    pub transmittance: Vec<[u8; 4]>,
}

/// The byte [`GpuStrandShading::transmittance`] holds for a light that arrives with hair
/// transmittance `t`.
pub fn transmittance_byte(t: f32) -> u8 {
    1 + (254.0 * t.clamp(0.0, 1.0)).round() as u8
}

/// How a strand point is lit: the seed's hair lighting model is one implementation. The
/// ray tracer calls it for curve hits; the hybrid pipeline calls it for every joint.
pub trait StrandShader: Send + Sync {
    fn name(&self) -> &str;
    /// One sentence for `grsh --plugins`.
    fn summary(&self) -> &str {
        ""
    }
    /// Whether [`StrandShader::shade`] reads its lights; an unlit shader lets the
    /// pipeline skip shadow work altogether.
    fn uses_lights(&self) -> bool {
        true
    }
    /// The name of the GPU model a compositor runs instead of calling
    /// [`StrandShader::shade`] per joint ([`StrandCompositor::gpu_models`] lists those a
    /// compositor knows); `None` (the default) shades every joint on the CPU.
    fn gpu_model(&self) -> Option<&str> {
        None
    }
    /// The least hair transmittance the shader is given for a light
    /// ([`LightSample::transmittance`]): 0 (the default) leaves out lights the hair hides
    /// completely; a model with multiple scattering lights points behind any number of
    /// strands.
    fn min_transmittance(&self) -> f32 {
        0.0
    }
    /// What the colours it gives mean: radiance makes a frame that draws hair with it
    /// write sRGB-encoded files under `transfer = 'auto'`.
    fn pixel_meaning(&self) -> PixelMeaning {
        PixelMeaning::Display
    }
    /// The colour of `point` under `ambient` and the lights that reach it.
    fn shade(&self, point: &StrandPoint, ambient: Vec3, lights: &mut dyn Iterator<Item = LightSample>) -> Vec3;
}

/// Strands ready to draw: world-space polylines with a lit colour and an alpha at every
/// point, in the layout of [`CurveSet`] (flat arrays, one start index per strand).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LitStrands {
    /// Points of all strands, concatenated, in world space.
    pub points: Vec<Vec3>,
    /// Colour and alpha at each point (`colours.len() == points.len()`), linear.
    pub colours: Vec<[f32; 4]>,
    /// Index into `points` where each strand starts; strand `i` ends where `i + 1` starts.
    pub strand_starts: Vec<u32>,
    /// The fibre's radius at each point in world units, for strands drawn with their
    /// width; empty draws 1-pixel lines (the seed's).
    pub radii: Vec<f32>,
    /// Set when the compositor shades on the GPU; `colours` then hold absorption.
    pub gpu: Option<GpuStrandShading>,
}

impl LitStrands {
    pub fn new() -> LitStrands {
        LitStrands::default()
    }

    /// Appends one strand; `colours` has one entry per point.
    pub fn push_strand(&mut self, points: &[Vec3], colours: &[[f32; 4]]) {
        assert_eq!(points.len(), colours.len(), "one colour per point");
        self.strand_starts.push(self.points.len() as u32);
        self.points.extend_from_slice(points);
        self.colours.extend_from_slice(colours);
    }

    /// Appends one strand of a single colour.
    pub fn push_strand_uniform(&mut self, points: &[Vec3], colour: [f32; 4]) {
        self.strand_starts.push(self.points.len() as u32);
        self.points.extend_from_slice(points);
        self.colours.extend(std::iter::repeat_n(colour, points.len()));
    }

    pub fn strand_count(&self) -> usize {
        self.strand_starts.len()
    }

    /// The range of `points` strand `i` covers.
    pub fn strand_range(&self, i: usize) -> std::ops::Range<usize> {
        let start = self.strand_starts[i] as usize;
        let end = self.strand_starts.get(i + 1).map_or(self.points.len(), |&e| e as usize);
        start..end
    }

    pub fn segment_count(&self) -> usize {
        (0..self.strand_count()).map(|i| self.strand_range(i).len().saturating_sub(1)).sum()
    }

    /// Checks that the arrays agree and every point is finite; says what is wrong.
    pub fn check(&self) -> std::result::Result<(), String> {
        if self.colours.len() != self.points.len() {
            return Err(format!("{} colours for {} points (one per point)", self.colours.len(), self.points.len()));
        }
        if !self.radii.is_empty() && self.radii.len() != self.points.len() {
            return Err(format!(
                "{} radii for {} points (one per point, or none)",
                self.radii.len(),
                self.points.len()
            ));
        }
        if let Some(i) = self.radii.iter().position(|r| !(r.is_finite() && *r >= 0.0)) {
            return Err(format!("radius {i} is not a finite distance: {}", self.radii[i]));
        }
        if let Some(g) = &self.gpu {
            if g.point_material.len() != self.points.len() || g.transmittance.len() != self.points.len() {
                return Err("GPU shading needs a material and a transmittance per point".into());
            }
            if g.lights.len() > MAX_GPU_LIGHTS || g.materials.len() > MAX_GPU_MATERIALS {
                return Err(format!(
                    "GPU shading takes at most {MAX_GPU_LIGHTS} lights and {MAX_GPU_MATERIALS} materials"
                ));
            }
            if g.point_material.iter().any(|m| (m & 0xffff) as usize >= g.materials.len()) {
                return Err("a point names a material GPU shading was not given".into());
            }
        }
        if self.points.len() >= u32::MAX as usize {
            return Err(format!("{} points is more than 2^32 - 1", self.points.len()));
        }
        if let Some(&first) = self.strand_starts.first() {
            if first != 0 {
                return Err(format!("the first strand starts at point {first}, not 0"));
            }
        }
        if let Some(i) = self.strand_starts.windows(2).position(|w| w[1] < w[0]) {
            return Err(format!("strand {} starts before strand {i}", i + 1));
        }
        if let Some(&last) = self.strand_starts.last() {
            if last as usize > self.points.len() {
                return Err(format!("the last strand starts at point {last}, past the {} points", self.points.len()));
            }
        }
        if let Some(i) = self.points.iter().position(|p| !p.is_finite()) {
            return Err(format!("point {i} is not finite: {:?}", self.points[i]));
        }
        Ok(())
    }
}

/// What a [`StrandCompositor`] draws: lit strands over a rendered image, seen by the
/// camera that made it.
#[derive(Clone, Copy)]
pub struct CompositeJob<'a> {
    pub camera: Camera,
    pub strands: &'a LitStrands,
    /// Colour and depth (distance along the primary ray) to draw over; its size is the
    /// output's.
    pub background: &'a Image,
    /// Blend strands back to front with their alpha (the seed's pixel blending); `false`
    /// draws them opaque (the seed's `NO_PIXEL_BLEND`).
    pub blend: bool,
    /// The frame's samples per pixel ([`RenderOptions::samples_per_pixel`]): a compositor
    /// that can anti-alias the strands beyond their analytic coverage uses them.
    pub samples: u32,
    /// The compositor's own parameters.
    pub params: &'a StageParams,
}

/// A composited image and what each stage cost, as (stage, seconds) pairs.
#[derive(Clone, Debug)]
pub struct CompositeOutput {
    pub image: Image,
    pub timings: Vec<(&'static str, f64)>,
    /// Segments drawn.
    pub segments: u64,
}

/// Draws strands over an image (the GL plugin's hair pass): segments sorted by depth,
/// alpha-blended back to front, hidden where the image's depth is nearer.
pub trait StrandCompositor: Send + Sync {
    fn name(&self) -> &str;
    /// One sentence for `grsh --plugins`.
    fn summary(&self) -> &str {
        ""
    }
    /// The stage's own parameters (set from the options table or `--set`).
    fn params(&self) -> &[ParamSpec] {
        &[]
    }
    /// The GPU strand shading models ([`StrandShader::gpu_model`]) it runs itself.
    fn gpu_models(&self) -> &[&str] {
        &[]
    }
    /// For a compositor that depth-tests strands against the background's depth, so that
    /// hair behind a surface never shows: how far (pixels) beyond half a strand's projected
    /// diameter its fragments reach from the centre line, at most. With `Some`, the
    /// pipeline does not light the points whose segments the background hides (see
    /// [`crate::occlusion`]); they stay black, and such a compositor shows none of them.
    /// `None` (the default) lights every point.
    fn occlusion_reach(&self) -> Option<f32> {
        None
    }
    fn composite(&self, job: &CompositeJob<'_>) -> Result<CompositeOutput>;
}

/// The frame-wide settings every stage may read (the pipeline's own parameters,
/// [`crate::pipeline::FRAME_PARAMS`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    /// Samples per pixel. The A4 ray tracer puts them on a regular grid (1, 4, 9, 16, ...,
    /// rounded down to a square); the path tracer draws them at random.
    pub samples_per_pixel: u32,
    /// The seed of every random choice a renderer makes: the same seed gives the same
    /// image on any number of threads.
    pub seed: u64,
    /// Whether to trace shadow rays (off only for quick previews and benchmarks).
    pub shadows: bool,
    /// The fraction of each hair's strands drawn, in (0, 1]: every ⌈1/density⌉-th
    /// strand (the seed's reduced-density frames while the user turns the head).
    pub hair_density: f32,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions { samples_per_pixel: 1, seed: 0, shadows: true, hair_density: 1.0 }
    }
}

/// What a render measured, for benchmarks and `--verbose` output.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RenderStats {
    /// Seconds spent describing geometry and building the acceleration structure.
    pub build_seconds: f64,
    /// Seconds spent tracing and shading (wall time).
    pub trace_seconds: f64,
    pub primary_rays: u64,
    pub shadow_rays: u64,
    /// Threads that traced.
    pub threads: usize,
}

/// A finished render.
#[derive(Clone, Debug)]
pub struct RenderOutput {
    pub image: Image,
    pub stats: RenderStats,
}

/// What to render.
#[derive(Clone, Copy)]
pub struct RenderJob<'a> {
    pub scene: &'a FlatScene,
    pub camera: Camera,
    pub width: u32,
    pub height: u32,
    pub ambient: Vec3,
    pub lights: &'a [PointLight],
    pub options: RenderOptions,
    /// Only these pixels are wanted (a tile of a larger render), or `None` for all. A
    /// renderer that [`Renderer::renders_windows`] draws at least these pixels of the
    /// `width` × `height` image, each with the value it has in the whole image; pixels
    /// outside may be left black. Others never see a window: the pipeline renders them
    /// whole and crops.
    pub window: Option<crate::tiles::PixelRect>,
}

/// What the renderer may use.
#[derive(Clone, Copy)]
pub struct RenderContext<'a> {
    pub accelerator: &'a dyn Accelerator,
    /// The job's scene already built by `accelerator`, when the pipeline needed it for
    /// something else too (a hybrid frame's joints trace shadow rays against the
    /// surfaces): a renderer that traces uses it instead of building its own.
    pub prebuilt: Option<&'a dyn TraceableScene>,
    pub shadow_providers: &'a [Arc<dyn ShadowProvider>],
    /// How hair hit by a ray is lit.
    pub strand_shader: &'a dyn StrandShader,
    /// The renderer's own parameters.
    pub params: &'a StageParams,
    pub progress: &'a dyn Progress,
}

/// What a renderer's pixel values mean, which decides how 8-bit files encode them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PixelMeaning {
    /// Display values as the A4 course defines them, written to 8-bit files as they
    /// are (unless a frame asks for `transfer = 'srgb'`).
    #[default]
    Display,
    /// Linear radiance: 8-bit files are sRGB-encoded.
    Radiance,
}

/// Turns a scene into an image.
pub trait Renderer: Send + Sync {
    fn name(&self) -> &str;
    /// One sentence for `grsh --plugins`.
    fn summary(&self) -> &str {
        ""
    }
    /// The renderer's own parameters (set from the options table or `--set`).
    fn params(&self) -> &[ParamSpec] {
        &[]
    }
    /// What its pixels mean.
    fn pixel_meaning(&self) -> PixelMeaning {
        PixelMeaning::Display
    }
    /// Whether it honours [`RenderJob::window`]: every pixel of the window gets exactly
    /// the value it gets when the whole image is rendered (per-pixel seeds, the same ray
    /// batches). The default, `false`, is always correct: the pipeline renders the whole
    /// image and crops it.
    fn renders_windows(&self) -> bool {
        false
    }
    fn render(&self, job: &RenderJob<'_>, ctx: &RenderContext<'_>) -> Result<RenderOutput>;
}

/// Where the strands of a [`CurveSet`] grow, one entry per strand, for
/// [`StrandModifier`]s: the root, the scalp's outward normal there, and the arguments the
/// hair's per-follicle field functions take (`arity` numbers per strand; for `gr.hair`
/// `theta, phi, fx, fy, fz`), which a modifier's field parameters are called with.
#[derive(Clone, Debug, Default)]
pub struct StrandRoots {
    pub positions: Vec<DVec3>,
    /// Unit length.
    pub normals: Vec<DVec3>,
    /// `arity` numbers per strand, concatenated.
    pub args: Vec<f64>,
    pub arity: usize,
}

/// A number per strand: a modifier's field parameter, evaluated.
#[derive(Clone, Debug, PartialEq)]
pub enum PerStrand {
    Const(f64),
    Values(Vec<f64>),
}

impl PerStrand {
    #[inline]
    pub fn at(&self, strand: usize) -> f64 {
        match self {
            PerStrand::Const(x) => *x,
            PerStrand::Values(v) => v[strand],
        }
    }

    /// Checks every value with `ok`; the error says which strand gave what.
    pub fn check(&self, key: &str, want: &str, ok: impl Fn(f64) -> bool) -> Result<()> {
        let bad = |x: f64, which: String| Err(EngineError::Param(format!("`{key}` must be {want}, got {x}{which}")));
        match self {
            PerStrand::Const(x) if !ok(*x) => bad(*x, String::new()),
            PerStrand::Values(v) => match v.iter().position(|x| !ok(*x)) {
                Some(i) => bad(v[i], format!(" for strand {i}")),
                None => Ok(()),
            },
            _ => Ok(()),
        }
    }
}

impl StrandRoots {
    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    /// The arguments of strand `i`'s field functions.
    pub fn args_of(&self, i: usize) -> &[f64] {
        &self.args[i * self.arity..(i + 1) * self.arity]
    }

    /// A number field of `params` for every strand: the constant, or the script function
    /// called once with all strands' rows (on this thread).
    pub fn number(&self, params: &ParamSet, key: &str) -> Result<PerStrand> {
        match params.field(key)? {
            FieldParam::Const(ParamValue::Number(x)) => Ok(PerStrand::Const(*x)),
            FieldParam::Const(ParamValue::Count(c)) => Ok(PerStrand::Const(*c as f64)),
            FieldParam::Const(v) => Err(EngineError::Param(format!("`{key}` must be a number, got {v:?}"))),
            FieldParam::Function(f) => {
                let mut out = Vec::with_capacity(self.len());
                if !self.is_empty() {
                    f.call_rows(&self.args, self.arity, crate::script::Returns::Number, &mut out).map_err(
                        |(row, e)| {
                            EngineError::Param(format!(
                                "`{key}` function {} failed for strand {row} (arguments {:?}): {e}",
                                f.describe(),
                                self.args_of(row.min(self.len() - 1))
                            ))
                        },
                    )?;
                }
                if out.len() != self.len() {
                    return Err(EngineError::Param(format!(
                        "`{key}` function {} gave {} numbers for {} strands",
                        f.describe(),
                        out.len(),
                        self.len()
                    )));
                }
                Ok(PerStrand::Values(out))
            }
        }
    }
}

/// Changes grown strands after growth (clumping, curl, taper, ...): hair applies the
/// modifiers a script lists, in order. Parameters are checked against
/// [`StrandModifier::params`]; field parameters (constants or script functions of the
/// strand's root arguments) are read with [`StrandRoots::number`] on the calling thread,
/// before any parallel work.
pub trait StrandModifier: Send + Sync {
    /// The name scripts use, e.g. `"clump"`.
    fn name(&self) -> &str;
    /// One sentence for `grsh --plugins`.
    fn summary(&self) -> &str {
        ""
    }
    fn params(&self) -> &[ParamSpec];
    /// Modifies `curves` (one strand per entry of `roots`, in order). The same curves,
    /// roots, parameters and `seed` give the same result on any number of threads.
    fn apply(&self, curves: &mut CurveSet, roots: &StrandRoots, params: &ParamSet, seed: u64) -> Result<()>;
}
