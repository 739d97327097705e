//! The session: one Lua state, one scene graph, one registry, run over a script.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use grsh_engine::{Registry, RenderStats, SceneGraph};
use mlua::{Lua, LuaOptions, MultiValue, StdLib, Value};

use crate::era::{EraSetting, EraTracker};
use crate::gr;

/// What the user chose on the command line.
#[derive(Clone, Debug)]
pub struct SessionOptions {
    pub era: EraSetting,
    /// No progress bar and no summary lines.
    pub quiet: bool,
    /// Render at this size instead of the size each `gr.render` asks for.
    pub size_override: Option<(u32, u32)>,
    /// Print each render's stages and their times.
    pub verbose: bool,
    /// Frame settings from the command line (`--renderer`, `--set`, `--samples`): over
    /// every `gr.render` call's own and every ray-traced frame's; previews take only the
    /// keys their stages declare.
    pub settings: grsh_engine::FrameSettings,
    /// Settings that apply wherever a frame's stages declare them and are dropped
    /// elsewhere (what the older flags `--shadow-resolution` and `--hair quick` mean).
    pub soft_settings: grsh_engine::FrameSettings,
    /// The frame this session renders (`gr.frame_number()`) and the run's range.
    pub frame: crate::FrameInfo,
    /// Render only this tile of every image, to a tile file beside it (`--tile I/N`).
    pub tile: Option<grsh_engine::TileSpec>,
    /// `--sandbox`: safe libraries only, writes only in the script's folder (see
    /// `sandbox.rs`).
    pub sandbox: bool,
    /// `--time-limit`: seconds of Lua running before the script is stopped.
    pub time_limit: Option<f64>,
    /// Bytes the Lua state may allocate (strings, tables, closures); `None`: no limit.
    pub lua_memory_limit: Option<usize>,
}

impl SessionOptions {
    /// The `--era` flag that reproduces this setting in a child process.
    pub fn era_flag(&self) -> Vec<String> {
        match self.era {
            EraSetting::Auto => vec![],
            EraSetting::Forced(crate::Era::Legacy) => vec!["--era".into(), "legacy".into()],
            EraSetting::Forced(crate::Era::Modern) => vec!["--era".into(), "modern".into()],
        }
    }
}

impl Default for SessionOptions {
    fn default() -> Self {
        SessionOptions {
            era: EraSetting::Auto,
            quiet: false,
            size_override: None,
            verbose: false,
            settings: grsh_engine::FrameSettings::new(),
            soft_settings: grsh_engine::FrameSettings::new(),
            frame: crate::FrameInfo::default(),
            tile: None,
            sandbox: false,
            time_limit: None,
            lua_memory_limit: None,
        }
    }
}

/// One finished `gr.render`.
#[derive(Clone, Debug)]
pub struct RenderRecord {
    pub file: PathBuf,
    pub width: u32,
    pub height: u32,
    pub stats: RenderStats,
    /// Seconds for the whole call: flattening, building, tracing and writing the PNG.
    pub seconds: f64,
    /// Seconds per stage (shadow cube, ray tracing, hair lighting, sort, draw, write, ...).
    pub stages: Vec<(&'static str, f64)>,
}

/// What a script left behind.
#[derive(Debug, Default)]
pub struct RunOutcome {
    pub renders: Vec<RenderRecord>,
    /// The name of the node the script returned, if it returned one (A3 "puppet" scripts
    /// return their root instead of rendering).
    pub returned_node: Option<String>,
    /// The node itself, for [`Session::preview_node`].
    pub returned_root: Option<grsh_engine::NodeId>,
}

/// A script failed: the message already names the file and line.
#[derive(Debug, thiserror::Error)]
pub enum ScriptError {
    #[error("cannot read script {path}: {source}")]
    Unreadable { path: PathBuf, source: std::io::Error },
    #[error("{message}")]
    Lua { message: String, traceback: Option<String> },
    #[error("cannot set up the Lua state: {0}")]
    Setup(String),
}

/// Per-state data the `gr` functions reach through `Lua::app_data_mut`.
pub(crate) struct State {
    pub graph: SceneGraph,
    pub registry: Arc<Registry>,
    pub options: SessionOptions,
    pub era: EraTracker,
    pub script_dir: PathBuf,
    pub renders: Vec<RenderRecord>,
    /// Files this run read (the script, `require`d modules, OBJ meshes): outputs never
    /// overwrite them.
    pub inputs: Vec<PathBuf>,
}

/// A Lua state with the `gr` module loaded.
pub struct Session {
    lua: Lua,
}

impl Session {
    pub fn new(registry: Arc<Registry>, options: SessionOptions) -> Result<Session, ScriptError> {
        let lua =
            Lua::new_with(StdLib::ALL_SAFE, LuaOptions::default()).map_err(|e| ScriptError::Setup(e.to_string()))?;
        let memory_limit = options.lua_memory_limit;
        lua.set_app_data(State {
            graph: SceneGraph::new(),
            era: EraTracker::new(options.era),
            registry,
            options,
            script_dir: PathBuf::from("."),
            renders: Vec::new(),
            inputs: Vec::new(),
        });
        gr::register(&lua).map_err(|e| ScriptError::Setup(e.to_string()))?;
        let setup = || -> mlua::Result<()> {
            crate::sandbox::text_only(&lua)?;
            crate::sandbox::register(&lua, &lua.globals().get::<mlua::Table>("gr")?)?;
            if let Some(bytes) = memory_limit {
                lua.set_memory_limit(bytes)?;
            }
            Ok(())
        };
        setup().map_err(|e| ScriptError::Setup(e.to_string()))?;
        Ok(Session { lua })
    }

