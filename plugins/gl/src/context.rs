//! The headless EGL context, offscreen framebuffers and the small GL helpers the passes share.

use std::ffi::{CStr, CString};
use std::marker::PhantomData;
use std::sync::Once;
use std::time::Instant;

use glutin::api::egl::context::PossiblyCurrentContext;
use glutin::api::egl::device::Device;
use glutin::api::egl::display::Display;
use glutin::config::{ConfigSurfaceTypes, ConfigTemplateBuilder};
use glutin::context::{ContextApi, ContextAttributesBuilder, GlProfile, Version};
use glutin::prelude::*;
use grsh_engine::{Camera, EngineError, Image, Result};

use crate::projection::Projection;

/// The backend name in every error this crate returns.
pub const BACKEND: &str = "opengl";

/// What to install when no EGL device works.
pub const INSTALL_HINT: &str = "install libegl1 and libgl1-mesa-dri (Mesa) or a GPU driver with EGL";

pub(crate) fn backend_error(message: impl Into<String>) -> EngineError {
    EngineError::Backend { backend: BACKEND, message: message.into() }
}

/// The error for "no EGL, or no EGL device gives a GL 4.5 core context", with `detail`
/// saying what was tried.
pub(crate) fn no_device_error(detail: &str) -> EngineError {
    backend_error(format!(
        "no headless OpenGL 4.5 core context could be created through EGL ({detail}); {INSTALL_HINT}"
    ))
}

/// The GL entry points are process-wide statics in the `gl` crate; they are loaded once,
/// from the first display (EGL's `eglGetProcAddress` returns dispatch stubs that follow
/// whichever context is current, so one load serves every context of the process).
static LOAD_GL: Once = Once::new();

/// A headless OpenGL 4.5 core context on an EGL device, made current without a surface.
///
/// A context lives on the thread that made it: it is neither `Send` nor `Sync`, and every
/// GL object made through it ([`Framebuffer`], the passes) borrows it. Several contexts
/// may exist on one thread; each method makes its own context current first.
pub struct GlContext {
    context: PossiblyCurrentContext,
    _display: Display,
    renderer: String,
    version: String,
    vendor: String,
    device_name: Option<String>,
    software: bool,
    max_renderbuffer_size: u32,
    max_texture_size: u32,
    max_viewport: [u32; 2],
    creation_seconds: f64,
    _not_send: PhantomData<*const ()>,
}

impl std::fmt::Debug for GlContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GlContext").field("renderer", &self.renderer).field("version", &self.version).finish()
    }
}

impl Drop for GlContext {
    fn drop(&mut self) {
        // Release it from this thread, so that EGL can free it now rather than when the
        // thread next makes another context current (or exits).
        if self.context.is_current() {
            let _ = self.context.make_not_current_in_place();
        }
    }
}

thread_local! {
    static THREAD_CONTEXT: std::cell::OnceCell<&'static GlContext> = const { std::cell::OnceCell::new() };
}

/// This thread's shared headless context, made on first use and kept until the process
/// ends (it is leaked on purpose: GL objects borrow their context, and a context that
/// lives as long as the thread lets the preview keep programs and uploaded geometry from
/// one frame to the next — an interactive window renders on one long-lived thread, and
/// a context costs 2–50 ms to make). At most one per thread that ever renders; a failure
/// is not cached, so a later call tries again.
pub fn thread_context() -> Result<&'static GlContext> {
    THREAD_CONTEXT.with(|cell| {
        if let Some(ctx) = cell.get() {
            return Ok(*ctx);
        }
        let ctx: &'static GlContext = Box::leak(Box::new(GlContext::headless()?));
        let _ = cell.set(ctx);
        Ok(ctx)
    })
}

/// Hardware devices first, Mesa's software device (llvmpipe) last; order otherwise kept.
fn device_rank(d: &Device) -> u8 {
    u8::from(d.extensions().contains("EGL_MESA_device_software"))
}

