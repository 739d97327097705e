//! Deep opacity shadow maps (Yuksel & Keyser 2008): fractional hair shadows on hair and
//! on everything the ray tracer shades.
//!
//! It owns a [`ShadowProviderFactory`] ([`DeepOpacityFactory`], `"deep-opacity"`) and
//! the provider it builds ([`DeepOpacityMaps`]). A binary shadow map (the seed's shadow
//! cube) says only whether some strand lies nearer the light; thin strands then cast
//! hard, texel-sized combs and sawtooth edges. Hair is a translucent volume, so this
//! provider stores, per texel, how much hair lies between the light and each depth, and
//! turns it into a transmittance.
//!
//! It depends on the engine alone and must not import another plugin, FFI or OpenGL; the
//! ray tracer and the hair pipeline meet it only through [`ShadowProvider`]. The face
//! conventions (which of the six 90° faces a direction falls in, clip coordinates,
//! texel rows) are the engine's [`grsh_engine::cube_faces`], the same as the shadow
//! cube's.
//!
//! # What each light's maps look at
//!
//! A light outside the hair's bounds (radii included) whose hair fits in less than 90°
//! gets **one square frustum fitted around the hair**, along the direction to the
//! bounds' centre, just wide enough to hold every strand and a few texels of margin for
//! the filter (face 0; the other five stay empty). A cube face spreads its texels over
//! 90°, of which a head or a lock seen from a light a few sizes away fills a small part;
//! the fitted frustum puts them all on the hair. Its magnification over a cube face is
//! at most 3× (a half-angle of about 18° at the narrowest): finer than that the texels
//! would be smaller than the strands' spacing, and the per-joint lookups would see single
//! strands' shadows as speckle, while the build, one sample per texel of a strand's
//! projected length, costs more with every step. A light among the hair, or hair that
//! surrounds it, keeps the six 90° faces of a cube.
//!
//! # How the maps are built
//!
//! For each light, every strand segment (in world space, radii scaled by the matrix's
//! mean scale `|det|^(1/3)`) is clipped to each face it crosses and stepped in screen
//! space along its major axis, one sample at each texel centre it passes (columns for a
//! segment nearer horizontal, rows otherwise; a strand's segments share their ends and
//! step each centre once). Each sample carries the area of strand in its texel-wide
//! slab, in texels² (projected diameter × length per step), and is **splatted linearly
//! across** onto the two texels whose centres surround it, as an anti-aliased line is
//! drawn (Wu 1991); a strand wider across than a texel is split over its extent first.
//! Every step deposits the same whatever the strand's angle to the texel grid, and the
//! sum across is constant: this is what removes the comb.
//!
//! 1. **Depth pass**: each texel keeps the nearest face-axis depth `d0` of the samples
//!    that lie in it.
//! 2. **Opacity pass**: each sample adds its coverage, splatted onto its two texels, to
//!    one of `layers` depth layers, chosen by its depth behind the `d0` of the texel it
//!    lies in. Layer `k` spans `[b_k, b_{k+1})` behind `d0` with `b_k = t·(2^k − 1)`: the
//!    first is `t` thick and each next one twice as thick (hair near its lit surface
//!    needs the finest steps), the last also takes everything deeper. `t` is
//!    `layer_thickness` × the hair's depth extent from the light (the farthest minus the
//!    nearest hair point), so the default suits a head at any scale and any light
//!    distance.
//!
//! Coverage is accumulated as fixed-point integers (2⁻²⁰ of a texel, saturating): integer
//! sums and minima do not depend on their order, so the maps are bit-identical for any
//! thread count. The segments are first clipped to the faces, set up as lines and binned,
//! in parallel by chunks of strands, by the bands of rows (about 256 KiB of maps) they
//! reach. Each band of each face is then one task that steps its lines and writes only
//! its own rows of the finished maps, in both passes: there are no per-thread maps to
//! allocate and merge, and a band's texels stay in cache while hair in strand order
//! jumps across the face. Both passes step the lines afresh: a step costs less than
//! storing its sample and reading it back (the face demo's two lights take 5 and 8
//! million), and the build holds no samples.
//!
//! # Lookup
//!
//! [`ShadowProvider::visibility`] picks the face (the fitted frustum, or the cube face of
//! the dominant axis of `p − light`) and
//! projects `p`. Over the texels within `filter` texels of the projection (a separable
//! tent, `filter = 1` being bilinear) it takes the weighted mean of the first hair depth
//! (over texels that have one) and of each layer's coverage, and looks the point's depth
//! `z` up in that mixed profile: the optical depth is `absorption` × the coverage of the
//! layers in front of `z − d0`, interpolated linearly within the layer it falls in, and
//! the visibility is `exp(−τ)`. Mixing the depths keeps the lit side of a slope of hair
//! lit (the neighbours' first depths average to about the point's own, where each on its
//! own would put it behind the nearer ones' hair), and the result is continuous in the
//! point's position and fractional. `z` is first moved `depth_bias · d0` nearer the
//! light, so that a strand's own points do not shadow themselves.
//!
//! A point on a strand (the hair pipeline's lookups, [`ShadowProvider::strand_visibility`]
//! with the strand's radius) also leaves out **its own strand's coverage**: its samples
//! lie at its own depth, in the layer the point falls in, where the linear profile
//! spreads them over the layer's thickness, so a point would be shadowed by part of its
//! own fibre, the more so the finer the maps. The fibre's own shadow is the shading
//! model's business (its BSDF lights the fibre's whole cross-section), so the strand's
//! expected share of the filtered coverage, its projected diameter in texels times the
//! tent's overlap with its own linear splat across, is taken out of that layer. Surfaces get
//! the plain lookup. A point in front of the
//! first hair depth is lit; a point within `near` (`1e-5·(1 + |light|∞)`) of the light, a
//! light index out of range and a face no hair reaches are lit. A fully covering layer of
//! hair with `absorption` 1 lets `e⁻¹` through.
//!
//! # Parameters
//!
//! `resolution`, `layers`, `layer_thickness`, `absorption`, `filter` and `depth_bias`
//! are declared once, in [`DeepOpacityFactory`]'s `ParamSpec`s; `grsh --plugins` lists
//! them and docs/LUA-API.md's table is generated from them.

