//! The frame pipeline: a frame is a list of named stages found in the [`Registry`] — a
//! surface [`Renderer`], a [`ShadowProviderFactory`] for hair shadows, a [`StrandShader`]
//! and a [`StrandCompositor`] — plus the frame's own settings. A [`Preset`] names a list
//! of stages; `renderer = 'NAME'` picks a preset or a bare renderer, and the keys
//! `shadows`, `strand_shader`, `compositor` and `accelerator` replace single stages.
//!
//! Two shapes of frame exist:
//! - **Direct**: the renderer draws everything, hair included (the ray tracer shades curve
//!   hits with the strand shader; the path tracer with the hair's own BSDF).
//! - **Composited** (when a compositor is chosen and the scene has hair): the hair's
//!   shadow provider is built first; the renderer draws the other geometry to colour and
//!   depth with those shadows; every kept joint is lit by the strand shader (shadowed by
//!   the provider and by shadow rays against the surfaces, whose acceleration structure is
//!   built once and shared with the renderer); the compositor draws the lit strands over
//!   the image.
//!
//! Settings are checked once, when the frame is planned ([`FramePlan::resolve`]): a key
//! goes to every chosen stage that declares it, and a key no chosen stage declares is an
//! error listing the keys that are valid for this frame.

use std::sync::Arc;
use std::time::Instant;

use glam::{Mat3, Mat4, Vec3};
use rayon::prelude::*;

use crate::camera::Camera;
use crate::error::{EngineError, Result};
use crate::fibre::FibreParams;
use crate::geometry::{CurveSet, Geometry};
use crate::image::Image;
use crate::lighting::PointLight;
use crate::occlusion::DepthBlocks;
use crate::params::{ParamSpec, ParamValue, StageParams};
use crate::plugin::{Preset, Registry};
use crate::progress::Progress;
use crate::scene::{FlatInstance, FlatScene};
use crate::tiles::PixelRect;
use crate::traits::{
    transmittance_byte, Accelerator, CompositeJob, GpuStrandShading, LightSample, LitStrands, Ray, RenderContext,
    RenderJob, RenderOptions, RenderStats, Renderer, SceneGeometry, ShadowProvider, ShadowProviderFactory,
    StrandCompositor, StrandPoint, StrandShader, TraceableScene, MAX_GPU_LIGHTS, MAX_GPU_MATERIALS,
};

/// The keys that choose stages rather than set parameters.
pub const STAGE_KEYS: [&str; 5] = ["renderer", "accelerator", "shadows", "strand_shader", "compositor"];

/// The frame's own parameters, which every stage may read through [`RenderOptions`] and
/// which decide how the image is written.
pub fn frame_params() -> Vec<ParamSpec> {
    vec![
        ParamSpec::optional(
            "samples",
            ParamValue::Count(1),
            "samples per pixel (the ray tracer rounds down to a square; gl-hair draws the strands on that square's grid, up to 4 x 4)",
        ),
        ParamSpec::optional("seed", ParamValue::Number(0.0), "seed of every random choice: same seed, same image"),
        ParamSpec::optional(
            "shadow_rays",
            ParamValue::Bool(true),
            "trace shadow rays (off gives a quicker, flatter picture)",
        ),
        ParamSpec::optional(
            "density",
            ParamValue::Number(1.0),
            "fraction of each hair's strands drawn, in (0, 1]: every ceil(1/density)-th strand",
        ),
        ParamSpec::optional("exposure", ParamValue::Number(0.0), "stops: pixel values are multiplied by 2^exposure when written"),
        ParamSpec::optional(
            "transfer",
            ParamValue::Text("auto".into()),
            "how 8-bit files encode values: 'linear', 'srgb', or 'auto' (sRGB for radiance renderers, as-is for the A4 ones)",
        ),
    ]
}

/// What the user asked of a frame, in the order it was said: later entries win. Stage
/// choices are `Text` entries under the [`STAGE_KEYS`]; everything else is a parameter.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameSettings {
    pub entries: Vec<(String, ParamValue)>,
}

impl FrameSettings {
    pub fn new() -> FrameSettings {
        FrameSettings::default()
    }

    /// Sets `key`, replacing an earlier value.
    pub fn set(&mut self, key: &str, value: ParamValue) {
        self.entries.retain(|(k, _)| k != key);
        self.entries.push((key.to_string(), value));
    }

    pub fn with(mut self, key: &str, value: ParamValue) -> FrameSettings {
        self.set(key, value);
        self
    }

    /// These settings with `over`'s on top.
    pub fn overlaid(&self, over: &FrameSettings) -> FrameSettings {
        let mut out = self.clone();
        for (k, v) in &over.entries {
            out.set(k, v.clone());
        }
        out
    }

    pub fn get(&self, key: &str) -> Option<&ParamValue> {
        self.entries.iter().rev().find(|(k, _)| k == key).map(|(_, v)| v)
    }

    fn text(&self, key: &str) -> Result<Option<&str>> {
        match self.get(key) {
            None => Ok(None),
            Some(ParamValue::Text(s)) => Ok(Some(s.as_str())),
            Some(other) => Err(EngineError::Param(format!("`{key}` must be a stage name (a string), got {other:?}"))),
        }
    }
}

pub use crate::image::Transfer;

/// How the frame's image is to be written.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutputSettings {
    pub transfer: Transfer,
    /// Stops: values are multiplied by 2^exposure.
    pub exposure: f32,
}

