//! `grsh-ui`: the `ui` Lua module, a small windowed UI for scripts — winit 0.30 + glutin 0.32
//! (via glutin-winit 0.5) + egui 0.37 painted with egui_glow. The `grsh` binary loads it for
//! every script; examples/face.lua is built on it.
//!
//! A window has, top to bottom: a menu bar, a row of buttons, the scene (an engine
//! [`grsh_engine::Image`] shown as a texture, filling the rest) and a one-line status line.
//! Dialogs (a colour picker, a set of sliders, a line of text) float over the scene. The window
//! repaints only when something happened (input, a callback changed the model, a render
//! finished or progressed, a resize) — never in a loop, unless `GRSH_UI_FPS` is set.
//!
//! # Lua API
//!
//! [`register`] puts a `ui` table in the Lua state; docs/LUA-API.md ("Windows") is the
//! reference:
//!
//! ```lua
//! local win = ui.window{ title = 'Face', width = 760, height = 640, fps = false }  -- not open yet
//! win:menu('File', { {'Save image…', function() win:prompt{ title = 'Save image', label = 'File',
//!                        text = 'face.png', on_ok = function(path) win:save(path) end } end},
//!                    {'Quit', function() win:quit() end} })
//! win:button('Ray Trace', function() win:show(gr.frame(root, eye, view, up, fov, amb, lights)) end)
//! win:status('ready')
//! win:show(frame [, on_done])   -- a gr.frame, rendered at the scene's size on the render thread
//! win:show(image)               -- an image (frame:render, ui.image)
//! win:show(function(w, h) return image end)   -- called on the UI thread when the size changes
//! win:on_drag(function(dx, dy, x, y, w, h) end); win:on_drag_end(function() end)
//! win:later(function() end)     -- once the next frame is on screen
//! win:colour_dialog{...}; win:slider_dialog{...}; win:prompt{...}   -- colour: on_change, on_release
//! win:save('out.png'); win:image(); win:quit(); win:run()
//! local ball = ui.arcball{ view = {0, 0, -1}, up = {0, 1, 0} }  -- ball:drag, ball:rotation
//! ui.has_display(); ui.image(w, h, function(x, y) return r, g, b end)
//! ```
//!
//! Every callback is a Lua function called on the UI thread (the thread that called `win:run()`),
//! between frames, with no Rust borrow held: a callback may call any `win:` method. A callback that
//! raises an error does not end the loop: its first line goes to the status line (all of it to
//! stderr).
//!
//! Menus, buttons and dialogs may be added before or during `run()`; the window redraws after every
//! callback. `run()` may be called again after it returns (the event loop is kept per thread and
//! re-entered with `run_app_on_demand`), but only one window runs at a time.
//!
//! # Renders off the UI thread
//!
//! Lua (mlua without `send`) cannot leave the UI thread, so what crosses is a `gr.frame`: a
//! flattened scene, camera and lights with no Lua in it ([`grsh_gr::Frame`]). `win:show(frame)`
//! hands it to the event loop's render thread (`worker.rs`), which renders it at the scene
//! area's size with a [`grsh_engine::Progress`] that counts work, answers Cancel, and wakes the
//! loop through an `EventLoopProxy` at most ten times a second; the finished image comes back
//! as a user event. One request waits at a time (a newer one replaces it); a running preview is
//! left to finish, a running hair-lighting or ray-traced frame is cancelled by any newer request
//! (the status line then stays the newer request's: only the user's Cancel says "cancelled").
//! Results older than the image on screen are dropped, so frames never go back in time. The
//! render thread keeps its GL context and the preview's uploads for the process, so turning a
//! scene re-renders without recompiling or re-uploading anything.
//!
//! # Test hooks (environment)
//!
//! - `GRSH_UI_LAYOUT=1`: print `layout <kind> <x> <y> <w> <h> <label>` to stderr (physical pixels,
//!   window-relative) whenever a widget's rectangle changes, so xdotool can click real widgets:
//!   menus, items, buttons, sliders, fields, dialogs, the colour picker and its hue bar, the scene
//!   image and area, and the status text; and `event refined <job> <samples>` each time a
//!   progressive frame (the path tracer) shows a finer picture, `event cancelled <job>` when
//!   a frame stops at the user's Cancel, `event done <job> <preset>` when a frame's finished
//!   picture goes on screen (`preview`, `hair-lighting` or `hybrid`: the mode it was made in).
//! - `GRSH_UI_GL=egl`: create the context through EGL rather than GLX.
//! - `GRSH_UI_FPS=1`: print the GL API, version and renderer; redraw continuously and print
//!   `fps <n> frame_ms <cpu ms per frame>` every second.

use std::cell::RefCell;
use std::rc::Rc;
use std::sync::Arc;

use grsh_engine::Image;
use grsh_gr::Frame;
use winit::event_loop::EventLoop;
use winit::platform::run_on_demand::EventLoopExtRunOnDemand;

mod app;
pub mod arcball;
mod lua;
mod panels;
mod worker;

use app::App;
pub use arcball::ArcBall;
pub use lua::register;
use worker::{UiEvent, Worker};

/// What a callback is given.
#[derive(Debug, Clone)]
pub enum Arg {
    None,
    Colour([f32; 3]),
    Values(Vec<(String, f64)>),
    Text(String),
    /// Pointer motion (dx, dy), the pointer's position (x, y) and the scene's size (w, h),
    /// all in pixels of the scene area, y down.
    Drag {
        dx: f32,
        dy: f32,
        x: f32,
        y: f32,
        w: f32,
        h: f32,
    },
    Image(Arc<Image>, grsh_engine::OutputSettings),
}