impl GlContext {
    /// Creates a context on the first EGL device that gives a GL 4.5 core context (GPUs
    /// before the software device). Prints nothing; failures are returned as
    /// [`EngineError::Backend`] naming what to install.
    pub fn headless() -> Result<GlContext> {
        let start = Instant::now();
        let devices = Device::query_devices().map_err(|e| no_device_error(&format!("cannot list EGL devices: {e}")))?;
        let mut devices: Vec<Device> = devices.collect();
        if devices.is_empty() {
            return Err(no_device_error("EGL lists no devices"));
        }
        devices.sort_by_key(device_rank);
        let mut failures = Vec::new();
        for device in &devices {
            match Self::on_device(device) {
                Ok(mut ctx) => {
                    ctx.creation_seconds = start.elapsed().as_secs_f64();
                    return Ok(ctx);
                }
                Err(e) => failures.push(format!("{}: {e}", device.name().unwrap_or("unnamed device"))),
            }
        }
        Err(no_device_error(&failures.join("; ")))
    }

    fn on_device(device: &Device) -> std::result::Result<GlContext, String> {
        // SAFETY: no native display handle is passed, so there is nothing to keep valid.
        let display = unsafe { Display::with_device(device, None) }.map_err(|e| format!("display: {e}"))?;
        // The default template asks for a window surface; a surfaceless context needs none.
        let template = ConfigTemplateBuilder::new().with_surface_type(ConfigSurfaceTypes::empty()).build();
        // SAFETY: the template names no native window.
        let config = unsafe { display.find_configs(template) }
            .map_err(|e| format!("configs: {e}"))?
            .next()
            .ok_or_else(|| "no EGL config without a surface".to_string())?;
        // 4.5 core: Mesa 22 refuses 4.6.
        let attributes = ContextAttributesBuilder::new()
            .with_context_api(ContextApi::OpenGl(Some(Version::new(4, 5))))
            .with_profile(GlProfile::Core)
            .build(None);
        // SAFETY: the config came from this display, and no window handle is involved.
        let context = unsafe { display.create_context(&config, &attributes) }.map_err(|e| format!("context: {e}"))?;
        let context = context.make_current_surfaceless().map_err(|e| format!("make current: {e}"))?;
        LOAD_GL.call_once(|| {
            gl::load_with(|name| {
                let name = CString::new(name).expect("GL names have no NUL");
                display.get_proc_address(&name)
            })
        });
        if !gl::GetString::is_loaded() || !gl::ClipControl::is_loaded() {
            return Err("GL entry points are missing (glClipControl needs GL 4.5)".into());
        }
        let string = |name| {
            // SAFETY: the context is current; glGetString returns a static NUL-terminated string or null.
            unsafe {
                let p = gl::GetString(name);
                if p.is_null() {
                    String::new()
                } else {
                    CStr::from_ptr(p.cast()).to_string_lossy().into_owned()
                }
            }
        };
        let get = |name| {
            let mut v = [0i32; 2];
            // SAFETY: the context is current and `v` has room for the two values the largest query returns.
            unsafe { gl::GetIntegerv(name, v.as_mut_ptr()) };
            [v[0].max(0) as u32, v[1].max(0) as u32]
        };
        let ctx = GlContext {
            renderer: string(gl::RENDERER),
            version: string(gl::VERSION),
            vendor: string(gl::VENDOR),
            device_name: device.name().map(str::to_string),
            software: device_rank(device) == 1,
            max_renderbuffer_size: get(gl::MAX_RENDERBUFFER_SIZE)[0],
            max_texture_size: get(gl::MAX_TEXTURE_SIZE)[0],
            max_viewport: get(gl::MAX_VIEWPORT_DIMS),
            context,
            _display: display,
            creation_seconds: 0.0,
            _not_send: PhantomData,
        };
        let (major, minor) = ctx.gl_version();
        if (major, minor) < (4, 5) {
            return Err(format!("the context is OpenGL {major}.{minor}, not 4.5 ({})", ctx.version));
        }
        Ok(ctx)
    }

    /// `GL_RENDERER`, e.g. `llvmpipe (LLVM 15.0.6, 256 bits)`.
    pub fn renderer(&self) -> &str {
        &self.renderer
    }

