//! The hair shadow cube: shadows of hair strands on everything the ray tracer shades,
//! from depth maps rendered at each light (the seed's shadow buffers).
//!
//! It owns a [`ShadowProviderFactory`] ([`ShadowCubeFactory`], `"shadow-cube"`) and the
//! provider it builds ([`ShadowCubes`]). For each light, six square depth maps of the hair
//! are rendered — 90° fields of view looking along +x, −x, +y, −y, +z and −z from the
//! light (faces 0 to 5, [`FACE_NAMES`]) — each kept with its view-projection matrix. The
//! maps are rasterised on the CPU: deterministic, no context to create, and at shadow
//! resolutions they are small. A point is in shadow from a light when it lies deeper than
//! the depth stored where it projects.
//!
//! It depends on the engine alone and must not import another plugin, FFI or OpenGL; the
//! ray tracer meets it only through [`ShadowProvider`].
//!
//! # Conventions
//!
//! - **Faces.** Face `f` looks along [`face_direction`]`(f)`; a direction from the light
//!   belongs to the face of its dominant axis ([`dominant_face`]; ties go x, y, z). Each
//!   face's matrix maps a world point to clip coordinates with `x/w, y/w ∈ [−1, 1]` inside
//!   the face and `w` the point's depth along the face's axis; `z` is OpenGL's infinite
//!   perspective, `z/w = 1 − 2·near/w`, unused here.
//! - **Maps.** Row-major, `resolution²` texels; texel `(col, row)` covers
//!   `x/w ∈ [2·col/res − 1, 2·(col+1)/res − 1)` and likewise `y/w` for `row` (row 0 at
//!   `y/w = −1`, OpenGL window order). Each texel stores the smallest **face-axis depth**
//!   (`w`, not the Euclidean distance) of hair within it, `+∞` where there is none. A face
//!   that no hair reaches is not allocated: [`ShadowCubes::face`] gives it as an empty
//!   slice, which reads as all `+∞`.
//! - **Rasterising.** Every strand segment, mapped to world space by its curve set's
//!   matrix (radii by the matrix's mean scale, `|det|^(1/3)`, as the Mitsuba export does),
//!   is clipped against each face's frustum, so a segment crossing face boundaries is drawn
//!   into every face it crosses. It is drawn as a conservative 1-texel line: every texel
//!   the projected line passes through gets the nearest depth of the line within it. Where
//!   the strand's radius projects wider than half a texel it is widened to a capsule of
//!   that radius (at most [`MAX_WIDEN_TEXELS`]). Chunks of segments are drawn in parallel
//!   (rayon) into per-chunk maps merged by minimum, so the maps do not depend on the
//!   thread count.
//! - **Lookup.** [`ShadowProvider::visibility`] picks the face of the dominant axis of
//!   `p − light`, projects `p`, and reads its texel: 0 when `w > stored·(1 + depth_bias)`,
//!   else 1. With [`ShadowCubeOptions::pcf`] it reads the 2×2 texels around the projection
//!   instead and returns the bilinearly weighted fraction of them that pass, in `[0, 1]`.
//!   Points within `near` (`1e-5·(1 + |light|∞)`) of the light are lit, and so is every
//!   point for a light index out of range (the provider knows only the lights it was
//!   built for). With no occluders, or no strands, every point is lit.
//!
//! # Parameters
//!
//! The stage's parameters (`resolution`, `depth_bias`, `pcf`, `widen`) are declared once,
//! in [`ShadowCubeFactory`]'s `ParamSpec`s; `grsh --plugins` lists them and
//! docs/LUA-API.md's table is generated from them. Why the depth bias exists: texels
//! store the nearest hair, so a strand's own points lie up to a texel's depth range
//! behind it; the bias keeps hair from shadowing itself and surfaces just under a
//! strand's root from acne. At 512 texels 1 % is about 2.5 texels' worth.

mod cube;
mod raster;

use std::sync::Arc;

use grsh_engine::glam::Mat4;
use grsh_engine::{
    CurveSet, EngineError, ParamSpec, ParamValue, Plugin, PointLight, Registry, Result, ShadowProvider,
    ShadowProviderFactory, StageParams,
};

pub use cube::{ShadowCube, ShadowCubes, Texel, DEFAULT_DEPTH_BIAS, MAX_RESOLUTION};
pub use raster::{dominant_face, face_direction, FACE_COUNT, FACE_NAMES, MAX_WIDEN_TEXELS};