impl OutputSettings {
    /// Values written as they are: the A4 renderer's convention.
    pub const LINEAR: OutputSettings = OutputSettings { transfer: Transfer::Linear, exposure: 0.0 };
}

impl Default for OutputSettings {
    fn default() -> Self {
        OutputSettings::LINEAR
    }
}

/// A frame's stages, found and their parameters checked.
#[derive(Clone)]
pub struct FramePlan {
    /// The preset the frame came from, if it came from one.
    pub preset: Option<Arc<Preset>>,
    pub renderer: Arc<dyn Renderer>,
    pub renderer_params: StageParams,
    pub accelerator: Arc<dyn Accelerator>,
    pub shadows: Option<(Arc<dyn ShadowProviderFactory>, StageParams)>,
    pub strand_shader: Arc<dyn StrandShader>,
    pub compositor: Option<(Arc<dyn StrandCompositor>, StageParams)>,
    pub options: RenderOptions,
    /// How the image is written. Under `transfer = 'auto'` this is what the renderer's
    /// pixels ask for; a frame that draws hair with a radiance strand shader is written
    /// as [`Rendered::output`] says.
    pub output: OutputSettings,
    /// Whether `transfer` was left to `'auto'`.
    pub transfer_auto: bool,
}

impl std::fmt::Debug for FramePlan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.describe())
    }
}

/// `None` for the names that leave a stage out.
fn optional_stage(name: Option<&str>) -> Option<&str> {
    name.filter(|n| !matches!(*n, "none" | "off" | ""))
}

impl FramePlan {
    /// Finds the stages `settings` choose and checks every other key against them.
    pub fn resolve(registry: &Registry, settings: &FrameSettings) -> Result<FramePlan> {
        let asked = settings.text("renderer")?.ok_or_else(|| {
            EngineError::Param("no renderer was chosen (set `renderer` to a preset or a renderer name)".into())
        })?;
        let preset = registry.preset(asked);
        let (renderer_name, mut shadows, mut shader, mut compositor) = match &preset {
            Some(p) => (p.renderer.clone(), p.shadows.clone(), p.strand_shader.clone(), p.compositor.clone()),
            None => (asked.to_string(), None, None, None),
        };
        let renderer = registry.renderer(&renderer_name).map_err(|e| match (&preset, e) {
            (None, EngineError::UnknownName { known, .. }) => {
                let presets: Vec<String> = registry.presets().map(|(p, _)| p.name.clone()).collect();
                EngineError::Param(format!(
                    "there is no preset or renderer named `{asked}` (presets: {}; renderers {})",
                    if presets.is_empty() { "none".to_string() } else { presets.join(", ") },
                    known.trim_start_matches("registered: ")
                ))
            }
            (_, e) => e,
        })?;
        if let Some(s) = settings.text("shadows")? {
            shadows = Some(s.to_string());
        }
        if let Some(s) = settings.text("strand_shader")? {
            shader = Some(s.to_string());
        }
        if let Some(s) = settings.text("compositor")? {
            compositor = Some(s.to_string());
        }
        let accelerator = match settings.text("accelerator")? {
            Some(a) => registry.accelerator(a)?,
            None => registry.default_accelerator()?,
        };
        let shadows = optional_stage(shadows.as_deref()).map(|n| registry.shadow_provider(n)).transpose()?;
        let compositor = optional_stage(compositor.as_deref()).map(|n| registry.strand_compositor(n)).transpose()?;
        let strand_shader = match optional_stage(shader.as_deref()) {
            Some(n) => registry.strand_shader(n)?,
            None if registry.strand_shaders().next().is_none() => Arc::new(UnlitShader),
            None => registry.default_strand_shader()?,
        };

        // Every other key goes to each chosen stage that declares it.
        let frame_specs = frame_params();
        let mut valid: Vec<&str> = STAGE_KEYS.to_vec();
        valid.extend(frame_specs.iter().map(|s| s.name));
        valid.extend(renderer.params().iter().map(|s| s.name));
        if let Some(s) = &shadows {
            valid.extend(s.params().iter().map(|s| s.name));
        }
        if let Some(c) = &compositor {
            valid.extend(c.params().iter().map(|s| s.name));
        }
        valid.sort_unstable();
        valid.dedup();
        for (k, _) in &settings.entries {
            if !valid.contains(&k.as_str()) {
                return Err(EngineError::Param(format!(
                    "unknown option `{k}` for renderer `{asked}`; the options of this frame are: {}",
                    valid.join(", ")
                )));
            }
        }
        let pick = |specs: &[ParamSpec]| -> Result<StageParams> {
            let given: Vec<(String, ParamValue)> =
                settings.entries.iter().filter(|(k, _)| specs.iter().any(|s| s.name == k)).cloned().collect();
            StageParams::check(specs, &given)
        };
        let frame = pick(&frame_specs)?;
        let density = frame.number("density")?;
        if !(density > 0.0 && density <= 1.0) {
            return Err(EngineError::Param(format!("`density` must be in (0, 1], got {density}")));
        }
        let transfer_auto = frame.text("transfer")? == "auto";
        let transfer = match frame.text("transfer")? {
            "linear" => Transfer::Linear,
            "srgb" => Transfer::Srgb,
            "auto" => match renderer.pixel_meaning() {
                crate::traits::PixelMeaning::Display => Transfer::Linear,
                crate::traits::PixelMeaning::Radiance => Transfer::Srgb,
            },
            other => {
                return Err(EngineError::Param(format!("`transfer` must be 'linear', 'srgb' or 'auto', got '{other}'")))
            }
        };
        let seed = frame.number("seed")?;
        if !(seed >= 0.0 && seed.fract() == 0.0 && seed < 9.0e15) {
            return Err(EngineError::Param(format!("`seed` must be a whole number of at least 0, got {seed}")));
        }
        let options = RenderOptions {
            samples_per_pixel: u32::try_from(frame.count("samples")?)
                .map_err(|_| EngineError::Param("`samples` is too large".into()))?,
            seed: seed as u64,
            shadows: frame.bool("shadow_rays")?,
            hair_density: density as f32,
        };
        let output = OutputSettings { transfer, exposure: frame.number("exposure")? as f32 };
        let renderer_params = pick(renderer.params())?;
        let shadows = shadows.map(|s| pick(s.params()).map(|p| (s, p))).transpose()?;
        let compositor = compositor.map(|c| pick(c.params()).map(|p| (c, p))).transpose()?;
        Ok(FramePlan {
            preset,
            renderer,
            renderer_params,
            accelerator,
            shadows,
            strand_shader,
            compositor,
            options,
            output,
            transfer_auto,
        })
    }

