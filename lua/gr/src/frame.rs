//! Frames: a scene snapshot with a camera and lights, rendered later — now on this thread
//! (`frame:render(w, h)`), or by a window on its render thread (`win:show(frame)`).
//!
//! A [`Frame`] holds only engine values (the flattened scene with its `Arc`ed primitives,
//! lights, the registry), no Lua, so it is `Send`: Lua cannot leave its thread, but a frame
//! can. Every render in the tree — `gr.render`, `gr.preview`, `frame:render` and a window's
//! frames — goes through [`render_flat`].

use std::path::Path;
use std::sync::Arc;

use grsh_engine::glam::Vec3;
use grsh_engine::pipeline::{render_frame, FrameRequest};
use grsh_engine::{
    Camera, EngineError, FlatScene, FramePlan, FrameSettings, Image, ParamValue, PointLight, Progress, Registry, Result,
};
use mlua::{UserData, UserDataMethods};

use crate::session::SessionOptions;

pub use grsh_engine::Rendered;

/// What a frame draws, from cheapest to dearest; each names the preset it starts from
/// (a frame's options and the command line may choose other stages).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameMode {
    /// The seed's interaction frames: surfaces rasterised, hair as unlit lines at the
    /// frame's reduced density (preset `preview`).
    Preview,
    /// The seed's Hair Lighting: surfaces rasterised, every strand lit and shadowed,
    /// blended over them (preset `hair-lighting`).
    HairLighting,
    /// The seed's Ray Trace: what `gr.render` draws (preset `hybrid` unless the command
    /// line's `--renderer` or the options' `renderer` says otherwise).
    RayTrace,
}

impl FrameMode {
    pub fn parse(s: &str) -> Option<FrameMode> {
        match s {
            "preview" => Some(FrameMode::Preview),
            "hair" | "hair_lighting" => Some(FrameMode::HairLighting),
            "raytrace" | "ray_trace" => Some(FrameMode::RayTrace),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            FrameMode::Preview => "preview",
            FrameMode::HairLighting => "hair",
            FrameMode::RayTrace => "raytrace",
        }
    }

    /// Words for a status line.
    pub fn label(self) -> &'static str {
        match self {
            FrameMode::Preview => "preview",
            FrameMode::HairLighting => "hair lighting",
            FrameMode::RayTrace => "ray tracing",
        }
    }

    /// The preset a frame of this mode starts from.
    pub fn preset(self) -> &'static str {
        match self {
            FrameMode::Preview => "preview",
            FrameMode::HairLighting => "hair-lighting",
            FrameMode::RayTrace => "hybrid",
        }
    }
}

/// Plans a frame of `mode`: its preset, then the script's `options`, then the command
/// line's settings. The command line's choices apply in full to ray-traced frames; a
/// preview keeps its preset and takes only the command-line keys its stages declare, so
/// `--renderer path --set max_depth=8` does not turn the window's interaction frames into
/// path-traced ones. (`grsh bench frame` asks it what `gr.render` will use, for its title.)
pub fn plan(
    registry: &Registry,
    mode: FrameMode,
    options: &FrameSettings,
    session: &SessionOptions,
) -> Result<FramePlan> {
    let base = FrameSettings::new().with("renderer", ParamValue::Text(mode.preset().into())).overlaid(options);
    let (strict, lenient) = if mode == FrameMode::RayTrace {
        (base.overlaid(&session.settings), session.soft_settings.clone())
    } else {
        (base, session.settings.overlaid(&session.soft_settings))
    };
    let plan = FramePlan::resolve(registry, &strict)?;
    // The lenient settings: whatever this frame's stages declare, and nothing else.
    let mut extra = FrameSettings::new();
    for (k, v) in &lenient.entries {
        if plan.accepts(k) {
            extra.set(k, v.clone());
        }
    }
    if extra.entries.is_empty() {
        return Ok(plan);
    }
    FramePlan::resolve(registry, &strict.overlaid(&extra))
}

/// Everything a render needs but its size.
pub struct View<'a> {
    pub camera: Camera,
    pub ambient: Vec3,
    pub lights: &'a [PointLight],
}

