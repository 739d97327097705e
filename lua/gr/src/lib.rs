//! The `gr` Lua module and the [`Session`] that owns the Lua state.
//!
//! This is the composition layer: it turns a script's calls into engine values (nodes,
//! materials, lights, primitives from registered plugins) and plans every render as an
//! engine frame pipeline (`grsh_engine::pipeline`) from a preset, the call's options
//! table and the command line's settings. It names no plugin; the shell hands it a filled
//! [`grsh_engine::Registry`]. Strings stop here: every argument is checked once into a
//! typed value, and every error names the script's file and line.
//!
//! The API contract is `LUA-API.md` (the CS488 A4 layer, both eras) plus, for each
//! registered primitive factory, `gr.<type_name>(name, {params})`.

mod animation;
mod args;
mod curves;
mod era;
mod field;
mod frame;
mod gr;
mod hair;
mod mesh;
mod node;
mod progress;
mod sandbox;
mod session;

pub use animation::{expand_frame_pattern, FrameInfo};
pub use era::{Era, EraSetting};
pub use frame::{plan as frame_plan, Frame, FrameMode, LuaFrame, LuaImage, Rendered};
pub use gr::{frame_write_options, image_options, inputs, DEFAULT_PREVIEW_DENSITY};
pub use session::{RenderRecord, RunOutcome, ScriptError, Session, SessionOptions};