    /// Whether `key` sets a parameter of this frame or of one of its stages (stage
    /// choices are not parameters).
    pub fn accepts(&self, key: &str) -> bool {
        frame_params().iter().any(|s| s.name == key)
            || self.renderer.params().iter().any(|s| s.name == key)
            || self.shadows.as_ref().is_some_and(|(s, _)| s.params().iter().any(|s| s.name == key))
            || self.compositor.as_ref().is_some_and(|(c, _)| c.params().iter().any(|s| s.name == key))
    }

    /// One line naming the stages, for messages and `--verbose`.
    pub fn describe(&self) -> String {
        let mut parts = vec![format!("renderer {}", self.renderer.name())];
        if let Some((s, _)) = &self.shadows {
            parts.push(format!("shadows {}", s.name()));
        }
        parts.push(format!("strand shader {}", self.strand_shader.name()));
        if let Some((c, _)) = &self.compositor {
            parts.push(format!("compositor {}", c.name()));
        }
        match &self.preset {
            Some(p) => format!("{} ({})", p.name, parts.join(", ")),
            None => parts.join(", "),
        }
    }
}

/// Strands in their own colour, unlit: the seed's interactive level, and what frames use
/// when no strand shader is registered at all (a binary with no hair plugins).
#[derive(Debug, Default, Clone, Copy)]
pub struct UnlitShader;

impl StrandShader for UnlitShader {
    fn name(&self) -> &str {
        "unlit"
    }
    fn summary(&self) -> &str {
        "strands in their own colour, no lighting or shadows (the seed's interactive level)"
    }
    fn uses_lights(&self) -> bool {
        false
    }
    fn shade(&self, p: &StrandPoint, _ambient: Vec3, _lights: &mut dyn Iterator<Item = LightSample>) -> Vec3 {
        p.colour
    }
}

/// Everything a frame draws but its stages.
#[derive(Clone, Copy)]
pub struct FrameRequest<'a> {
    pub scene: &'a FlatScene,
    pub camera: Camera,
    pub width: u32,
    pub height: u32,
    pub ambient: Vec3,
    pub lights: &'a [PointLight],
    /// Render only these pixels of the `width` × `height` frame (a tile), or `None` for
    /// the whole frame. The [`Rendered`] image is then the window's size, and each of its
    /// pixels has exactly the value it has in the whole frame: renderers that can draw a
    /// window that way ([`Renderer::renders_windows`]) draw little more than the window;
    /// every other stage (a renderer that cannot, the strand compositor, which draws
    /// over a whole background) works on the whole frame, which is then cropped.
    pub window: Option<PixelRect>,
}

/// One finished frame.
#[derive(Clone, Debug)]
pub struct Rendered {
    /// The frame, or its window when the request named one.
    pub image: Image,
    pub stats: RenderStats,
    /// Seconds per stage (shadows, ray tracing, hair lighting, sort, draw, ...).
    pub stages: Vec<(&'static str, f64)>,
    /// Seconds of the parts of some stages, as (stage, part, seconds): the shadow
    /// providers' build parts ([`ShadowProvider::build_parts`]) under `shadows`.
    pub stage_parts: Vec<(&'static str, &'static str, f64)>,
    /// How this image is to be written: the plan's, except that under `transfer =
    /// 'auto'` hair drawn by a radiance strand shader (`fibre`) makes it sRGB.
    pub output: OutputSettings,
}

/// Hair instances of a flattened scene, with their curves, and everything else.
pub struct HairParts {
    pub hair: Vec<(Arc<CurveSet>, FlatInstance)>,
    pub surfaces: FlatScene,
}

/// Splits a flattened scene into its curve instances (hair) and everything else.
pub fn split_hair(flat: &FlatScene) -> Result<HairParts> {
    let mut hair = Vec::new();
    let mut surfaces = FlatScene::default();
    let mut remap = vec![None; flat.prototypes.len()];
    for inst in &flat.instances {
        let proto = &flat.prototypes[inst.prototype];
        match proto.geometry()? {
            Geometry::Curves(c) => hair.push((c, inst.clone())),
            _ => {
                let idx = *remap[inst.prototype].get_or_insert_with(|| {
                    surfaces.prototypes.push(proto.clone());
                    surfaces.prototypes.len() - 1
                });
                surfaces.instances.push(FlatInstance { prototype: idx, ..inst.clone() });
            }
        }
    }
    Ok(HairParts { hair, surfaces })
}

/// How far from a strand point shadow rays start: past the fibre's own thickness
/// (`radius` in world units) and past the relative precision of `f32` positions, so that
/// thousand-unit scenes and tiny ones both work.
#[inline]
pub fn strand_ray_offset(p: Vec3, radius: f32) -> f32 {
    1e-4 * (1.0 + p.abs().max_element()) + 2.5 * radius
}

/// Where strand points find their lights: shadowed by every shadow provider (hair) and,
/// when `shadows_on`, by a shadow ray against `occluders` starting `offset` away from the
/// point. The hair's transmittance is raised to at least `min_transmittance` (the strand
/// shader's [`StrandShader::min_transmittance`]). Each traced shadow ray adds one to
/// `shadow_rays`.
#[derive(Clone, Copy)]
pub struct StrandLighting<'a> {
    pub lights: &'a [PointLight],
    pub shadows_on: bool,
    pub occluders: Option<&'a dyn TraceableScene>,
    pub providers: &'a [Arc<dyn ShadowProvider>],
    pub min_transmittance: f32,
}