    /// `GL_VERSION`, e.g. `4.5 (Core Profile) Mesa 22.3.6`.
    pub fn version(&self) -> &str {
        &self.version
    }

    /// `GL_VENDOR`.
    pub fn vendor(&self) -> &str {
        &self.vendor
    }

    /// The EGL device's name, where the driver gives one.
    pub fn device_name(&self) -> Option<&str> {
        self.device_name.as_deref()
    }

    /// Whether the EGL device is Mesa's software device (llvmpipe) rather than a GPU.
    pub fn is_software(&self) -> bool {
        self.software
    }

    /// `GL_MAX_RENDERBUFFER_SIZE`.
    pub fn max_renderbuffer_size(&self) -> u32 {
        self.max_renderbuffer_size
    }

    /// Seconds [`GlContext::headless`] took (device query, display, context, GL loading).
    pub fn creation_seconds(&self) -> f64 {
        self.creation_seconds
    }

    /// The (major, minor) GL version parsed from [`GlContext::version`].
    pub fn gl_version(&self) -> (u32, u32) {
        let mut parts = self.version.split(|c: char| !c.is_ascii_digit()).filter(|s| !s.is_empty());
        let major = parts.next().and_then(|s| s.parse().ok()).unwrap_or(0);
        let minor = parts.next().and_then(|s| s.parse().ok()).unwrap_or(0);
        (major, minor)
    }

    /// Makes this context current on the calling thread (a no-op when it already is).
    pub(crate) fn make_current(&self) -> Result<()> {
        if !self.context.is_current() {
            self.context
                .make_current_surfaceless()
                .map_err(|e| backend_error(format!("cannot make the context current: {e}")))?;
        }
        Ok(())
    }

    /// Checks that a `width` × `height` framebuffer fits this context's limits.
    pub fn check_size(&self, width: u32, height: u32) -> Result<()> {
        let limit =
            self.max_renderbuffer_size.min(self.max_texture_size).min(self.max_viewport[0]).min(self.max_viewport[1]);
        if width == 0 || height == 0 {
            return Err(backend_error(format!("a framebuffer of {width} x {height} pixels is empty")));
        }
        if width > limit || height > limit {
            return Err(backend_error(format!(
                "a framebuffer of {width} x {height} pixels is larger than this OpenGL allows \
                 ({limit} pixels a side: GL_MAX_RENDERBUFFER_SIZE {}, GL_MAX_TEXTURE_SIZE {}, GL_MAX_VIEWPORT_DIMS {} x {})",
                self.max_renderbuffer_size, self.max_texture_size, self.max_viewport[0], self.max_viewport[1]
            )));
        }
        Ok(())
    }

    /// Returns the first pending GL error as a backend error naming `what`.
    pub(crate) fn check_error(&self, what: &str) -> Result<()> {
        // SAFETY: the context is current (callers made it so).
        let err = unsafe { gl::GetError() };
        if err == gl::NO_ERROR {
            return Ok(());
        }
        // Drain the rest so that the next check starts clean.
        // SAFETY: as above.
        while unsafe { gl::GetError() } != gl::NO_ERROR {}
        let name = match err {
            gl::INVALID_ENUM => "GL_INVALID_ENUM",
            gl::INVALID_VALUE => "GL_INVALID_VALUE",
            gl::INVALID_OPERATION => "GL_INVALID_OPERATION",
            gl::INVALID_FRAMEBUFFER_OPERATION => "GL_INVALID_FRAMEBUFFER_OPERATION",
            gl::OUT_OF_MEMORY => "GL_OUT_OF_MEMORY (the image is too large for this device's memory)",
            _ => "an unknown GL error",
        };
        Err(backend_error(format!("{what} failed: {name} (0x{err:04x})")))
    }

    /// Blocks until the GL has finished everything submitted.
    pub fn finish(&self) -> Result<()> {
        self.make_current()?;
        // SAFETY: the context is current.
        unsafe { gl::Finish() };
        Ok(())
    }
}