/// Renders `flat` at `width` × `height` the way `plan` says.
pub(crate) fn render_flat(
    plan: &FramePlan,
    flat: &FlatScene,
    view: &View<'_>,
    width: u32,
    height: u32,
    progress: &dyn Progress,
) -> Result<Rendered> {
    render_flat_window(plan, flat, view, width, height, None, progress)
}

/// Renders the pixels `window` of `flat` at `width` × `height` (a tile), or all of them.
pub(crate) fn render_flat_window(
    plan: &FramePlan,
    flat: &FlatScene,
    view: &View<'_>,
    width: u32,
    height: u32,
    window: Option<grsh_engine::PixelRect>,
    progress: &dyn Progress,
) -> Result<Rendered> {
    let req = FrameRequest {
        scene: flat,
        camera: view.camera,
        width,
        height,
        ambient: view.ambient,
        lights: view.lights,
        window,
    };
    render_frame(plan, &req, progress)
}

/// A scene snapshot to render at any size, on any thread.
pub struct Frame {
    pub(crate) plan: FramePlan,
    pub(crate) flat: FlatScene,
    pub(crate) camera: Camera,
    pub(crate) ambient: Vec3,
    pub(crate) lights: Vec<PointLight>,
    pub(crate) quiet: bool,
    pub mode: FrameMode,
}

impl Frame {
    /// Renders the frame at `width` × `height` pixels.
    pub fn render(&self, width: u32, height: u32, progress: &dyn Progress) -> Result<Rendered> {
        if width == 0 || height == 0 {
            return Err(EngineError::InvalidScene(format!("cannot render a {width}x{height} frame")));
        }
        let view = View { camera: self.camera, ambient: self.ambient, lights: &self.lights };
        render_flat(&self.plan, &self.flat, &view, width, height, progress)
    }

    /// The stages this frame renders with.
    pub fn plan(&self) -> &FramePlan {
        &self.plan
    }

    /// The fraction of strands it draws.
    pub fn hair_density(&self) -> f32 {
        self.plan.options.hair_density
    }
}

/// A frame as Lua holds it (`gr.frame(...)`); windows take the `Arc` to their render thread.
#[derive(Clone)]
pub struct LuaFrame(pub Arc<Frame>);

impl UserData for LuaFrame {
    fn add_methods<M: UserDataMethods<Self>>(m: &mut M) {
        m.add_method("render", |lua, this, (w, h): (u32, u32)| {
            let quiet = this.0.quiet;
            let progress = crate::progress::TerminalProgress::new(quiet, this.0.mode.label());
            let out =
                this.0.render(w, h, &progress).map_err(|e| crate::args::located(lua, format!("frame:render: {e}")))?;
            Ok(LuaImage(Arc::new(out.image), out.output))
        });
        m.add_method("mode", |_, this, ()| Ok(this.0.mode.name()));
        m.add_method("density", |_, this, ()| Ok(this.0.hair_density()));
        m.add_method("renderer", |_, this, ()| Ok(this.0.plan.describe()));
    }
}

/// An engine image held by Lua: what `frame:render` returns and windows show, with how
/// its frame asked to be written (a path-traced frame's PNG is sRGB; see `Transfer`), so
/// `image:save` and the window's display follow the same rule as `gr.render`.
#[derive(Clone)]
pub struct LuaImage(pub Arc<Image>, pub grsh_engine::OutputSettings);

impl UserData for LuaImage {
    fn add_methods<M: UserDataMethods<Self>>(m: &mut M) {
        m.add_method("width", |_, this, ()| Ok(this.0.width));
        m.add_method("height", |_, this, ()| Ok(this.0.height));
        m.add_method("save", |lua, this, path: String| {
            let options = crate::gr::frame_write_options(lua, &this.1);
            this.0.write(Path::new(&path), &options).map_err(|e| crate::args::located(lua, format!("image:save: {e}")))
        });
        // Linear RGB of one pixel (x right, y down from the top-left corner).
        m.add_method("pixel", |lua, this, (x, y): (u32, u32)| {
            if x >= this.0.width || y >= this.0.height {
                return Err(crate::args::located(
                    lua,
                    format!("image:pixel: ({x}, {y}) is outside the {}x{} image", this.0.width, this.0.height),
                ));
            }
            let c = this.0.colour[this.0.index(x, y)];
            Ok((c.x, c.y, c.z))
        });
    }
}