impl StrandLighting<'_> {
    /// The light `li` sends to point `p` on a strand of `radius` (world units), or `None`
    /// where none arrives.
    pub fn light(&self, li: usize, p: Vec3, radius: f32, shadow_rays: &mut u64) -> Option<LightSample> {
        let hair = if self.shadows_on { self.hair_visibility(li, p, radius) } else { 1.0 };
        self.light_through(li, p, radius, hair, shadow_rays)
    }

    /// What the shadow providers (the hair) let through from light `li` to point `p` on
    /// a strand of `radius`: the product of their strand visibilities.
    #[inline]
    pub fn hair_visibility(&self, li: usize, p: Vec3, radius: f32) -> f32 {
        self.providers.iter().map(|s| s.strand_visibility(li, p, radius)).product::<f32>()
    }

    /// [`StrandLighting::light`] with the hair's visibility `hair` already known (from
    /// [`StrandLighting::hair_visibility`], or between two points that were looked up).
    pub fn light_through(
        &self,
        li: usize,
        p: Vec3,
        radius: f32,
        hair: f32,
        shadow_rays: &mut u64,
    ) -> Option<LightSample> {
        let (sample, ray) = self.unshadowed(li, p, radius, hair)?;
        match ray {
            Some((ray, length)) if self.surface_blocks(&ray, length, shadow_rays) => None,
            _ => Some(sample),
        }
    }

    /// What [`StrandLighting::light_through`] decides before the surfaces' shadow ray:
    /// `None` where no light arrives whatever the ray finds; otherwise the light that
    /// arrives where no surface is in the way, and the shadow ray (and its length) that
    /// says whether one is, when there is one to trace.
    pub fn unshadowed(&self, li: usize, p: Vec3, radius: f32, hair: f32) -> Option<(LightSample, Option<(Ray, f32)>)> {
        let offset = strand_ray_offset(p, radius);
        let light = &self.lights[li];
        let to_light = light.position.as_vec3() - p;
        let d = to_light.length();
        if d <= offset {
            return None;
        }
        let l = to_light / d;
        let colour = light.colour * light.attenuation(d);
        if !self.shadows_on {
            return Some((LightSample { direction: l, colour, transmittance: 1.0 }, None));
        }
        // Where the hair in front lets nothing through at all (the maps' transmittance
        // underflows behind a thick lock or the head) no light arrives, as for the seed:
        // the shadow ray is not traced, which on the face demo is most of the points
        // behind the head. Elsewhere a multiple-scattering model sees at least
        // `min_transmittance`.
        if hair <= 0.0 {
            return None;
        }
        let v = hair.max(self.min_transmittance);
        let ray = self.occluders.map(|_| (Ray { origin: p + l * offset, direction: l }, d - 2.0 * offset));
        Some((LightSample { direction: l, colour: colour * v, transmittance: v }, ray))
    }

    /// Whether a surface lies on `ray` within `length` (a shadow ray from
    /// [`StrandLighting::unshadowed`]); adds one to `shadow_rays`.
    pub fn surface_blocks(&self, ray: &Ray, length: f32, shadow_rays: &mut u64) -> bool {
        let Some(scene) = self.occluders else { return false };
        *shadow_rays += 1;
        scene.occluded(ray, 0.0, length)
    }
}

/// The light that reaches strand point `p` (on a strand of `radius`) from each light
/// ([`StrandLighting::light`]). This is the one place strand points find their lights,
/// for joints and for curve hits alike.
pub fn strand_lights<'a>(
    lighting: StrandLighting<'a>,
    p: Vec3,
    radius: f32,
    shadow_rays: &'a mut u64,
) -> impl Iterator<Item = LightSample> + 'a {
    (0..lighting.lights.len()).filter_map(move |li| lighting.light(li, p, radius, shadow_rays))
}

/// Renders one frame (or the window of it that `req` names) the way `plan` says.
pub fn render_frame(plan: &FramePlan, req: &FrameRequest<'_>, progress: &dyn Progress) -> Result<Rendered> {
    let window = match req.window {
        Some(w) if !w.fits(req.width, req.height) => {
            return Err(EngineError::InvalidScene(format!(
                "the window of {}x{} pixels at ({}, {}) does not fit the {}x{} frame",
                w.width, w.height, w.x, w.y, req.width, req.height
            )))
        }
        Some(w) if w == PixelRect::whole(req.width, req.height) => None,
        w => w,
    };
    let mut out = render_whole_frame(plan, req, window, progress)?;
    if let Some(w) = window {
        out.image = out.image.crop(w)?;
    }
    Ok(out)
}