mod maps;

use std::sync::Arc;

use grsh_engine::glam::Mat4;
use grsh_engine::{
    CurveSet, EngineError, ParamSpec, ParamValue, Plugin, PointLight, Registry, Result, ShadowProvider,
    ShadowProviderFactory, StageParams,
};

pub use maps::{DeepOpacityMaps, FaceMaps, COVERAGE_SCALE, PASS_NAMES};

/// The largest resolution accepted: beyond it six faces of several layers are gigabytes.
pub const MAX_RESOLUTION: u32 = 8192;
/// The most depth layers accepted.
pub const MAX_LAYERS: u32 = 16;
/// The widest lookup filter accepted, in texels of radius.
pub const MAX_FILTER: f32 = 16.0;
/// The widest a sample is spread across a strand's projected width, in texels: a strand
/// a few radii from the light would otherwise cover most of a face.
pub const MAX_WIDTH_TEXELS: f32 = 64.0;

/// Registers [`DeepOpacityFactory`] with default options.
#[derive(Debug, Default)]
pub struct DeepOpacityPlugin;

impl Plugin for DeepOpacityPlugin {
    fn name(&self) -> &'static str {
        "deep-opacity"
    }
    fn build(&self, registry: &mut Registry) -> Result<()> {
        registry.register_shadow_provider(DeepOpacityFactory::default())
    }
}

/// What the maps hold and how lookups read them; see the crate docs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeepOpacityOptions {
    /// Texels on a side of each face, 1 to [`MAX_RESOLUTION`].
    pub resolution: u32,
    /// Depth layers per texel, 1 to [`MAX_LAYERS`].
    pub layers: u32,
    /// The first layer's thickness as a fraction of the hair's depth extent from the
    /// light, > 0 and finite.
    pub layer_thickness: f32,
    /// Optical depth of hair that covers a texel once, ≥ 0 and finite.
    pub absorption: f32,
    /// Radius of the lookup's tent filter in texels, 1 (bilinear) to [`MAX_FILTER`].
    pub filter: f32,
    /// How far in front of a point, relative to the first hair depth, the point is looked
    /// up, ≥ 0 and finite.
    pub depth_bias: f32,
}

impl Default for DeepOpacityOptions {
    fn default() -> Self {
        DeepOpacityOptions {
            resolution: 512,
            layers: 4,
            layer_thickness: 0.02,
            absorption: 1.0,
            filter: 1.5,
            depth_bias: 0.0015,
        }
    }
}

impl DeepOpacityOptions {
    /// Every option in its range, or an error naming the parameter and the range.
    pub fn check(&self) -> Result<()> {
        let bad = |key: &str, range: &str, got: String| {
            Err(EngineError::Param(format!("deep-opacity: `{key}` must be {range}, got {got}")))
        };
        if !(1..=MAX_RESOLUTION).contains(&self.resolution) {
            return bad("resolution", &format!("1 to {MAX_RESOLUTION} texels"), self.resolution.to_string());
        }
        if !(1..=MAX_LAYERS).contains(&self.layers) {
            return bad("layers", &format!("1 to {MAX_LAYERS}"), self.layers.to_string());
        }
        if !(self.layer_thickness > 0.0 && self.layer_thickness.is_finite()) {
            return bad(
                "layer_thickness",
                "a fraction of the hair's depth extent greater than 0",
                self.layer_thickness.to_string(),
            );
        }
        if !(self.absorption >= 0.0 && self.absorption.is_finite()) {
            return bad("absorption", "a finite number of at least 0", self.absorption.to_string());
        }
        if !(1.0..=MAX_FILTER).contains(&self.filter) {
            return bad("filter", &format!("1 (bilinear) to {MAX_FILTER} texels"), self.filter.to_string());
        }
        if !(self.depth_bias >= 0.0 && self.depth_bias.is_finite()) {
            return bad("depth_bias", "a finite number of at least 0", self.depth_bias.to_string());
        }
        Ok(())
    }
}