/// A callback: Rust or a wrapped Lua function. An `Err` goes to the status line.
pub type Callback = Rc<dyn Fn(Arg) -> Result<(), String>>;
/// Produces the scene image for a size in pixels.
pub type RenderFn = Rc<dyn Fn(u32, u32) -> Result<(Arc<Image>, grsh_engine::OutputSettings), String>>;

pub struct Slider {
    pub label: String,
    pub min: f64,
    pub max: f64,
    pub value: f64,
    /// The value `on_change` last reported: a slider reports once the user lets go.
    pub reported: f64,
}

pub enum DialogKind {
    /// A colour picker. `reported` is the colour `on_change` last had (or the one the dialog
    /// opened with); `on_release`, when given, is called once the user lets go of the
    /// picker after changing it (or closes the dialog), with the colour then.
    Colour {
        hsva: egui::ecolor::Hsva,
        reported: [f32; 3],
        on_release: Option<Callback>,
        /// Changed since `on_release` last ran.
        unsettled: bool,
    },
    Sliders(Vec<Slider>),
    /// A line of text and a button that calls `on_change` with it and closes the dialog.
    Prompt {
        label: String,
        text: String,
        button: String,
    },
}

pub struct Dialog {
    pub title: String,
    pub kind: DialogKind,
    pub on_change: Callback,
    pub open: bool,
}

/// A frame to render off the UI thread at the scene's size, and what to call when shown.
#[derive(Clone)]
pub struct FrameRequest {
    pub frame: Arc<Frame>,
    pub on_done: Option<Callback>,
}

/// Everything the window shows; shared between the Lua userdata and the running loop.
#[derive(Default)]
pub struct Model {
    pub title: String,
    pub width: u32,
    pub height: u32,
    /// Print frames per second (and render times) while the user drags over the scene.
    pub report_fps: bool,
    pub menus: Vec<(String, Vec<(String, Callback)>)>,
    pub buttons: Vec<(String, Callback)>,
    pub status: String,
    pub image: Option<Arc<Image>>,
    /// How `image` is displayed and saved: its frame's transfer and exposure.
    pub image_output: grsh_engine::OutputSettings,
    /// Bumped whenever `image` changes, so the texture is re-uploaded once.
    pub image_generation: u64,
    pub render: Option<RenderFn>,
    pub frame: Option<FrameRequest>,
    /// Bumped by every `show(...)`, so the function or frame is rendered again even at the
    /// same size.
    pub render_generation: u64,
    /// Bumped by `show(image)` and `show(render_fn)`: frames submitted before it are stale.
    pub epoch: u64,
    pub on_drag: Option<Callback>,
    pub on_drag_end: Option<Callback>,
    pub dialogs: Vec<Dialog>,
    /// Set by `show(image)` and `show(render_fn)`: the frame being rendered is no longer wanted.
    pub cancel_frames: bool,
    /// Callbacks to run once the next frame is on screen (`win:later`).
    pub later: Vec<Callback>,
    pub quit: bool,
}

impl Model {
    /// Shows `image`, displayed and saved as `output` says (a path-traced image is
    /// radiance: the window shows it sRGB-encoded, as its PNG would be).
    pub fn set_image(&mut self, image: Arc<Image>, output: grsh_engine::OutputSettings) {
        self.image = Some(image);
        self.image_output = output;
        self.image_generation += 1;
    }
}

/// A window handle; clone freely.
#[derive(Clone)]
pub struct UiWindow(pub Rc<RefCell<Model>>);

impl UiWindow {
    pub fn new(title: &str, width: u32, height: u32) -> UiWindow {
        UiWindow(Rc::new(RefCell::new(Model { title: title.to_string(), width, height, ..Model::default() })))
    }

    /// Opens the window and runs until it is closed or a callback quits.
    pub fn run(&self) -> Result<(), String> {
        self.0.borrow_mut().quit = false;
        WINDOWS_RUN.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        LOOP.with(|cell| {
            let mut slot = cell.borrow_mut();
            if slot.is_none() {
                let event_loop = EventLoop::<UiEvent>::with_user_event()
                    .build()
                    .map_err(|e| format!("cannot open a display: {e}"))?;
                let worker = Worker::start(event_loop.create_proxy())
                    .map_err(|e| format!("cannot start the render thread: {e}"))?;
                *slot = Some((event_loop, worker));
            }
            let (event_loop, worker) = slot.as_mut().unwrap();
            let mut app = App::new(self.clone(), worker, event_loop.create_proxy());
            let r = event_loop.run_app_on_demand(&mut app).map_err(|e| format!("event loop: {e}"));
            worker.cancel_all();
            r?;
            match app.error.take() {
                Some(e) => Err(e),
                None => Ok(()),
            }
        })
    }
}

/// Windows run so far in this process: a script that showed a window did its work even
/// if it wrote no image (the shell says nothing about a missing `gr.render` then).
static WINDOWS_RUN: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// How many times a window was run in this process.
pub fn windows_run() -> usize {
    WINDOWS_RUN.load(std::sync::atomic::Ordering::Relaxed)
}

thread_local! {
    /// The event loop (winit allows one per process, re-entered by each `run`) and the
    /// render thread that posts to it.
    static LOOP: RefCell<Option<(EventLoop<UiEvent>, Worker)>> = const { RefCell::new(None) };
}