/// Renders the frame at its full size; only a renderer that [`Renderer::renders_windows`]
/// is told the window, and may leave the pixels outside it black.
fn render_whole_frame(
    plan: &FramePlan,
    req: &FrameRequest<'_>,
    window: Option<PixelRect>,
    progress: &dyn Progress,
) -> Result<Rendered> {
    let job = RenderJob {
        scene: req.scene,
        camera: req.camera,
        width: req.width,
        height: req.height,
        ambient: req.ambient,
        lights: req.lights,
        options: plan.options,
        window: window.filter(|_| plan.renderer.renders_windows()),
    };
    if let Some((compositor, compositor_params)) = &plan.compositor {
        let parts = split_hair(req.scene)?;
        if !parts.hair.is_empty() {
            // The compositor may read the background a pixel beyond the window (gl-hair
            // interpolates a supersampled pixel's depth between the image pixels around
            // it), so the renderer draws that margin too, and a tile's pixels are those
            // of the whole frame; the frame is cropped to the window afterwards.
            let grown = |w: PixelRect| {
                let (x, y) = (w.x.saturating_sub(1), w.y.saturating_sub(1));
                let x1 = w.x.saturating_add(w.width).saturating_add(1).min(req.width);
                let y1 = w.y.saturating_add(w.height).saturating_add(1).min(req.height);
                PixelRect { x, y, width: x1 - x, height: y1 - y }
            };
            let job = RenderJob { window: job.window.map(grown), ..job };
            return composited(plan, &job, &parts, compositor.as_ref(), compositor_params, progress);
        }
    }
    let ctx = RenderContext {
        accelerator: plan.accelerator.as_ref(),
        prebuilt: None,
        shadow_providers: &[],
        strand_shader: plan.strand_shader.as_ref(),
        params: &plan.renderer_params,
        progress,
    };
    let out = plan.renderer.render(&job, &ctx)?;
    Ok(Rendered {
        image: out.image,
        stats: out.stats,
        stages: vec![("render", out.stats.trace_seconds)],
        stage_parts: Vec::new(),
        output: plan.output,
    })
}

fn composited(
    plan: &FramePlan,
    job: &RenderJob<'_>,
    parts: &HairParts,
    compositor: &dyn StrandCompositor,
    compositor_params: &StageParams,
    progress: &dyn Progress,
) -> Result<Rendered> {
    let mut stages = Vec::new();
    let mut stage_parts = Vec::new();
    let lit = plan.strand_shader.uses_lights();
    let shadows_on = lit && job.options.shadows;

    // The hair's points are copied per occurrence below (to world space for the shadows,
    // lit for the compositor), so a hair drawn under many parents is checked against the
    // memory budget before any of those copies is made.
    check_hair_copies(parts, shadows_on && plan.shadows.is_some(), job.options.hair_density)?;

    // 1. The hair's shadows, for surfaces and for the hair itself.
    let mut providers: Vec<Arc<dyn ShadowProvider>> = Vec::new();
    if let (true, Some((factory, params))) = (shadows_on, &plan.shadows) {
        let start = Instant::now();
        let occluders: Vec<(Arc<CurveSet>, Mat4)> =
            parts.hair.iter().map(|(c, i)| (c.clone(), i.world_from_object.as_mat4())).collect();
        let provider = factory.build(job.lights, &occluders, params)?;
        stages.push(("shadows", start.elapsed().as_secs_f64()));
        stage_parts.extend(provider.build_parts().into_iter().map(|(part, s)| ("shadows", part, s)));
        providers.push(provider);
    }

    // 2. The surfaces' acceleration structure, built once: the joints' shadow rays need it,
    // and a renderer that traces uses the same one.
    let start = Instant::now();
    let surfaces =
        if shadows_on { Some(plan.accelerator.build(&SceneGeometry::from_flat(&parts.surfaces)?)?) } else { None };
    let build_seconds = start.elapsed().as_secs_f64();
    if surfaces.is_some() {
        stages.push(("surface bvh", build_seconds));
    }

    // 3. The other geometry, to colour and depth.
    let start = Instant::now();
    let surface_job = RenderJob { scene: &parts.surfaces, ..*job };
    let ctx = RenderContext {
        accelerator: plan.accelerator.as_ref(),
        prebuilt: surfaces.as_deref(),
        shadow_providers: &providers,
        strand_shader: plan.strand_shader.as_ref(),
        params: &plan.renderer_params,
        progress,
    };
    let traced = plan.renderer.render(&surface_job, &ctx)?;
    stages.push(("surfaces", start.elapsed().as_secs_f64()));

    // 4. Every kept joint, lit on the CPU, or (when the compositor runs the shader's GPU
    // model) given the visibility of each light for the GPU to shade with.
    let start = Instant::now();
    let lighting = StrandLighting {
        lights: job.lights,
        shadows_on,
        occluders: surfaces.as_deref(),
        providers: &providers,
        min_transmittance: plan.strand_shader.min_transmittance(),
    };
    let strands = match gpu_model(plan.strand_shader.as_ref(), compositor, job.lights.len()) {
        Some(model) => {
            // Hair the background hides is not lit, where the compositor hides it too.
            // GRSH_NO_OCCLUSION lights every point, for checking that this changes nothing
            // in the image (tests/hair_render.rs).
            let blocks = compositor
                .occlusion_reach()
                .filter(|_| std::env::var_os("GRSH_NO_OCCLUSION").is_none())
                .map(|r| (DepthBlocks::new(&job.camera, &traced.image), r));
            let s = joint_visibility(plan, job, parts, lighting, model, blocks.as_ref())?;
            stages.push(("hair visibility", start.elapsed().as_secs_f64()));
            s
        }
        None => {
            let s = light_joints(plan, job, parts, lighting);
            stages.push(("hair lighting", start.elapsed().as_secs_f64()));
            s
        }
    };

    // 5. The strands over the image.
    let blend = parts.hair.iter().any(|(c, _)| c.strand_colours.iter().any(|rgba| rgba[3] < 1.0));
    let out = compositor.composite(&CompositeJob {
        camera: job.camera,
        strands: &strands,
        background: &traced.image,
        blend,
        samples: job.options.samples_per_pixel,
        params: compositor_params,
    })?;
    stages.extend(out.timings.iter().copied());
    let mut stats = traced.stats;
    stats.build_seconds += build_seconds;
    // The hair's colours are radiance: the whole frame is written as such.
    let mut output = plan.output;
    if plan.transfer_auto && plan.strand_shader.pixel_meaning() == crate::traits::PixelMeaning::Radiance {
        output.transfer = Transfer::Srgb;
    }
    Ok(Rendered { image: out.image, stats, stages, stage_parts, output })
}