/// An offscreen framebuffer: RGBA8 or half-float colour (see [`Framebuffer::float`]) and
/// 32-bit float depth renderbuffers.
///
/// Depth uses the reversed, infinite-far projection of [`Projection`]: window depth `1` at
/// the near plane, `0` at infinity, so the cleared value `0` is the engine's `INFINITY`.
pub struct Framebuffer<'c> {
    ctx: &'c GlContext,
    fbo: u32,
    colour: u32,
    depth: u32,
    width: u32,
    height: u32,
    float: bool,
    /// What [`Framebuffer::read_image`] reads into, kept from one frame to the next: fresh
    /// buffers of a frame's size cost a page fault per 4 KiB on every frame.
    readback: std::cell::RefCell<Readback>,
}

impl std::fmt::Debug for Framebuffer<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Framebuffer").field("width", &self.width).field("height", &self.height).finish()
    }
}

impl<'c> Framebuffer<'c> {
    /// A `width` × `height` framebuffer, or a clear error when the size is past the
    /// context's limits or the device's memory.
    pub fn new(ctx: &'c GlContext, width: u32, height: u32) -> Result<Framebuffer<'c>> {
        Framebuffer::with_encoding(ctx, width, height, false)
    }

    /// As [`Framebuffer::new`], with linear half-float colour (`RGBA16F`) when `float`, for
    /// radiance: dark radiance keeps its levels (linear bytes round everything under 1/510
    /// to black, most of a dimly lit lock of hair), and blending stays linear without the
    /// per-fragment sRGB decode and encode that an `SRGB8_ALPHA8` buffer costs llvmpipe
    /// (measured on the face demo's hair: 10–15 % of the draw's CPU time).
    pub fn with_encoding(ctx: &'c GlContext, width: u32, height: u32, float: bool) -> Result<Framebuffer<'c>> {
        ctx.check_size(width, height)?;
        ctx.make_current()?;
        ctx.check_error("earlier GL work")?;
        let mut fb =
            Framebuffer { ctx, fbo: 0, colour: 0, depth: 0, width, height, float, readback: Default::default() };
        // SAFETY: the context is current; every name written here is owned by `fb`, whose
        // Drop deletes them (deleting name 0 is ignored).
        unsafe {
            gl::GenFramebuffers(1, &mut fb.fbo);
            gl::GenRenderbuffers(1, &mut fb.colour);
            gl::GenRenderbuffers(1, &mut fb.depth);
            gl::BindRenderbuffer(gl::RENDERBUFFER, fb.colour);
            let format = if float { gl::RGBA16F } else { gl::RGBA8 };
            gl::RenderbufferStorage(gl::RENDERBUFFER, format, width as i32, height as i32);
            gl::BindRenderbuffer(gl::RENDERBUFFER, fb.depth);
            gl::RenderbufferStorage(gl::RENDERBUFFER, gl::DEPTH_COMPONENT32F, width as i32, height as i32);
            gl::BindRenderbuffer(gl::RENDERBUFFER, 0);
        }
        ctx.check_error(&format!("allocating a {width} x {height} framebuffer"))?;
        // SAFETY: as above; the renderbuffers are complete.
        let status = unsafe {
            gl::BindFramebuffer(gl::FRAMEBUFFER, fb.fbo);
            gl::FramebufferRenderbuffer(gl::FRAMEBUFFER, gl::COLOR_ATTACHMENT0, gl::RENDERBUFFER, fb.colour);
            gl::FramebufferRenderbuffer(gl::FRAMEBUFFER, gl::DEPTH_ATTACHMENT, gl::RENDERBUFFER, fb.depth);
            gl::CheckFramebufferStatus(gl::FRAMEBUFFER)
        };
        if status != gl::FRAMEBUFFER_COMPLETE {
            return Err(backend_error(format!(
                "the {width} x {height} framebuffer is incomplete (status 0x{status:04x})"
            )));
        }
        fb.bind()?;
        Ok(fb)
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// Binds it for drawing and reading, with a viewport covering it.
    pub fn bind(&self) -> Result<()> {
        self.ctx.make_current()?;
        // SAFETY: the context is current and the framebuffer is alive.
        unsafe {
            gl::BindFramebuffer(gl::FRAMEBUFFER, self.fbo);
            gl::Viewport(0, 0, self.width as i32, self.height as i32);
            gl::Disable(gl::FRAMEBUFFER_SRGB);
        }
        Ok(())
    }

    /// Whether colour is stored as linear half floats (else linear bytes).
    pub fn float(&self) -> bool {
        self.float
    }

    /// Clears colour to `rgba` and depth to `0` (infinitely far, see [`Framebuffer`]).
    pub fn clear(&self, rgba: [f32; 4]) -> Result<()> {
        self.bind()?;
        // SAFETY: the context is current.
        unsafe {
            gl::ColorMask(gl::TRUE, gl::TRUE, gl::TRUE, gl::TRUE);
            gl::DepthMask(gl::TRUE);
            gl::ClearColor(rgba[0], rgba[1], rgba[2], rgba[3]);
            gl::ClearDepth(0.0);
            gl::Clear(gl::COLOR_BUFFER_BIT | gl::DEPTH_BUFFER_BIT);
        }
        self.ctx.check_error("clearing the framebuffer")
    }

    /// The colour attachment as RGBA8, row 0 the top (GL's rows are flipped).
    pub fn read_rgba8(&self) -> Result<Vec<[u8; 4]>> {
        let mut raw = Vec::new();
        self.read_raw_rgba8(&mut raw)?;
        Ok(flip_rows(raw, self.width as usize))
    }

    /// The colour attachment as RGBA8 in GL's row order (row 0 the bottom), into `raw`.
    fn read_raw_rgba8(&self, raw: &mut Vec<[u8; 4]>) -> Result<()> {
        self.read_raw(raw, [0; 4], gl::RGBA, gl::UNSIGNED_BYTE, "reading colour back")
    }

    /// The colour attachment as linear floats in GL's row order, into `raw`.
    fn read_raw_float(&self, raw: &mut Vec<[f32; 4]>) -> Result<()> {
        self.read_raw(raw, [0.0; 4], gl::RGBA, gl::FLOAT, "reading colour back")
    }

    /// One attachment (colour for `RGBA`, else depth) in GL's row order into `raw`, as
    /// `width × height` pixels of `T`, which must be the size of one pixel of `format` in
    /// components of `kind` (checked: a mismatch is an error, never a write past `raw`).
    fn read_raw<T: Copy>(&self, raw: &mut Vec<T>, zero: T, format: u32, kind: u32, what: &str) -> Result<()> {
        let components = if format == gl::RGBA { 4 } else { 1 };
        let bytes = if kind == gl::UNSIGNED_BYTE { 1 } else { 4 };
        if size_of::<T>() != components * bytes {
            return Err(backend_error(format!("{what}: a {}-byte pixel type for this format", size_of::<T>())));
        }
        self.bind()?;
        let (w, h) = (self.width as usize, self.height as usize);
        raw.resize(w * h, zero);
        // SAFETY: the context is current; `raw` holds w·h pixels of the format's size
        // (checked above), tightly packed (PACK_ALIGNMENT 4 suits pixels of 4 and 16 bytes).
        unsafe {
            gl::PixelStorei(gl::PACK_ALIGNMENT, 4);
            if format == gl::RGBA {
                gl::ReadBuffer(gl::COLOR_ATTACHMENT0);
            }
            gl::ReadPixels(0, 0, w as i32, h as i32, format, kind, raw.as_mut_ptr().cast());
        }
        self.ctx.check_error(what)
    }

    /// The depth attachment in window coordinates (`0` = infinitely far, `1` = the near
    /// plane), row 0 the top.
    pub fn read_window_depth(&self) -> Result<Vec<f32>> {
        let mut raw = Vec::new();
        self.read_raw_window_depth(&mut raw)?;
        Ok(flip_rows(raw, self.width as usize))
    }

    /// The depth attachment in window coordinates and GL's row order, into `raw`.
    fn read_raw_window_depth(&self, raw: &mut Vec<f32>) -> Result<()> {
        self.read_raw(raw, 0.0, gl::DEPTH_COMPONENT, gl::FLOAT, "reading depth back")
    }

    /// Colour and depth as an engine [`Image`]: colour linear as stored (`byte / 255`, or
    /// the half floats), depth converted back to the distance along each pixel's primary
    /// ray (unit direction) for `camera` and the `near` plane used to draw, `INFINITY`
    /// where the depth is still the cleared value.
    pub fn read_image(&self, camera: &Camera, near: f32) -> Result<Image> {
        self.read_image_over(camera, near, None)
    }

    /// As [`Framebuffer::read_image`], with opaque fragments drawn apart merged in as the
    /// depth test would have merged them: `over` holds, per pixel in GL's row order, a
    /// window depth's bits (high 32 bits) and an RGBA8 colour packed as GLSL's
    /// `packUnorm4x8` packs it (low), `0` where there is none, and a fragment replaces the
    /// framebuffer's pixel where it is nearer (`GL_GREATER`). The preview's strands drawn
    /// on the CPU come in this way, at no cost beyond this pass over the pixels.
    pub fn read_image_over(&self, camera: &Camera, near: f32, over: Option<&[u64]>) -> Result<Image> {
        use grsh_engine::glam::Vec3;
        use rayon::prelude::*;
        let mut readback = self.readback.borrow_mut();
        let Readback { bytes, floats, window } = &mut *readback;
        if self.float {
            self.read_raw_float(floats)?;
        } else {
            self.read_raw_rgba8(bytes)?;
        }
        self.read_raw_window_depth(window)?;
        let mut image = Image::try_new(self.width, self.height)?;
        let projection = Projection::new(camera, self.width, self.height, near);
        // Rows are flipped as they are converted (GL's row 0 is the bottom), one pass over
        // each buffer and no flipped copies.
        let w = self.width as usize;
        let (float, height) = (self.float, self.height as usize);
        let (bytes, floats): (&[[u8; 4]], &[[f32; 4]]) = (bytes, floats);
        if let Some(over) = over {
            if over.len() != w * height {
                return Err(backend_error(format!(
                    "{} fragments to merge into a {} x {} framebuffer",
                    over.len(),
                    self.width,
                    self.height
                )));
            }
        }
        image.colour.par_chunks_mut(w).zip(image.depth.par_chunks_mut(w)).enumerate().for_each(
            |(y, (colour, depth))| {
                let gl_row = (height - 1 - y) * w;
                if float {
                    for (c, p) in colour.iter_mut().zip(&floats[gl_row..gl_row + w]) {
                        *c = Vec3::new(p[0], p[1], p[2]);
                    }
                } else {
                    for (c, p) in colour.iter_mut().zip(&bytes[gl_row..gl_row + w]) {
                        *c = Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32) / 255.0;
                    }
                }
                let over = over.map(|o| &o[gl_row..gl_row + w]);
                for (x, (d, &win)) in depth.iter_mut().zip(&window[gl_row..gl_row + w]).enumerate() {
                    let mut win = win;
                    if let Some(&key) = over.map(|o| &o[x]) {
                        let near_depth = f32::from_bits((key >> 32) as u32);
                        if key != 0 && near_depth > win {
                            win = near_depth;
                            let byte = |shift: u32| ((key >> shift) & 0xff) as f32;
                            colour[x] = Vec3::new(byte(0), byte(8), byte(16)) / 255.0;
                        }
                    }
                    *d = projection.engine_depth(win, x as u32, y as u32);
                }
            },
        );
        Ok(image)
    }
}

/// The buffers [`Framebuffer::read_image`] reads into.
#[derive(Default)]
struct Readback {
    bytes: Vec<[u8; 4]>,
    floats: Vec<[f32; 4]>,
    window: Vec<f32>,
}

impl Drop for Framebuffer<'_> {
    fn drop(&mut self) {
        if self.ctx.make_current().is_ok() {
            // SAFETY: the context is current; the names belong to this framebuffer.
            unsafe {
                gl::BindFramebuffer(gl::FRAMEBUFFER, 0);
                gl::DeleteFramebuffers(1, &self.fbo);
                gl::DeleteRenderbuffers(1, &self.colour);
                gl::DeleteRenderbuffers(1, &self.depth);
            }
        }
    }
}

/// Reverses the order of rows of `w` pixels.
fn flip_rows<T: Copy>(raw: Vec<T>, w: usize) -> Vec<T> {
    let mut out = Vec::with_capacity(raw.len());
    for row in raw.chunks_exact(w).rev() {
        out.extend_from_slice(row);
    }
    out
}

/// A linked shader program; deleted on drop.
pub(crate) struct Program<'c> {
    ctx: &'c GlContext,
    pub id: u32,
}

