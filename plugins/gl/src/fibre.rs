//! The `fibre` strand shader: a real-time fit of the physically based hair BSDF with a
//! dual-scattering term. In composited frames the GL compositor runs it per strand point
//! on the GPU (`fibre.glsl`, a compute shader before the ribbon pass); the pipeline then
//! hands it positions, radii, absorption and each light's visibility instead of calling
//! [`StrandShader::shade`] per joint. `shade` is the same model on the CPU
//! ([`grsh_engine::fibre`]), for the ray tracer's curve hits and for frames the GPU path
//! does not take (more than [`grsh_engine::MAX_GPU_LIGHTS`] lights).

use grsh_engine::fibre::{ambient_radiance, radiance, FibreParams, MIN_TRANSMITTANCE};
use grsh_engine::glam::Vec3;
use grsh_engine::{LightSample, PixelMeaning, StrandPoint, StrandShader};

/// The GLSL of the per-point shading pass.
pub(crate) const FIBRE_CS: &str = include_str!("fibre.glsl");

/// How the compute pass hands the draw its colour in each quarter of the fibre's width:
/// one `uint` a quarter, each channel's ratio to the averaged colour in 10 bits, 1/256
/// apart (ratios lie in [0, 4], the quarters averaging to the colour; 1 is exact). Three
/// floats a quarter made the wide lines carry twelve flat values a segment: packed, the
/// face demo's draw on llvmpipe takes about a fifth less time, and its shading pass
/// writes a third of the bytes.
pub(crate) const QUARTER_PACKING: &str = r#"uint pack_quarter(vec3 ratio) {
    uvec3 q = uvec3(round(clamp(ratio, vec3(0.0), vec3(1023.0 / 256.0)) * 256.0));
    return q.r | (q.g << 10) | (q.b << 20);
}
vec3 unpack_quarter(uint q) {
    return vec3(uvec3(q, q >> 10, q >> 20) & uvec3(1023u)) * (1.0 / 256.0);
}"#;

/// The model's name, as shader and compositor agree on it.
pub const FIBRE_MODEL: &str = "fibre";

/// The `fibre` strand shader.
#[derive(Debug, Default, Clone, Copy)]
pub struct FibreShader;

impl StrandShader for FibreShader {
    fn name(&self) -> &str {
        "fibre"
    }
    fn summary(&self) -> &str {
        "a real-time fit of the physically based hair BSDF (shifted R, coloured TT and TRT, melanin from gr.hair_material) with dual scattering; run on the GPU by gl-hair, radiance (sRGB files)"
    }
    fn gpu_model(&self) -> Option<&str> {
        Some(FIBRE_MODEL)
    }
    fn min_transmittance(&self) -> f32 {
        MIN_TRANSMITTANCE
    }
    fn pixel_meaning(&self) -> PixelMeaning {
        PixelMeaning::Radiance
    }
    fn shade(&self, p: &StrandPoint, ambient: Vec3, lights: &mut dyn Iterator<Item = LightSample>) -> Vec3 {
        let params = FibreParams::new(p.material.and_then(|m| m.hair).as_ref(), p.colour);
        let mut c = ambient_radiance(&params, ambient);
        for l in lights {
            // The light before the hair's shadow: the model applies the transmittance itself.
            let e = l.colour / l.transmittance.max(MIN_TRANSMITTANCE);
            c += radiance(&params, p.tangent, p.to_eye, l.direction, e, l.transmittance);
        }
        c
    }
}
