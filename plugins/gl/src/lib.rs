//! `grsh-gl`: headless OpenGL through EGL, the only GL or EGL code in the tree.
//!
//! It owns:
//! - [`GlContext`]: a GL 4.5 core context on an EGL *device* (no window, no display
//!   server): GPUs first, Mesa's llvmpipe otherwise. Where EGL is missing or no device
//!   works, [`GlContext::headless`] returns [`EngineError::Backend`](grsh_engine::EngineError::Backend) (`backend: "opengl"`)
//!   saying what to install. A context lives on the thread that made it (not `Send`).
//! - [`Framebuffer`]: an offscreen RGBA8 + 32-bit float depth target with readback into
//!   an engine [`Image`](grsh_engine::Image) (row 0 the top; depth converted back to the distance along the
//!   primary ray's unit direction, `INFINITY` where nothing was drawn).
//! - [`HairPass`]: the seed's pixel-blending hair pass: lit strands cut into segments,
//!   sorted back to front on the CPU and drawn as `GL_LINES` with depth test on, depth
//!   writes off and `SRC_ALPHA, ONE_MINUS_SRC_ALPHA` blending, over an optional
//!   background image whose colour *and depth* are loaded first, so hair behind opaque
//!   geometry is hidden. `blend = false` is the seed's `NO_PIXEL_BLEND`: opaque lines.
//!   Strands that come with radii (every composited frame's) are drawn instead with
//!   their projected width and box-filtered coverage, as wide `GL_LINES` (or, for strands
//!   wider than a few pixels, as ribbons expanded in the vertex shader), and
//!   when they come with GPU shading inputs they are first shaded per point by the
//!   [`FibreShader`]'s compute shader (`fibre.glsl`).
//! - [`PreviewRenderer`] (renderer `"gl-preview"`) and [`GlPlugin`] (plugin `"gl"`), which
//!   registers it. On a software device the preview's hair lines are stepped on the CPU
//!   (`strand_raster`) and merged into the image as it is read back
//!   ([`Framebuffer::read_image_over`]); its parameter `strand_lines` chooses.
//!
//! Architecture invariant: it depends on `grsh-engine` alone among workspace crates (plus
//! `glutin` with only its EGL feature, `gl` and `rayon`). It must not import the ray
//! tracer, the hair plugin, Embree, Lua or any windowing crate; what it needs of them it
//! gets through engine types (the ray tracer's sky formula is copied, see
//! [`preview::background`]).
//!
//! # Parameters
//! - [`HairPass::blend`] (default `true`), [`HairPass::near`] (the near plane,
//!   default [`projection::DEFAULT_NEAR`]) and [`HairPass::supersample`] (default 1; the
//!   compositor sets it to the side of the largest square grid within the frame's
//!   `samples`, at most 4): the strands are drawn that many times finer on each side, as
//!   ribbons with mitred joints, over the background (its colour per pixel, its depth
//!   interpolated across smooth surfaces) and each block averaged, so that strands side
//!   by side in a pixel cover it once rather than blending as if they overlapped.
//! - The preview renderer's `strand_lines` (`"auto"`, `"gl"` or `"cpu"`): who draws its
//!   hair lines. It takes the job's camera, size, ambient light and lights; one sample
//!   per pixel, no shadows.
//!
//! # Depth
//! Every pass uses [`projection::Projection`]: the engine camera's x/y projection with a
//! reversed, infinite-far depth in `[0, 1]` (`glClipControl`) and `GL_GREATER`, so a
//! float depth buffer keeps relative precision at every distance and the cleared depth
//! `0` is the engine's `INFINITY`.
//!
//! # Measured (llvmpipe, 2 cores shared with other builds; `examples/hair_pass_speed.rs`)
//! The project's hair frame, 50,000 strands × 16 segments (800k segments) at 512²:
//! sort 20–40 ms, upload 7–10 ms, draw 340–720 ms (best 330 ms), readback 2–3 ms, whole
//! frame 0.38–0.98 s (target ≤ 1.5 s), 1.1–2.3 Msegments/s; llvmpipe spends ~0.75 s of CPU
//! a frame. One strip per strand drew in 240–550 ms with ~0.5 s of CPU: about 1.4× cheaper,
//! but it orders whole strands, and strands cross in depth, so the pass draws indexed
//! `GL_LINES` in per-segment order (the seed's order); the strips were removed, since
//! nothing but the benchmark drew them. Gathering the sorted segments into a non-indexed vertex list
//! was slower (45 ms more upload, no faster drawing), and RGBA8 vertex colours saved
//! nothing. A context takes 30–50 ms to create for the first time in a process (loading
//! the driver) and 2–9 ms after that; the preview and the compositor share one per thread
//! ([`thread_context`]), and the preview keeps its uploads between frames.

mod bands;
mod context;
pub mod fibre;
pub mod hair;
pub mod preview;
pub mod projection;
mod strand_raster;
mod wide_lines;