/// Refuses a frame whose per-occurrence copies of the hair would not fit the memory
/// budget: a shadow provider keeps every occurrence's points in world space (16 bytes a
/// point), and the lit strands hold a position and a colour a kept point (28 bytes), which
/// the compositor copies once more into its vertex buffers.
fn check_hair_copies(parts: &HairParts, shadows: bool, density: f32) -> Result<()> {
    let points: f64 = parts.hair.iter().map(|(c, _)| c.points.len() as f64).sum();
    let kept = points * f64::from(density.clamp(1e-6, 1.0));
    let bytes = if shadows { points * 16.0 } else { 0.0 } + kept * 28.0 * 2.0;
    crate::budget::check(
        &format!("lighting the hair ({} occurrences of hair, {:.3e} points in all)", parts.hair.len(), points),
        bytes,
        "draw the hair under fewer parents, lower its `density` or `segments`, or render with \
         the `path` renderer, which shares one copy of the strands between instances",
    )
}

/// World-space strands with a shaded colour at every point; every ⌈1/density⌉-th strand.
fn light_joints(plan: &FramePlan, job: &RenderJob<'_>, parts: &HairParts, lighting: StrandLighting<'_>) -> LitStrands {
    let eye = job.camera.eye.as_vec3();
    let step = (1.0 / job.options.hair_density.clamp(1e-6, 1.0)).round().max(1.0) as usize;
    let shader = plan.strand_shader.as_ref();
    let lit = shader.uses_lights();
    let accelerator = plan.accelerator.as_ref();
    let mut out = LitStrands::default();
    for (curves, inst) in &parts.hair {
        let m = inst.world_from_object.as_mat4();
        let radius_scale = Mat3::from_mat4(m).determinant().abs().cbrt();
        let material = inst.material;
        // Points, colours and radii of one strand.
        type Strand = (Vec<Vec3>, Vec<[f32; 4]>, Vec<f32>);
        let shaded: Vec<Strand> = (0..curves.strand_count())
            .into_par_iter()
            .step_by(step)
            .map_init(
                || accelerator.prepare_thread(),
                |_, s| {
                    let rgba = curves.strand_colours.get(s).copied().unwrap_or([1.0; 4]);
                    let colour = Vec3::new(rgba[0], rgba[1], rgba[2]);
                    let strand = curves.strand(s);
                    let pts: Vec<Vec3> = strand.iter().map(|&(p, _)| m.transform_point3(p)).collect();
                    let radii: Vec<f32> = strand.iter().map(|&(_, r)| r * radius_scale).collect();
                    let colours = (0..pts.len())
                        .map(|j| {
                            if !lit {
                                let c = shader.shade(
                                    &StrandPoint {
                                        position: pts[j],
                                        tangent: Vec3::X,
                                        to_eye: Vec3::Z,
                                        colour,
                                        material,
                                    },
                                    job.ambient,
                                    &mut std::iter::empty(),
                                );
                                return [c.x, c.y, c.z, rgba[3]];
                            }
                            let p = pts[j];
                            // A strand of one point (cyHair allows them) has no direction.
                            let tangent = match (j.checked_sub(1), pts.get(j + 1)) {
                                (_, Some(&next)) => next - pts[j],
                                (Some(before), None) => pts[j] - pts[before],
                                (None, None) => Vec3::ZERO,
                            };
                            let point = StrandPoint {
                                position: p,
                                tangent: tangent.normalize_or_zero(),
                                to_eye: (eye - p).normalize_or_zero(),
                                colour,
                                material,
                            };
                            let mut rays = 0;
                            let mut lights = strand_lights(lighting, p, radii[j], &mut rays);
                            let c = shader.shade(&point, job.ambient, &mut lights);
                            [c.x, c.y, c.z, rgba[3]]
                        })
                        .collect();
                    (pts, colours, radii)
                },
            )
            .collect();
        for (pts, colours, radii) in shaded {
            out.strand_starts.push(out.points.len() as u32);
            out.points.extend(pts);
            out.colours.extend(colours);
            out.radii.extend(radii);
        }
    }
    out
}

