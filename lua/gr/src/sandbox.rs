//! Running scripts one does not trust: text-only chunks (always), `--sandbox`, and
//! `--time-limit`.
//!
//! - **Text only, in every mode.** [`text_only`] wraps `load`, `loadfile`, `dofile` and
//!   `require`'s Lua searcher so that binary (precompiled) chunks are refused with an
//!   error naming the chunk or file; the script itself is loaded as text by the session.
//!   Lua's bytecode loader does not check its input, and mutated bytecode crashes.
//! - **The sandbox** ([`confine`]): only the safe standard libraries (mlua's safe mode
//!   already leaves out `debug`, `package.loadlib` and C modules); no `io`; `os` keeps
//!   only `time`, `clock` and `date`; `loadfile` and `dofile` are gone and `require`
//!   looks only in the script's folder; every file grsh writes must lie inside the
//!   output folder (the script's folder, enforced by the engine's writer after
//!   following links). `gr.sandboxed()` says whether it is on. Assets (OBJ meshes,
//!   curves, textures) are still read through `gr`.
//! - **The time limit** ([`limit_time`]): a count hook, every [`HOOK_EVERY`] virtual
//!   machine instructions, compares the clock with a deadline and raises an error naming
//!   the running function and the limit. It is a plain Lua string error raised from a C
//!   hook, so it passes through the field functions' raw `lua_pcall` like any other
//!   error. Lua code can catch it with `pcall`, and C functions (a huge `string.rep`)
//!   run without hooks, so the `grsh` binary adds a watchdog that ends the process a
//!   little after the deadline.

use std::ffi::{c_int, CStr, CString};
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;
use std::time::Instant;

use mlua::{ffi, Lua, Table};

/// Instructions between two looks at the clock: often enough to stop within
/// milliseconds, rarely enough to cost nothing measurable.
pub const HOOK_EVERY: c_int = 10_000;

/// Makes every way of loading Lua code refuse binary chunks.
pub(crate) fn text_only(lua: &Lua) -> mlua::Result<()> {
    lua.load(include_str!("text_only.lua")).set_name("=[grsh text-only loaders]").exec()
}

/// Whether `gr.sandboxed()` says true; set by [`confine`].
struct Sandboxed(bool);

/// Registers `gr.sandboxed()`.
pub(crate) fn register(lua: &Lua, gr: &Table) -> mlua::Result<()> {
    lua.set_app_data(Sandboxed(false));
    gr.raw_set("sandboxed", lua.create_function(|lua, ()| Ok(lua.app_data_ref::<Sandboxed>().is_some_and(|s| s.0)))?)
}

/// Puts the state in the sandbox: see the module docs. `dir` is the script's folder,
/// the only place `require` reads and grsh writes.
pub(crate) fn confine(lua: &Lua, dir: &Path) -> Result<(), String> {
    grsh_engine::output::restrict_to_folder(dir).map_err(|e| e.to_string())?;
    let setup = || -> mlua::Result<()> {
        let g = lua.globals();
        let loaded: Table = g.get::<Table>("package")?.get("loaded")?;
        g.raw_set("io", mlua::Nil)?;
        loaded.raw_set("io", mlua::Nil)?;
        let old_os: Table = g.get("os")?;
        let os = lua.create_table()?;
        for key in ["time", "clock", "date"] {
            os.raw_set(key, old_os.raw_get::<mlua::Value>(key)?)?;
        }
        g.raw_set("os", os.clone())?;
        loaded.raw_set("os", os)?;
        for key in ["loadfile", "dofile"] {
            let message = format!("{key} is not available in --sandbox; require a module beside the script instead");
            g.raw_set(
                key,
                lua.create_function(move |lua, _: mlua::MultiValue| -> mlua::Result<()> {
                    Err(crate::args::located(lua, &message))
                })?,
            )?;
        }
        let package: Table = g.get("package")?;
        package.raw_set(
            "loadlib",
            lua.create_function(|lua, _: mlua::MultiValue| -> mlua::Result<()> {
                Err(crate::args::located(lua, "package.loadlib is not available in --sandbox"))
            })?,
        )?;
        let d = dir.display();
        package.raw_set("path", format!("{d}/?.lua;{d}/?/init.lua"))?;
        package.raw_set("cpath", "")?;
        if let Some(mut s) = lua.app_data_mut::<Sandboxed>() {
            s.0 = true;
        }
        Ok(())
    };
    setup().map_err(|e| format!("cannot set up the sandbox: {e}"))
}

