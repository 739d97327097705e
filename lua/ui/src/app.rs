//! The event loop's side of a window: its GL context and egui painter, the frames it hands
//! to the render thread and takes back, and what each redraw does with what the user did.

use std::collections::HashMap;
use std::num::NonZeroU32;
use std::sync::Arc;
use std::time::{Duration, Instant};

use egui::TextureHandle;
use glutin::config::ConfigTemplateBuilder;
use glutin::context::{ContextApi, ContextAttributesBuilder, NotCurrentGlContext, PossiblyCurrentContext};
use glutin::display::{GetGlDisplay, GlDisplay};
use glutin::surface::{GlSurface, Surface, SurfaceAttributesBuilder, SwapInterval, WindowSurface};
use grsh_engine::Image;
use grsh_gr::FrameMode;
use raw_window_handle::HasWindowHandle;
use winit::application::ApplicationHandler;
use winit::event::WindowEvent;
use winit::event_loop::{ActiveEventLoop, ControlFlow};
use winit::window::{Window, WindowId};

use crate::panels::{self, Interaction};
use crate::worker::{JobError, JobProgress, Request, UiEvent, Worker};
use crate::{Arg, Callback, FrameRequest, UiWindow};

/// Field order is drop order: GL objects go before the surface, the surface before the context,
/// and the window last (dropping the X window first gives `GLXBadWindow` at exit).
struct Gl {
    painter: egui_glow::Painter,
    state: egui_winit::State,
    surface: Surface<WindowSurface>,
    context: PossiblyCurrentContext,
    window: Window,
}

/// A frame handed to the render thread, as the UI thread remembers it.
struct Job {
    mode: FrameMode,
    epoch: u64,
    on_done: Option<Callback>,
    /// How the frame's image is displayed and saved.
    output: grsh_engine::OutputSettings,
}

/// Frames shown during the current drag, for the fps line.
struct DragMeter {
    since: Instant,
    frames: u32,
    render_seconds: f64,
}

pub(crate) struct App<'w> {
    win: UiWindow,
    worker: &'w Worker,
    proxy: winit::event_loop::EventLoopProxy<UiEvent>,
    gl: Option<Gl>,
    texture: Option<(u64, TextureHandle)>,
    /// (generation, width, height) last rendered or submitted.
    rendered_size: Option<(u64, u32, u32)>,
    jobs: HashMap<u64, Job>,
    next_id: u64,
    /// The newest job whose image is on screen: an older one finishing later is not shown.
    shown_id: u64,
    dragging: bool,
    meter: Option<DragMeter>,
    pub(crate) error: Option<String>,
    layout: Option<HashMap<String, [i32; 4]>>,
    fps: Option<(Instant, u32, Duration)>,
}

/// A long job shows its progress bar after this long (previews never get one).
const SHOW_PROGRESS_AFTER: Duration = Duration::from_millis(150);