/// The GPU model the compositor runs for `shader`, when it runs it and the frame fits its
/// limits ([`MAX_GPU_LIGHTS`]).
fn gpu_model<'s>(shader: &'s dyn StrandShader, compositor: &dyn StrandCompositor, lights: usize) -> Option<&'s str> {
    shader.gpu_model().filter(|m| compositor.gpu_models().contains(m) && lights <= MAX_GPU_LIGHTS)
}

/// How close (as a ratio) the hair's transmittance at two strand points two apart must be
/// for the point between them to take theirs rather than look itself up
/// ([`joint_visibility`]). At 0.7 their optical depths differ by at most 0.36, and the
/// point between takes their mean. On the face demo's Hair Lighting this left the image
/// within 0.007 levels of every point looked up (6 at most) and took the stage from 80–85
/// to 71–74 ms; taking every point between from its neighbours (64 ms) moved it by 0.05
/// levels on average, up to 10, in the deep hair, where the multiple scattering term reads
/// small transmittances.
const CLOSE_VISIBILITY: f32 = 0.7;

/// Whether a strand point is worth lighting.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Seen {
    Maybe,
    Hidden,
}

/// Marks in `seen` the points of one strand (world `points`, `radii`) all of whose
/// segments the background hides, for a compositor whose fragments reach `reach` pixels
/// beyond a strand's half diameter. The test is that of the compositor's own culling
/// with more margin (the strand's half diameter plus `reach` plus a pixel, against the
/// compositor's at most `reach` less half a pixel) and ten times its depth slack, so that
/// it never marks a point of a segment the compositor draws.
fn mark_hidden(blocks: &DepthBlocks, reach: f32, points: &[Vec3], radii: &[f32], seen: &mut Vec<Seen>) {
    seen.clear();
    seen.resize(points.len(), Seen::Maybe);
    if points.len() < 2 {
        return;
    }
    let screen: Vec<_> = points.iter().zip(radii).map(|(&p, &r)| blocks.project(p).map(|s| (s, r))).collect();
    let segment_hidden = |k: usize| match (screen[k], screen[k + 1]) {
        (Some((a, ra)), Some((b, rb))) => {
            let diameter = (2.0 * ra * a.pixels_per_unit).max(2.0 * rb * b.pixels_per_unit);
            let margin = reach + 0.5 * (diameter + 1.0) + 1.0;
            blocks.hides((a.x, a.y), (b.x, b.y), margin, a.z.min(b.z), 1e-3)
        }
        _ => false,
    };
    let mut before = true;
    let last = points.len() - 1;
    for (k, s) in seen.iter_mut().enumerate() {
        let after = k == last || segment_hidden(k);
        if before && after {
            *s = Seen::Hidden;
        }
        before = after;
    }
}