pub use context::{thread_context, Framebuffer, GlContext, BACKEND, INSTALL_HINT};
pub use fibre::FibreShader;
pub use hair::{HairInput, HairOutput, HairPass, HairStrands, HairTimings};
pub use preview::{PreviewRenderer, StrandLines};

use grsh_engine::{CompositeJob, CompositeOutput, Plugin, Registry, Result, StrandCompositor};

thread_local! {
    /// The hair pass of this thread's context, kept between frames (see
    /// [`GlCompositor::composite`]).
    static HAIR_PASS: std::cell::RefCell<Option<HairPass<'static>>> = const { std::cell::RefCell::new(None) };
}

/// Registers [`PreviewRenderer`] (`"gl-preview"`), [`GlCompositor`] (`"gl-hair"`) and the
/// strand shader it runs on the GPU, [`FibreShader`] (`"fibre"`).
#[derive(Debug, Default)]
pub struct GlPlugin;

impl Plugin for GlPlugin {
    fn name(&self) -> &'static str {
        "gl"
    }
    fn build(&self, registry: &mut Registry) -> Result<()> {
        registry.register_renderer(PreviewRenderer::default())?;
        registry.register_strand_shader(FibreShader)?;
        registry.register_strand_compositor(GlCompositor::default())
    }
}

/// The hair pass as an engine [`StrandCompositor`]: on the calling thread's shared
/// headless context ([`context::thread_context`]; a GL context lives on one thread, and a
/// call may come from any), the background loaded into the framebuffer, sorted segments
/// blended over it, the result read back.
///
/// Its parameter `strand_lines` says who draws strands that fit wide lines: `"gl"`,
/// `"cpu"` ([`wide_lines`]: set up in parallel and blended band by band) or `"auto"`
/// (the CPU where the device is llvmpipe, whose per-line set-up on one thread made the
/// face demo's 325,000 lines cost 415–515 ms; the GL on a GPU).
#[derive(Debug, Clone)]
pub struct GlCompositor {
    specs: Vec<grsh_engine::ParamSpec>,
}

impl Default for GlCompositor {
    fn default() -> Self {
        GlCompositor {
            specs: vec![grsh_engine::ParamSpec::optional(
                "strand_lines",
                grsh_engine::ParamValue::Text("auto".into()),
                "who draws the hair's lines: \"gl\" (GL_LINES), \"cpu\" (set up and blended on the CPU's cores, band by band) or \"auto\" (the CPU where the GL device is the llvmpipe software rasteriser, which sets up each line on one thread; the GL on a GPU)",
            )],
        }
    }
}

impl StrandCompositor for GlCompositor {
    fn name(&self) -> &str {
        "gl-hair"
    }
    fn summary(&self) -> &str {
        "the seed's pixel blending on OpenGL: segments sorted back to front, anti-aliased and as wide as the strands, alpha-blended over the image, hidden by nearer surfaces; runs the fibre shader on the GPU"
    }

    fn gpu_models(&self) -> &[&str] {
        &[fibre::FIBRE_MODEL]
    }

    fn occlusion_reach(&self) -> Option<f32> {
        Some(hair::REACH)
    }

    fn params(&self) -> &[grsh_engine::ParamSpec] {
        &self.specs
    }

    fn composite(&self, job: &CompositeJob<'_>) -> Result<CompositeOutput> {
        let strand_lines = preview::StrandLines::from_param(job.params)?;
        let started = std::time::Instant::now();
        let ctx = context::thread_context()?;
        // The pass, its programs and its framebuffer are kept on the thread from one
        // frame to the next, as the preview keeps its state: made afresh, each frame
        // compiled its seven programs again, and llvmpipe compiles a program's machine
        // code when it is first used.
        HAIR_PASS.with(|cell| {
            let mut slot = cell.borrow_mut();
            if slot.is_none() {
                *slot = Some(HairPass::new(ctx)?);
            }
            let context_seconds = started.elapsed().as_secs_f64();
            let pass = slot.as_mut().expect("made above");
            pass.blend = job.blend;
            pass.strand_lines = strand_lines;
            // The largest square grid within the frame's samples, as the ray tracer's.
            pass.supersample = (f64::from(job.samples.max(1)).sqrt().floor() as u32).max(1);
            let out = pass.render(&HairInput {
                camera: job.camera,
                width: job.background.width,
                height: job.background.height,
                strands: job.strands,
                background: Some(job.background),
            })?;
            let t = out.timings;
            Ok(CompositeOutput {
                image: out.image,
                timings: vec![
                    ("gl context", context_seconds),
                    ("sort", t.sort_seconds),
                    ("upload", t.upload_seconds),
                    ("gpu shading", t.shade_seconds),
                    ("draw", t.draw_seconds),
                    ("readback", t.readback_seconds),
                ],
                segments: t.segments,
            })
        })
    }
}