/// Builds [`DeepOpacityMaps`] (the factory named `"deep-opacity"`); its parameters default
/// to the options it was made with.
#[derive(Clone, Debug)]
pub struct DeepOpacityFactory {
    specs: Vec<ParamSpec>,
}

impl Default for DeepOpacityFactory {
    fn default() -> Self {
        DeepOpacityFactory::new(DeepOpacityOptions::default())
    }
}

impl DeepOpacityFactory {
    pub fn new(o: DeepOpacityOptions) -> DeepOpacityFactory {
        let specs = vec![
            ParamSpec::optional(
                "resolution",
                ParamValue::Count(u64::from(o.resolution)),
                "texels on a side of a light's maps: of its frustum fitted to the hair, or of each of six cube faces around a light among the hair",
            ),
            ParamSpec::optional(
                "layers",
                ParamValue::Count(u64::from(o.layers)),
                "depth layers of opacity per texel behind the first hair depth, 1 to 16",
            ),
            ParamSpec::optional(
                "layer_thickness",
                ParamValue::number_f32(o.layer_thickness),
                "the first layer's thickness as a fraction of the hair's depth extent from the light; each next layer is twice as thick",
            ),
            ParamSpec::optional(
                "absorption",
                ParamValue::number_f32(o.absorption),
                "optical depth of hair covering a texel once: a layer of strands covering a fraction c lets exp(-absorption c) through",
            ),
            ParamSpec::optional(
                "filter",
                ParamValue::number_f32(o.filter),
                "radius in texels of the tent filter over the maps at lookup, 1 (bilinear) to 16",
            ),
            ParamSpec::optional(
                "depth_bias",
                ParamValue::number_f32(o.depth_bias),
                "how far in front of a point, relative to the first hair depth, it is looked up (keeps strands from shadowing themselves)",
            ),
        ];
        DeepOpacityFactory { specs }
    }

    /// The options `params` (checked against this factory's specs) say, each in range.
    pub fn options(params: &StageParams) -> Result<DeepOpacityOptions> {
        let count = |key: &str, max: u32| -> Result<u32> {
            let n = params.count(key)?;
            u32::try_from(n)
                .ok()
                .filter(|&n| n <= max)
                .ok_or_else(|| EngineError::Param(format!("deep-opacity: `{key}` must be 1 to {max}, got {n}")))
        };
        let o = DeepOpacityOptions {
            resolution: count("resolution", MAX_RESOLUTION)?,
            layers: count("layers", MAX_LAYERS)?,
            layer_thickness: params.number("layer_thickness")? as f32,
            absorption: params.number("absorption")? as f32,
            filter: params.number("filter")? as f32,
            depth_bias: params.number("depth_bias")? as f32,
        };
        o.check()?;
        Ok(o)
    }
}

impl ShadowProviderFactory for DeepOpacityFactory {
    fn name(&self) -> &str {
        "deep-opacity"
    }
    fn summary(&self) -> &str {
        "deep opacity maps (Yuksel & Keyser 2008): per light hair opacity in depth layers over a frustum fitted to the hair (six cube faces for a light among it), filtered, a fractional transmittance per point"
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
        let options = DeepOpacityFactory::options(params)?;
        // Per light six faces of a first-depth map and `layers` coverage maps, all 4-byte
        // texels (each face is drawn in place, band by band, with no per-thread copies):
        // checked against the memory budget before anything is allocated.
        if !occluders.is_empty() {
            let per_face = (options.resolution as f64).powi(2) * 4.0 * (1.0 + options.layers as f64);
            let bytes = lights.len() as f64 * grsh_engine::cube_faces::FACE_COUNT as f64 * per_face;
            grsh_engine::budget::check(
                &format!(
                    "the deep opacity maps ({} lights, {}² texels a face, {} layers)",
                    lights.len(),
                    options.resolution,
                    options.layers
                ),
                bytes,
                "lower `resolution` or `layers`, or use fewer lights",
            )?;
        }
        Ok(Arc::new(DeepOpacityMaps::build(lights, occluders, options)?))
    }
}