/// World-space strands with what the GPU shades them from, every ⌈1/density⌉-th strand:
/// per point the radius, the fibre's absorption (in `colours`) and material, and each
/// light's visibility. [`StrandShader::shade`] is not called.
fn joint_visibility(
    plan: &FramePlan,
    job: &RenderJob<'_>,
    parts: &HairParts,
    lighting: StrandLighting<'_>,
    model: &str,
    hidden: Option<&(DepthBlocks, f32)>,
) -> Result<LitStrands> {
    let step = (1.0 / job.options.hair_density.clamp(1e-6, 1.0)).round().max(1.0) as usize;
    let accelerator = plan.accelerator.as_ref();
    let mut gpu = GpuStrandShading {
        model: model.to_string(),
        eye: job.camera.eye.as_vec3(),
        ambient: job.ambient,
        lights: job.lights.to_vec(),
        ..GpuStrandShading::default()
    };
    let mut out = LitStrands::default();
    for (curves, inst) in &parts.hair {
        let m = inst.world_from_object.as_mat4();
        let radius_scale = Mat3::from_mat4(m).determinant().abs().cbrt();
        let hair = inst.material.and_then(|m| m.hair);
        let base = FibreParams::new(hair.as_ref(), Vec3::ONE);
        let index = match gpu.materials.iter().position(|p| *p == base) {
            Some(i) => i,
            None => {
                if gpu.materials.len() == MAX_GPU_MATERIALS {
                    return Err(EngineError::InvalidScene(format!(
                        "more than {MAX_GPU_MATERIALS} hair materials in one frame for GPU strand shading"
                    )));
                }
                gpu.materials.push(base);
                gpu.materials.len() - 1
            }
        } as u32;
        // Every kept strand's place in the output, worked out first so that the strands
        // are written straight into their slices of the frame's arrays: no per-strand
        // vectors to allocate, collect and copy. Each point's values depend on that point
        // alone, so they are the same for any thread count.
        let kept: Vec<usize> = (0..curves.strand_count()).step_by(step).collect();
        let first = out.points.len();
        let mut total = 0;
        for &s in &kept {
            out.strand_starts.push((first + total) as u32);
            total += curves.strand(s).len();
        }
        out.points.resize(first + total, Vec3::ZERO);
        out.colours.resize(first + total, [0.0; 4]);
        out.radii.resize(first + total, 0.0);
        gpu.point_material.resize(first + total, 0);
        gpu.transmittance.resize(first + total, [0; 4]);
        // Work items of `CHUNK` strands: few enough to split cheaply, enough to balance.
        const CHUNK: usize = 64;
        let mut items = Vec::with_capacity(kept.len().div_ceil(CHUNK));
        let (mut points, mut colours, mut radii) =
            (&mut out.points[first..], &mut out.colours[first..], &mut out.radii[first..]);
        let (mut materials, mut vis) = (&mut gpu.point_material[first..], &mut gpu.transmittance[first..]);
        for strands in kept.chunks(CHUNK) {
            let n: usize = strands.iter().map(|&s| curves.strand(s).len()).sum();
            let (p, rest) = std::mem::take(&mut points).split_at_mut(n);
            points = rest;
            let (c, rest) = std::mem::take(&mut colours).split_at_mut(n);
            colours = rest;
            let (r, rest) = std::mem::take(&mut radii).split_at_mut(n);
            radii = rest;
            let (m, rest) = std::mem::take(&mut materials).split_at_mut(n);
            materials = rest;
            let (v, rest) = std::mem::take(&mut vis).split_at_mut(n);
            vis = rest;
            items.push((strands, p, c, r, m, v));
        }
        items.into_par_iter().for_each_init(
            || accelerator.prepare_thread(),
            |_, (strands, points, colours, radii, materials, vis)| {
                let mut at = 0;
                let mut rays = 0;
                let mut seen = Vec::new();
                let mut hair_vis: Vec<f32> = Vec::new();
                let mut open: Vec<Option<bool>> = Vec::new();
                for &s in strands {
                    let strand = curves.strand(s);
                    let n = strand.len();
                    let range = at..at + n;
                    at += n;
                    let rgba = curves.strand_colours.get(s).copied().unwrap_or([1.0; 4]);
                    let sigma = FibreParams::new(hair.as_ref(), Vec3::new(rgba[0], rgba[1], rgba[2])).sigma_a;
                    colours[range.clone()].fill([sigma.x, sigma.y, sigma.z, rgba[3]]);
                    for (j, mat) in materials[range.clone()].iter_mut().enumerate() {
                        *mat = if j + 1 == n { index | 1 << 31 } else { index };
                    }
                    for ((p, r), &(q, rq)) in
                        points[range.clone()].iter_mut().zip(&mut radii[range.clone()]).zip(strand)
                    {
                        (*p, *r) = (m.transform_point3(q), rq * radius_scale);
                    }
                    if let Some((blocks, reach)) = hidden {
                        mark_hidden(blocks, *reach, &points[range.clone()], &radii[range.clone()], &mut seen);
                    }
                    let (pts, rs) = (&points[range.clone()], &radii[range.clone()]);
                    let lit = |j: usize| hidden.is_none() || seen[j] != Seen::Hidden;
                    vis[range.clone()].fill([0; 4]);
                    // A point has four bytes, one per light (`gpu_model` allows no more).
                    for li in 0..lighting.lights.len().min(MAX_GPU_LIGHTS) {
                        // The hair's shadow is looked up at every other point and the ends.
                        // A point between two whose transmittances are within
                        // `CLOSE_VISIBILITY` of each other takes halfway between their
                        // optical depths (the geometric mean of the transmittances; their
                        // mean would light a point between a shadowed neighbour and a lit
                        // one); the others are looked up. The maps' filter is some three
                        // texels wide, and consecutive points lie about a texel apart in
                        // them, so where the neighbours agree the lookup between is close
                        // to that, and the lookups are most of this stage. The shadow rays
                        // (the head's sharp shadow) follow the same pattern below.
                        hair_vis.clear();
                        hair_vis.extend((0..n).map(|j| {
                            let looked_up = j % 2 == 0 || j + 1 == n;
                            if looked_up && lit(j) && lighting.shadows_on {
                                lighting.hair_visibility(li, pts[j], rs[j])
                            } else {
                                1.0
                            }
                        }));
                        if lighting.shadows_on {
                            for j in (1..n.saturating_sub(1)).step_by(2) {
                                // Hidden neighbours were not looked up: a lit point between
                                // them looks itself up.
                                let (a, b) = (hair_vis[j - 1], hair_vis[j + 1]);
                                let near = lit(j - 1) && lit(j + 1) && a.min(b) >= CLOSE_VISIBILITY * a.max(b);
                                hair_vis[j] = match (lit(j), near) {
                                    (false, _) => 1.0,
                                    (true, true) => (a * b).sqrt(),
                                    (true, false) => lighting.hair_visibility(li, pts[j], rs[j]),
                                };
                            }
                        }
                        // The surfaces' shadow rays are traced at every other point and
                        // the ends, as the lookups are; a point between two whose rays
                        // agree (both blocked, or both clear) takes theirs, and the others
                        // trace their own. A surface's shadow edge crosses a strand once
                        // where its neighbours disagree, and the points are about a
                        // centimetre apart on a head.
                        open.clear();
                        open.resize(n, None);
                        let t = &mut vis[range.clone()];
                        for pass in 0..2 {
                            for j in 0..n {
                                let first = j % 2 == 0 || j + 1 == n;
                                if first != (pass == 0) || !lit(j) {
                                    continue;
                                }
                                let Some((sample, ray)) = lighting.unshadowed(li, pts[j], rs[j], hair_vis[j]) else {
                                    continue;
                                };
                                let clear = match (
                                    pass,
                                    j.checked_sub(1).and_then(|k| open[k]),
                                    open.get(j + 1).copied().flatten(),
                                ) {
                                    (1, Some(a), Some(b)) if a == b => a,
                                    _ => ray
                                        .is_none_or(|(ray, length)| !lighting.surface_blocks(&ray, length, &mut rays)),
                                };
                                open[j] = Some(clear);
                                t[j][li] = if clear { transmittance_byte(sample.transmittance) } else { 0 };
                            }
                        }
                    }
                }
            },
        );
    }
    out.gpu = Some(gpu);
    Ok(out)
}