/// Registers [`ShadowCubeFactory`] with default options.
#[derive(Debug, Default)]
pub struct ShadowCubePlugin;

impl Plugin for ShadowCubePlugin {
    fn name(&self) -> &'static str {
        "shadow-cube"
    }
    fn build(&self, registry: &mut Registry) -> Result<()> {
        registry.register_shadow_provider(ShadowCubeFactory::default())
    }
}

/// How lookups treat the maps and how strands are drawn; see the crate docs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowCubeOptions {
    /// A point is shadowed when its face-axis depth exceeds `stored·(1 + depth_bias)`.
    /// Finite and ≥ 0.
    pub depth_bias: f32,
    /// Read 2×2 texels and return the weighted fraction lit, instead of 0 or 1.
    pub pcf: bool,
    /// Draw strands as wide as their projected radius where that exceeds half a texel.
    pub widen: bool,
}

impl Default for ShadowCubeOptions {
    fn default() -> Self {
        ShadowCubeOptions { depth_bias: DEFAULT_DEPTH_BIAS, pcf: false, widen: true }
    }
}

/// Builds [`ShadowCubes`] (the factory named `"shadow-cube"`); its parameters default to
/// the options it was made with.
#[derive(Clone, Debug)]
pub struct ShadowCubeFactory {
    specs: Vec<ParamSpec>,
}

impl Default for ShadowCubeFactory {
    fn default() -> Self {
        ShadowCubeFactory::new(ShadowCubeOptions::default())
    }
}

impl ShadowCubeFactory {
    pub fn new(options: ShadowCubeOptions) -> ShadowCubeFactory {
        let specs = vec![
            ParamSpec::optional(
                "resolution",
                ParamValue::Count(512),
                "texels on a side of each of the six depth maps of a light's cube",
            ),
            ParamSpec::optional(
                "depth_bias",
                ParamValue::number_f32(options.depth_bias),
                "how much deeper than the stored depth, relative to it, a point must lie to be shadowed",
            ),
            ParamSpec::optional("pcf", ParamValue::Bool(options.pcf), "2x2 percentage-closer filtering of lookups"),
            ParamSpec::optional(
                "widen",
                ParamValue::Bool(options.widen),
                "draw strands as wide as their projected radius where that exceeds half a texel",
            ),
        ];
        ShadowCubeFactory { specs }
    }

    /// The options and resolution `params` (checked against this factory's specs) say.
    pub fn options(params: &StageParams) -> Result<(ShadowCubeOptions, u32)> {
        let resolution = params.count("resolution")?;
        let resolution = u32::try_from(resolution)
            .map_err(|_| EngineError::Param(format!("shadow-cube: resolution {resolution} is too large")))?;
        let depth_bias = params.number("depth_bias")? as f32;
        if !(depth_bias >= 0.0 && depth_bias.is_finite()) {
            return Err(EngineError::Param(format!("shadow-cube: depth_bias must be at least 0, got {depth_bias}")));
        }
        Ok((ShadowCubeOptions { depth_bias, pcf: params.bool("pcf")?, widen: params.bool("widen")? }, resolution))
    }
}

impl ShadowProviderFactory for ShadowCubeFactory {
    fn name(&self) -> &str {
        "shadow-cube"
    }
    fn summary(&self) -> &str {
        "the seed's shadow buffers: per light six depth maps of the hair, each point lit or not"
    }
    fn params(&self) -> &[ParamSpec] {
        &self.specs
    }

    fn build(
        &self,
        lights: &[PointLight],
        occluders: &[(Arc<CurveSet>, Mat4)],
        params: &StageParams,
    ) -> Result<Arc<dyn ShadowProvider>> {
        let (options, resolution) = ShadowCubeFactory::options(params)?;
        // Six maps per light, plus one per face for each chunk drawn at once (one per
        // thread), before anything is drawn: `resolution = 16384` with three lights is
        // an error, not an abort.
        if !occluders.is_empty() {
            let bytes = grsh_engine::cube_faces::cube_maps_bytes(lights.len(), (resolution as f64).powi(2) * 4.0);
            grsh_engine::budget::check(
                &format!("the shadow cube ({} lights, {resolution}² texels a face)", lights.len()),
                bytes,
                "lower `resolution` (--shadow-resolution) or use fewer lights",
            )?;
        }
        Ok(Arc::new(ShadowCubes::build(lights, occluders, resolution, options)?))
    }
}