impl<'w> App<'w> {
    pub(crate) fn new(win: UiWindow, worker: &'w Worker, proxy: winit::event_loop::EventLoopProxy<UiEvent>) -> App<'w> {
        let env_on = |k: &str| std::env::var_os(k).is_some_and(|v| !v.is_empty() && v != "0");
        App {
            win,
            worker,
            proxy,
            gl: None,
            texture: None,
            rendered_size: None,
            jobs: HashMap::new(),
            next_id: 0,
            shown_id: 0,
            dragging: false,
            meter: None,
            error: None,
            layout: env_on("GRSH_UI_LAYOUT").then(HashMap::new),
            fps: env_on("GRSH_UI_FPS").then(|| (Instant::now(), 0, Duration::ZERO)),
        }
    }

    fn create(&mut self, event_loop: &ActiveEventLoop) -> Result<Gl, String> {
        let (title, width, height) = {
            let m = self.win.0.borrow();
            (m.title.clone(), m.width, m.height)
        };
        let attrs = Window::default_attributes()
            .with_title(title)
            .with_inner_size(winit::dpi::PhysicalSize::new(width.max(1), height.max(1)));
        // GLX first, EGL when GLX fails; `GRSH_UI_GL=egl` asks for EGL first.
        let preference = match std::env::var("GRSH_UI_GL").as_deref() {
            Ok("egl") => glutin_winit::ApiPreference::PreferEgl,
            _ => glutin_winit::ApiPreference::FallbackEgl,
        };
        let template = ConfigTemplateBuilder::new().with_depth_size(0).with_stencil_size(0);
        let (window, config) = glutin_winit::DisplayBuilder::new()
            .with_preference(preference)
            .with_window_attributes(Some(attrs.clone()))
            .build(event_loop, template, |mut configs| configs.next().expect("a GL config"))
            .map_err(|e| format!("no GL config: {e}"))?;
        let display = config.display();
        let window = match window {
            Some(w) => w,
            None => glutin_winit::finalize_window(event_loop, attrs, &config).map_err(|e| format!("window: {e}"))?,
        };
        let raw = window.window_handle().map_err(|e| format!("window handle: {e}"))?.as_raw();
        let not_current = unsafe {
            // SAFETY: `raw` is the live window created above, which outlives the context.
            display.create_context(&config, &ContextAttributesBuilder::new().build(Some(raw))).or_else(|_| {
                let gles = ContextAttributesBuilder::new().with_context_api(ContextApi::Gles(None)).build(Some(raw));
                display.create_context(&config, &gles)
            })
        }
        .map_err(|e| format!("GL context: {e}"))?;
        let size = window.inner_size();
        let surface_attrs = SurfaceAttributesBuilder::<WindowSurface>::new().build(
            raw,
            NonZeroU32::new(size.width).unwrap_or(NonZeroU32::MIN),
            NonZeroU32::new(size.height).unwrap_or(NonZeroU32::MIN),
        );
        // SAFETY: as above; the surface is dropped with `Gl`, before the window.
        let surface = unsafe { display.create_window_surface(&config, &surface_attrs) }
            .map_err(|e| format!("GL surface: {e}"))?;
        let context = not_current.make_current(&surface).map_err(|e| format!("make current: {e}"))?;
        // Measuring frame time wants no vsync wait; otherwise wait, it costs nothing when idle.
        let interval = if self.fps.is_some() { SwapInterval::DontWait } else { SwapInterval::Wait(NonZeroU32::MIN) };
        let _ = surface.set_swap_interval(&context, interval);
        // SAFETY: the loader returns pointers of the current context's display.
        let glow = unsafe { glow::Context::from_loader_function_cstr(|s| display.get_proc_address(s)) };
        if self.fps.is_some() {
            use glow::HasContext;
            let api = match &display {
                glutin::display::Display::Egl(_) => "EGL",
                glutin::display::Display::Glx(_) => "GLX",
            };
            // SAFETY: plain queries on the current context.
            let (version, renderer) =
                unsafe { (glow.get_parameter_string(glow::VERSION), glow.get_parameter_string(glow::RENDERER)) };
            eprintln!("gl {api}: {version} / {renderer}");
        }
        let painter =
            egui_glow::Painter::new(Arc::new(glow), "", None, true).map_err(|e| format!("egui painter: {e}"))?;
        let ctx = egui::Context::default();
        let state = egui_winit::State::new(
            ctx,
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            Some(painter.max_texture_side()),
        );
        Ok(Gl { painter, state, surface, context, window })
    }

    /// Hands the frame to the render thread at `width` × `height`.
    fn submit(&mut self, req: FrameRequest, width: u32, height: u32) {
        self.next_id += 1;
        let id = self.next_id;
        let progress = Arc::new(JobProgress::new(id, self.proxy.clone()));
        let epoch = self.win.0.borrow().epoch;
        // A waiting request that the new one replaces never runs: forget it.
        let running = self.worker.running().map(|r| r.id);
        self.jobs.retain(|&jid, _| Some(jid) == running);
        let output = req.frame.plan().output;
        self.jobs.insert(id, Job { mode: req.frame.mode, epoch, on_done: req.on_done.clone(), output });
        self.worker.submit(Request { id, frame: req.frame, width, height, progress });
    }

    /// A progressive renderer finished a pass of job `id`: show the picture so far, as
    /// long as nothing newer is on screen, and say how far it is.
    fn refined(&mut self, id: u64, image: Image, samples: u32) {
        let Some(job) = self.jobs.get(&id) else { return };
        if self.win.0.borrow().epoch != job.epoch || id <= self.shown_id {
            return;
        }
        let mut m = self.win.0.borrow_mut();
        m.set_image(Arc::new(image), job.output);
        m.status = format!("{}: {samples} samples per pixel so far", job.mode.label());
        drop(m);
        if self.layout.is_some() {
            // The test hook: one line per refinement, read by the window tests.
            eprintln!("event refined {id} {samples}");
        }
        if let Some(gl) = &self.gl {
            gl.window.request_redraw();
        }
    }

    /// A job came back from the render thread.
    fn finished(&mut self, id: u64, result: Result<(Image, grsh_engine::OutputSettings, f64), JobError>) {
        let Some(job) = self.jobs.remove(&id) else { return };
        match result {
            Ok((image, output, seconds)) => {
                let image = Arc::new(image);
                let current = self.win.0.borrow().epoch == job.epoch && id > self.shown_id;
                if current {
                    if self.layout.is_some() {
                        // The test hook: which mode each picture on screen was rendered in.
                        eprintln!("event done {id} {}", job.mode.preset());
                    }
                    self.shown_id = id;
                    self.win.0.borrow_mut().set_image(image.clone(), output);
                    if job.mode == FrameMode::Preview {
                        if let Some(m) = self.meter.as_mut() {
                            m.frames += 1;
                            m.render_seconds += seconds;
                        }
                    } else {
                        self.win.0.borrow_mut().status = format!("{} done in {seconds:.2} s", job.mode.label());
                    }
                    if let Some(cb) = job.on_done {
                        if let Err(e) = cb(Arg::Image(image, output)) {
                            self.report(e);
                        }
                    }
                }
            }
            Err(JobError::Cancelled) => {
                if self.layout.is_some() {
                    eprintln!("event cancelled {id}");
                }
                // A job that a newer request replaced leaves the status line to that
                // request's callback (which has already said what it is doing): only a job
                // stopped by the user's Cancel, with nothing after it, says "cancelled".
                if job.mode != FrameMode::Preview && id == self.next_id {
                    self.win.0.borrow_mut().status = format!("{} cancelled", job.mode.label());
                }
            }
            Err(JobError::Failed(e)) => self.report(e),
        }
        if let Some(gl) = &self.gl {
            gl.window.request_redraw();
        }
    }

    /// One frame: build the UI, paint it, then act on what the user did — callbacks first
    /// (with no borrow of the model held), then a render for a new scene size.
    fn redraw(&mut self, event_loop: &ActiveEventLoop) {
        let t0 = Instant::now();
        let Some(gl) = self.gl.as_mut() else { return };
        let mut frame = Interaction::default();
        // The job the status line reports: one on the render thread for a while that is
        // not a preview.
        let busy =
            self.worker.running().filter(|r| r.mode != FrameMode::Preview && r.since.elapsed() >= SHOW_PROGRESS_AFTER);
        let fps_text = self
            .meter
            .as_ref()
            .filter(|m| m.frames > 0)
            .map(|m| format!("{:.0} fps", m.frames as f64 / m.since.elapsed().as_secs_f64().max(1e-3)));
        let input = gl.state.take_egui_input(&gl.window);
        let ctx = gl.state.egui_ctx().clone();
        let output = {
            let mut m = self.win.0.borrow_mut();
            let texture = &mut self.texture;
            ctx.run_ui(input, |ui| panels::build(ui, &mut m, texture, busy.as_ref(), fps_text.as_deref(), &mut frame))
        };
        gl.state.handle_platform_output(&gl.window, output.platform_output);
        let ppp = output.pixels_per_point;
        let prims = ctx.tessellate(output.shapes, ppp);
        let size = gl.window.inner_size();
        let mut deltas = output.textures_delta;
        gl.painter.paint_and_update_textures([size.width, size.height], ppp, &prims, &mut deltas);
        if let Err(e) = gl.surface.swap_buffers(&gl.context) {
            eprintln!("grsh-ui: swap_buffers: {e}");
        }
        let repaint_delay = output.viewport_output.get(&egui::ViewportId::ROOT).map(|v| v.repaint_delay);
        let repaint_now = repaint_delay.is_some_and(|d| d.is_zero());

        self.print_layout(std::mem::take(&mut frame.rects), ppp);
        if frame.cancel {
            if let Some(job) = &busy {
                job.progress.cancel();
            }
        }
        self.drag_meter(frame.dragging);

        let mut changed = busy.is_some();
        changed |= self.run_callbacks(std::mem::take(&mut frame.pending));
        if let Some(px) = frame.scene_px {
            changed |= self.render_for_size(px);
        }
        if self.win.0.borrow().quit {
            event_loop.exit();
            return;
        }
        if self.gl.is_none() {
            return;
        }
        changed |= self.count_fps(t0);
        let Some(gl) = self.gl.as_ref() else { return };
        if changed || repaint_now {
            gl.window.request_redraw();
        } else if let Some(delay) = repaint_delay {
            // egui asked for a later repaint (tooltips, animations): wake then, otherwise sleep.
            match Instant::now().checked_add(delay) {
                Some(t) if delay < Duration::from_secs(3600) => event_loop.set_control_flow(ControlFlow::WaitUntil(t)),
                _ => event_loop.set_control_flow(ControlFlow::Wait),
            }
        }
    }

    /// `GRSH_UI_LAYOUT`: prints each widget's rectangle in physical pixels when it changed,
    /// or when the widget is back after a frame without it. Forgetting what this frame did
    /// not show matters for the status text, whose label is its text: a status that comes
    /// back word for word after another (two renders "done in 1.52 s") is printed again, so
    /// the last status line printed is always the one on screen.
    fn print_layout(&mut self, rects: Vec<(String, egui::Rect)>, ppp: f32) {
        let Some(seen) = self.layout.as_mut() else { return };
        let before = std::mem::take(seen);
        for (name, r) in rects {
            let px = [
                (r.min.x * ppp).round() as i32,
                (r.min.y * ppp).round() as i32,
                (r.width() * ppp).round() as i32,
                (r.height() * ppp).round() as i32,
            ];
            if before.get(&name) != Some(&px) {
                let (kind, label) = name.split_once(' ').unwrap_or((&name, ""));
                eprintln!("layout {kind} {} {} {} {} {label}", px[0], px[1], px[2], px[3]);
            }
            seen.insert(name, px);
        }
    }

    /// Runs the callbacks the frame produced, then those deferred to after a painted frame
    /// (`win:later`), each with no borrow of the model held; then cancels frames a callback
    /// no longer wants. True when any ran, since they may have changed the model.
    fn run_callbacks(&mut self, pending: Vec<(Callback, Arg)>) -> bool {
        let mut changed = !pending.is_empty();
        for (cb, arg) in pending {
            if let Err(e) = cb(arg) {
                self.report(e);
            }
        }
        let later = std::mem::take(&mut self.win.0.borrow_mut().later);
        changed |= !later.is_empty();
        for cb in later {
            if let Err(e) = cb(Arg::None) {
                self.report(e);
            }
        }
        if std::mem::take(&mut self.win.0.borrow_mut().cancel_frames) {
            self.worker.cancel_all();
        }
        changed
    }

    /// The render function (here, on the UI thread) or the frame (on the render thread),
    /// when it or the scene area's size `px` changed. True when the image changed here.
    fn render_for_size(&mut self, px: (u32, u32)) -> bool {
        let (render, frame, render_gen) = {
            let m = self.win.0.borrow();
            (m.render.clone(), m.frame.clone(), m.render_generation)
        };
        if self.rendered_size == Some((render_gen, px.0, px.1)) {
            return false;
        }
        if let Some(render) = render {
            self.rendered_size = Some((render_gen, px.0, px.1));
            match render(px.0, px.1) {
                Ok((img, output)) => {
                    let mut m = self.win.0.borrow_mut();
                    m.epoch += 1;
                    m.set_image(img, output);
                }
                Err(e) => self.report(e),
            }
            return true;
        }
        if let Some(req) = frame {
            self.rendered_size = Some((render_gen, px.0, px.1));
            self.submit(req, px.0, px.1);
        }
        false
    }

    /// `GRSH_UI_FPS`: counts frames and their CPU time, prints the rate each second, and
    /// asks for the next frame at once. True when counting.
    fn count_fps(&mut self, t0: Instant) -> bool {
        let Some((since, frames, busy)) = self.fps.as_mut() else { return false };
        *frames += 1;
        *busy += t0.elapsed();
        let dt = since.elapsed();
        if dt >= Duration::from_secs(1) {
            eprintln!(
                "fps {:.1} frame_ms {:.2}",
                *frames as f64 / dt.as_secs_f64(),
                busy.as_secs_f64() * 1000.0 / *frames as f64
            );
            *since = Instant::now();
            *frames = 0;
            *busy = Duration::ZERO;
        }
        true
    }

    /// Counts preview frames while a drag lasts and, when asked, prints their rate each second.
    fn drag_meter(&mut self, dragging: bool) {
        if dragging && !self.dragging {
            self.meter = Some(DragMeter { since: Instant::now(), frames: 0, render_seconds: 0.0 });
        }
        let report = self.win.0.borrow().report_fps;
        if let Some(m) = self.meter.as_mut() {
            let dt = m.since.elapsed().as_secs_f64();
            let ended = !dragging && self.dragging;
            if report && m.frames > 0 && (dt >= 1.0 || ended) {
                eprintln!(
                    "drag: {:.1} fps, {} frames, render {:.1} ms a frame",
                    m.frames as f64 / dt,
                    m.frames,
                    m.render_seconds * 1e3 / m.frames as f64
                );
            }
            if dt >= 1.0 {
                *m = DragMeter { since: Instant::now(), frames: 0, render_seconds: 0.0 };
            }
        }
        if !dragging && self.dragging {
            self.meter = None;
        }
        self.dragging = dragging;
    }

    fn report(&self, e: String) {
        eprintln!("grsh-ui: {e}");
        let first = e.lines().next().unwrap_or("").trim_start_matches("runtime error: ");
        self.win.0.borrow_mut().status = format!("error: {first}");
    }
}

impl ApplicationHandler<UiEvent> for App<'_> {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.gl.is_some() {
            return;
        }
        match self.create(event_loop) {
            Ok(gl) => {
                gl.window.request_redraw();
                self.gl = Some(gl);
            }
            Err(e) => {
                self.error = Some(e);
                event_loop.exit();
            }
        }
    }

    fn user_event(&mut self, _event_loop: &ActiveEventLoop, event: UiEvent) {
        match event {
            UiEvent::Done { id, result } => self.finished(id, result),
            UiEvent::Refined { id, image, samples } => self.refined(id, image, samples),
            UiEvent::Progress => {
                if let Some(gl) = &self.gl {
                    gl.window.request_redraw();
                }
            }
        }
    }

    fn new_events(&mut self, _event_loop: &ActiveEventLoop, cause: winit::event::StartCause) {
        if let winit::event::StartCause::ResumeTimeReached { .. } = cause {
            if let Some(gl) = &self.gl {
                gl.window.request_redraw();
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        match &event {
            WindowEvent::CloseRequested => {
                event_loop.exit();
                return;
            }
            WindowEvent::RedrawRequested => {
                self.redraw(event_loop);
                return;
            }
            WindowEvent::Resized(size) => {
                if let Some(gl) = &self.gl {
                    gl.surface.resize(
                        &gl.context,
                        NonZeroU32::new(size.width).unwrap_or(NonZeroU32::MIN),
                        NonZeroU32::new(size.height).unwrap_or(NonZeroU32::MIN),
                    );
                }
            }
            _ => {}
        }
        if let Some(gl) = self.gl.as_mut() {
            let r = gl.state.on_window_event(&gl.window, &event);
            if r.repaint {
                gl.window.request_redraw();
            }
        }
    }

    fn exiting(&mut self, _event_loop: &ActiveEventLoop) {
        self.close();
    }
}

impl App<'_> {
    fn close(&mut self) {
        if let Some(mut gl) = self.gl.take() {
            self.texture = None;
            gl.painter.destroy();
        }
    }
}

impl Drop for App<'_> {
    fn drop(&mut self) {
        self.close();
    }
}