    /// Runs a script the way `lua` would: `arg[0]` is its path, `arg[1..]` and `...` the
    /// extra arguments. The script's folder goes on `package.path` so `require` finds its
    /// neighbours.
    pub fn run_file(&self, path: &Path, args: &[String]) -> Result<RunOutcome, ScriptError> {
        let source =
            std::fs::read(path).map_err(|source| ScriptError::Unreadable { path: path.to_path_buf(), source })?;
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        self.prepare(path, &dir, args).map_err(|e| ScriptError::Setup(e.to_string()))?;
        let (sandbox, time_limit) =
            self.lua.app_data_ref::<State>().map_or((false, None), |st| (st.options.sandbox, st.options.time_limit));
        if sandbox {
            crate::sandbox::confine(&self.lua, &dir).map_err(ScriptError::Setup)?;
        }
        if let Some(seconds) = time_limit {
            crate::sandbox::limit_time(&self.lua, seconds).map_err(ScriptError::Setup)?;
        }
        if let Some(mut st) = self.lua.app_data_mut::<State>() {
            st.script_dir = dir;
            st.inputs.push(path.to_path_buf());
        }
        let argv: Vec<Value> = args
            .iter()
            .map(|a| self.lua.create_string(a).map(Value::String))
            .collect::<mlua::Result<_>>()
            .map_err(|e| ScriptError::Setup(e.to_string()))?;
        // Skip a `#!` line like the lua interpreter does; keep the line count by leaving
        // the newline in place.
        let body: &[u8] = if source.starts_with(b"#") {
            let end = source.iter().position(|&b| b == b'\n').unwrap_or(source.len());
            &source[end..]
        } else {
            &source
        };
        // Lua's bytecode loader trusts its input (mutated bytecode crashes), so scripts are
        // text only; Lua tells a binary chunk by its first byte, ESC.
        if body.first() == Some(&0x1b) {
            return Err(ScriptError::Lua {
                message: format!(
                    "{}: binary (precompiled) Lua chunks are refused; grsh runs Lua source text only",
                    path.display()
                ),
                traceback: None,
            });
        }
        let result = self
            .lua
            .load(body)
            .set_mode(mlua::chunk::ChunkMode::Text)
            .set_name(format!("@{}", path.display()))
            .call::<MultiValue>(MultiValue::from_iter(argv));
        let returned = result.map_err(lua_error)?;
        let mut outcome = RunOutcome::default();
        if let Some(Value::UserData(u)) = returned.iter().next() {
            if let Ok(node) = u.borrow::<gr::NodeRef>() {
                let st = self.lua.app_data_ref::<State>();
                outcome.returned_node = st.map(|s| s.graph.node(node.0).name.clone());
                outcome.returned_root = Some(node.0);
            }
        }
        if let Some(mut st) = self.lua.app_data_mut::<State>() {
            outcome.renders = std::mem::take(&mut st.renders);
        }
        Ok(outcome)
    }

    fn prepare(&self, path: &Path, dir: &Path, args: &[String]) -> mlua::Result<()> {
        let globals = self.lua.globals();
        let package: mlua::Table = globals.get("package")?;
        let old: String = package.get("path")?;
        let d = dir.display();
        package.set("path", format!("{d}/?.lua;{d}/?/init.lua;{old}"))?;
        let arg = self.lua.create_table()?;
        arg.set(0, path.display().to_string())?;
        for (i, a) in args.iter().enumerate() {
            arg.set(i + 1, a.as_str())?;
        }
        arg.set(-1, "grsh")?;
        globals.set("arg", arg)?;
        Ok(())
    }