impl<'c> Program<'c> {
    pub fn new(ctx: &'c GlContext, name: &str, vertex: &str, fragment: &str) -> Result<Program<'c>> {
        ctx.make_current()?;
        let vs = compile(name, gl::VERTEX_SHADER, vertex)?;
        let fs = match compile(name, gl::FRAGMENT_SHADER, fragment) {
            Ok(fs) => fs,
            Err(e) => {
                // SAFETY: the context is current and `vs` is a shader name.
                unsafe { gl::DeleteShader(vs) };
                return Err(e);
            }
        };
        // SAFETY: the context is current; the shader names are valid.
        unsafe {
            let id = gl::CreateProgram();
            gl::AttachShader(id, vs);
            gl::AttachShader(id, fs);
            gl::LinkProgram(id);
            gl::DeleteShader(vs);
            gl::DeleteShader(fs);
            let mut ok = 0;
            gl::GetProgramiv(id, gl::LINK_STATUS, &mut ok);
            if ok == 0 {
                let log = info_log(id, gl::GetProgramiv, gl::GetProgramInfoLog);
                gl::DeleteProgram(id);
                return Err(backend_error(format!("the {name} shader program does not link: {log}")));
            }
            Ok(Program { ctx, id })
        }
    }

    /// A compute program.
    pub fn compute(ctx: &'c GlContext, name: &str, source: &str) -> Result<Program<'c>> {
        ctx.make_current()?;
        let cs = compile(name, gl::COMPUTE_SHADER, source)?;
        // SAFETY: the context is current; the shader name is valid.
        unsafe {
            let id = gl::CreateProgram();
            gl::AttachShader(id, cs);
            gl::LinkProgram(id);
            gl::DeleteShader(cs);
            let mut ok = 0;
            gl::GetProgramiv(id, gl::LINK_STATUS, &mut ok);
            if ok == 0 {
                let log = info_log(id, gl::GetProgramiv, gl::GetProgramInfoLog);
                gl::DeleteProgram(id);
                return Err(backend_error(format!("the {name} compute program does not link: {log}")));
            }
            Ok(Program { ctx, id })
        }
    }

    /// The location of a uniform (`-1` when the compiler removed it, which GL ignores).
    pub fn uniform(&self, name: &str) -> i32 {
        let c = CString::new(name).expect("uniform names have no NUL");
        // SAFETY: the context is current (callers made it so) and `c` is NUL-terminated.
        unsafe { gl::GetUniformLocation(self.id, c.as_ptr()) }
    }
}

impl Drop for Program<'_> {
    fn drop(&mut self) {
        if self.ctx.make_current().is_ok() {
            // SAFETY: the context is current and the program is ours.
            unsafe { gl::DeleteProgram(self.id) };
        }
    }
}

fn compile(name: &str, kind: u32, source: &str) -> Result<u32> {
    let c = CString::new(source).expect("shader sources have no NUL");
    // SAFETY: the context is current; `c` outlives the call.
    unsafe {
        let id = gl::CreateShader(kind);
        gl::ShaderSource(id, 1, &c.as_ptr(), std::ptr::null());
        gl::CompileShader(id);
        let mut ok = 0;
        gl::GetShaderiv(id, gl::COMPILE_STATUS, &mut ok);
        if ok == 0 {
            let log = info_log(id, gl::GetShaderiv, gl::GetShaderInfoLog);
            gl::DeleteShader(id);
            let stage = match kind {
                gl::VERTEX_SHADER => "vertex",
                gl::COMPUTE_SHADER => "compute",
                _ => "fragment",
            };
            return Err(backend_error(format!("the {name} {stage} shader does not compile: {log}")));
        }
        Ok(id)
    }
}

type GetIv = unsafe fn(u32, u32, *mut i32);
type GetLog = unsafe fn(u32, i32, *mut i32, *mut gl::types::GLchar);

/// # Safety
/// The context must be current and `id` a shader or program name matching the functions.
unsafe fn info_log(id: u32, get_iv: GetIv, get_log: GetLog) -> String {
    let mut len = 0;
    // SAFETY: per the function's contract.
    unsafe { get_iv(id, gl::INFO_LOG_LENGTH, &mut len) };
    let mut buf = vec![0u8; len.max(1) as usize];
    let mut written = 0;
    // SAFETY: `buf` has `len` bytes.
    unsafe { get_log(id, buf.len() as i32, &mut written, buf.as_mut_ptr().cast()) };
    buf.truncate(written.max(0) as usize);
    String::from_utf8_lossy(&buf).trim().to_string()
}

/// A vertex array with its buffers; deleted on drop.
pub(crate) struct Buffers<'c> {
    ctx: &'c GlContext,
    pub vao: u32,
    pub buffers: Vec<u32>,
    /// Texture names (buffer textures over some of `buffers`, see [`Buffers::add_textures`]).
    pub textures: Vec<u32>,
}