/// The deadline, as nanoseconds after [`epoch`], and the limit in seconds for messages.
/// Process-wide, as the hook is a plain C function; 0 means none.
static DEADLINE_NANOS: AtomicU64 = AtomicU64::new(0);
static LIMIT_MILLIS: AtomicU64 = AtomicU64::new(0);

fn epoch() -> Instant {
    static EPOCH: OnceLock<Instant> = OnceLock::new();
    *EPOCH.get_or_init(Instant::now)
}

/// Stops Lua code (the script, and the field functions it passes to `gr`) once
/// `seconds` have passed from now, with an error naming the function and the limit.
pub(crate) fn limit_time(lua: &Lua, seconds: f64) -> Result<(), String> {
    let start = epoch().elapsed();
    let deadline = start + std::time::Duration::from_secs_f64(seconds);
    DEADLINE_NANOS.store(u64::try_from(deadline.as_nanos()).unwrap_or(u64::MAX).max(1), Ordering::Relaxed);
    LIMIT_MILLIS.store((seconds * 1000.0).round() as u64, Ordering::Relaxed);
    // SAFETY: sets a count hook on the main thread's state; coroutines created later copy
    // it (lua_newthread). The hook only reads atomics and raises a string error.
    unsafe {
        lua.exec_raw::<()>((), |state| {
            ffi::lua_sethook(state, Some(time_hook), ffi::LUA_MASKCOUNT, HOOK_EVERY);
        })
    }
    .map_err(|e| format!("cannot set the time limit: {e}"))
}

unsafe extern "C-unwind" fn time_hook(state: *mut ffi::lua_State, ar: *mut ffi::lua_Debug) {
    let deadline = DEADLINE_NANOS.load(Ordering::Relaxed);
    if deadline == 0 || (epoch().elapsed().as_nanos() as u64) < deadline {
        return;
    }
    // SAFETY: `ar` is the hook's activation record; lua_getinfo fills it for the running
    // function. The message is copied into Lua before `lua_error`, and no Rust value
    // that needs dropping is alive when it unwinds (longjmp) out of this frame.
    unsafe {
        let message = {
            ffi::lua_getinfo(state, c"nSl".as_ptr(), ar);
            let text = time_message(&*ar, LIMIT_MILLIS.load(Ordering::Relaxed));
            CString::new(text).unwrap_or_default()
        };
        ffi::lua_pushstring(state, message.as_ptr());
        drop(message);
        ffi::lua_error(state);
    }
}

/// "scene.lua:3: the script ran past its time limit of 2 s (--time-limit) in function
/// `spin` (defined at scene.lua:1)".
fn time_message(ar: &ffi::lua_Debug, limit_millis: u64) -> String {
    let text = |p: *const std::ffi::c_char| {
        // SAFETY: lua_getinfo's strings are NUL-terminated and live during the hook.
        (!p.is_null()).then(|| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
    };
    // SAFETY: short_src is a NUL-terminated buffer inside `ar`.
    let src = unsafe { CStr::from_ptr(ar.short_src.as_ptr()) }.to_string_lossy().into_owned();
    let what = text(ar.what).unwrap_or_default();
    let function = match text(ar.name) {
        Some(name) => format!("function `{name}` (defined at {src}:{})", ar.linedefined),
        None if what == "main" => "the main chunk".to_string(),
        None => format!("the function defined at {src}:{}", ar.linedefined),
    };
    let limit = limit_millis as f64 / 1000.0;
    format!("{src}:{}: the script ran past its time limit of {limit} s (--time-limit) in {function}", ar.currentline)
}