    /// Previews the scene below `root` into `file` with the GL preview renderer, from a
    /// camera that frames its bounds (A3 "puppet" scripts return their root and never
    /// call `gr.render`): looking down −z from in front, one light above the eye.
    pub fn preview_node(
        &self,
        root: grsh_engine::NodeId,
        file: &Path,
        width: u32,
        height: u32,
    ) -> Result<(), ScriptError> {
        let setup = |e: String| ScriptError::Setup(e);
        let bounds = {
            let mut st = self.lua.app_data_mut::<State>().ok_or_else(|| setup("no session state".into()))?;
            let (era, _) = st.era.decide();
            let flat = st.graph.flatten(root, era.order()).map_err(|e| setup(e.to_string()))?;
            let mut b = grsh_engine::Aabb::EMPTY;
            for inst in &flat.instances {
                let g = flat.prototypes[inst.prototype].geometry().map_err(|e| setup(e.to_string()))?;
                let gb = g.bounds();
                if gb.is_empty() {
                    continue;
                }
                for k in 0..8 {
                    let c = grsh_engine::glam::DVec3::new(
                        if k & 1 == 0 { gb.min.x } else { gb.max.x } as f64,
                        if k & 2 == 0 { gb.min.y } else { gb.max.y } as f64,
                        if k & 4 == 0 { gb.min.z } else { gb.max.z } as f64,
                    );
                    b = b.include(inst.world_from_object.transform_point3(c).as_vec3());
                }
            }
            b
        };
        let (centre, radius) = if bounds.is_empty() {
            (grsh_engine::glam::Vec3::ZERO, 1.0)
        } else {
            ((bounds.min + bounds.max) * 0.5, ((bounds.max - bounds.min).length() * 0.5).max(1e-3))
        };
        let fov = 40.0f32;
        let distance = radius / (fov.to_radians() * 0.5).sin() * 1.05;
        let eye = centre + grsh_engine::glam::Vec3::new(0.0, 0.0, distance);
        let light_pos = eye + grsh_engine::glam::Vec3::new(radius, 2.0 * radius, 0.0);
        let lua = &self.lua;
        let run = || -> mlua::Result<()> {
            let gr: mlua::Table = lua.globals().get("gr")?;
            let preview: mlua::Function = gr.get("preview")?;
            let light: mlua::Function = gr.get("light")?;
            let triple = |v: grsh_engine::glam::Vec3| lua.create_sequence_from([v.x as f64, v.y as f64, v.z as f64]);
            let l: Value = light.call((
                triple(light_pos)?,
                lua.create_sequence_from([0.9, 0.9, 0.9])?,
                lua.create_sequence_from([1.0, 0.0, 0.0])?,
            ))?;
            preview.call::<()>((
                gr::NodeRef(root),
                file.display().to_string(),
                width,
                height,
                triple(eye)?,
                lua.create_sequence_from([0.0, 0.0, -1.0])?,
                lua.create_sequence_from([0.0, 1.0, 0.0])?,
                fov,
                lua.create_sequence_from([0.3, 0.3, 0.3])?,
                lua.create_sequence_from([l])?,
            ))
        };
        run().map_err(lua_error)
    }

    /// The options the session was made with.
    pub fn options(&self) -> SessionOptions {
        self.lua.app_data_ref::<State>().map(|st| st.options.clone()).unwrap_or_default()
    }

    /// The renders finished since the script's run returned (a preview of its root).
    pub fn take_renders(&self) -> Vec<RenderRecord> {
        self.lua.app_data_mut::<State>().map(|mut st| std::mem::take(&mut st.renders)).unwrap_or_default()
    }

    /// The Lua state, for embedding programs that add their own modules.
    pub fn lua(&self) -> &Lua {
        &self.lua
    }
}

/// Turns an mlua error into a message that starts with `file:line:` and a traceback.
fn lua_error(e: mlua::Error) -> ScriptError {
    let mut traceback = None;
    let mut cur = &e;
    loop {
        match cur {
            mlua::Error::CallbackError { traceback: tb, cause } => {
                traceback.get_or_insert_with(|| tb.clone());
                cur = cause;
            }
            mlua::Error::WithContext { cause, .. } => cur = cause,
            _ => break,
        }
    }
    let message = match cur {
        mlua::Error::SyntaxError { message, .. } => format!("syntax error: {message}"),
        mlua::Error::RuntimeError(m) => {
            // Runtime errors raised by Lua carry their own traceback after the message.
            if let Some((msg, tb)) = m.split_once("\nstack traceback:") {
                traceback.get_or_insert_with(|| format!("stack traceback:{tb}"));
                msg.to_string()
            } else {
                m.clone()
            }
        }
        mlua::Error::MemoryError(m) => format!(
            "out of memory: {m} (the script's Lua data reached the memory budget of {}; see --memory-limit)",
            grsh_engine::budget::human(grsh_engine::budget::limit() as f64)
        ),
        other => other.to_string(),
    };
    let message = locate_from_traceback(message, traceback.as_deref());
    ScriptError::Lua { message, traceback }
}

/// Errors mlua raises itself (a method called with a dot, an argument that does not
/// convert) carry no position; the first script frame of the traceback says where, and
/// goes in front as `file:line:` like every other error's.
fn locate_from_traceback(message: String, traceback: Option<&str>) -> String {
    let has_location = message.split_once(": ").is_some_and(|(head, _)| {
        head.rsplit_once(':').is_some_and(|(file, line)| !file.is_empty() && line.parse::<u32>().is_ok())
    });
    let Some(tb) = traceback.filter(|_| !has_location) else { return message };
    let frame = tb.lines().map(str::trim).find_map(|l| {
        let (file, rest) = l.split_once(':')?;
        let (line, _) = rest.split_once(':')?;
        (file != "[C]" && !file.starts_with("__mlua") && line.parse::<u32>().is_ok()).then(|| format!("{file}:{line}"))
    });
    let Some(at) = frame else { return message };
    let hint = if message.contains("bad argument `self`") {
        " (a method is called with a colon: node:translate(...), not node.translate(...))"
    } else {
        ""
    };
    format!("{at}: {message}{hint}")
}