impl<'c> Buffers<'c> {
    /// A vertex array and `n` buffer names.
    pub fn new(ctx: &'c GlContext, n: usize) -> Result<Buffers<'c>> {
        ctx.make_current()?;
        let mut b = Buffers { ctx, vao: 0, buffers: vec![0; n], textures: Vec::new() };
        // SAFETY: the context is current; the names are owned by `b`.
        unsafe {
            gl::GenVertexArrays(1, &mut b.vao);
            if n > 0 {
                gl::GenBuffers(n as i32, b.buffers.as_mut_ptr());
            }
        }
        Ok(b)
    }

    /// `n` texture names more, deleted with the buffers.
    pub fn add_textures(&mut self, n: usize) -> Result<()> {
        self.ctx.make_current()?;
        let at = self.textures.len();
        self.textures.resize(at + n, 0);
        // SAFETY: the context is current; `n` names are written into the new slots.
        unsafe { gl::GenTextures(n as i32, self.textures[at..].as_mut_ptr()) };
        Ok(())
    }
}

impl Drop for Buffers<'_> {
    fn drop(&mut self) {
        if self.ctx.make_current().is_ok() {
            // SAFETY: the context is current and the names are ours.
            unsafe {
                gl::BindVertexArray(0);
                gl::DeleteVertexArrays(1, &self.vao);
                if !self.buffers.is_empty() {
                    gl::DeleteBuffers(self.buffers.len() as i32, self.buffers.as_ptr());
                }
                if !self.textures.is_empty() {
                    gl::DeleteTextures(self.textures.len() as i32, self.textures.as_ptr());
                }
            }
        }
    }
}

/// A 2D texture; deleted on drop.
pub(crate) struct Texture<'c> {
    ctx: &'c GlContext,
    pub id: u32,
}

impl<'c> Texture<'c> {
    pub fn new(ctx: &'c GlContext) -> Result<Texture<'c>> {
        ctx.make_current()?;
        let mut id = 0;
        // SAFETY: the context is current.
        unsafe { gl::GenTextures(1, &mut id) };
        Ok(Texture { ctx, id })
    }
}

impl Drop for Texture<'_> {
    fn drop(&mut self) {
        if self.ctx.make_current().is_ok() {
            // SAFETY: the context is current and the texture is ours.
            unsafe { gl::DeleteTextures(1, &self.id) };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_no_device_error_says_what_to_install() {
        let e = no_device_error("EGL lists no devices");
        let text = e.to_string();
        assert!(text.starts_with("opengl: "), "{text}");
        assert!(text.contains("install libegl1 and libgl1-mesa-dri (Mesa) or a GPU driver with EGL"), "{text}");
        assert!(matches!(e, EngineError::Backend { backend: "opengl", .. }));
    }

    #[test]
    fn rows_are_flipped() {
        assert_eq!(flip_rows(vec![1, 2, 3, 4, 5, 6], 2), vec![5, 6, 3, 4, 1, 2]);
    }
}
