//! Lua functions as [`ScriptFunction`]s, for plugin parameters such as hair's length,
//! force field and clipping planes.
//!
//! The per-joint force call is the hot path of hair growth (50,000 strands × 16 joints),
//! so [`LuaField::call_rows`] does not go through mlua's general call machinery per row:
//! it runs one protected raw loop that pushes the numbers, calls the function with a
//! traceback handler, and reads the results straight off the stack. The function's
//! signature is the seed's, unchanged; only the crossing between Rust and Lua is batched.

use std::ffi::{c_int, CStr};

use grsh_engine::{FieldError, Returns, ScriptFunction};
use mlua::{ffi, Function, Lua, MultiValue, Value};

use crate::args::{describe, triple};

/// A Lua function called by a plugin.
pub struct LuaField {
    lua: Lua,
    func: Function,
    name: String,
}

impl LuaField {
    /// `label` names it in messages: the global's name when the script passed one, else
    /// where the function was defined.
    pub fn new(lua: &Lua, func: Function, label: Option<String>) -> LuaField {
        let info = func.info();
        let at = match (&info.short_src, info.line_defined) {
            (Some(src), Some(line)) => format!("{src}:{line}"),
            _ => "?".into(),
        };
        // A function passed by value has no name of its own; if a global holds it, that
        // global's name is what the script's author calls it.
        let global_name = || {
            lua.globals().pairs::<Value, Value>().filter_map(|kv| kv.ok()).find_map(|(k, v)| match (k, v) {
                (Value::String(k), Value::Function(g)) if g == func => Some(k.to_string_lossy()),
                _ => None,
            })
        };
        let name = match label.or_else(global_name).or(info.name) {
            Some(n) => format!("`{n}` (defined at {at})"),
            None => format!("(anonymous, defined at {at})"),
        };
        LuaField { lua: lua.clone(), func, name }
    }
}

impl ScriptFunction for LuaField {
    fn describe(&self) -> String {
        self.name.clone()
    }

    fn call(&self, args: &[f64], returns: Returns, out: &mut Vec<f64>) -> Result<(), FieldError> {
        let argv: MultiValue = args.iter().map(|&x| Value::Number(x)).collect();
        match self.func.call::<MultiValue>(argv) {
            Ok(values) => convert(&values, returns, out),
            Err(e) => Err(raised(&e)),
        }
    }

    fn call_rows(
        &self,
        args: &[f64],
        arity: usize,
        returns: Returns,
        out: &mut Vec<f64>,
    ) -> Result<(), (usize, FieldError)> {
        if returns == Returns::Planes || arity == 0 {
            // Lists of planes have no fixed size: take the general path.
            return grsh_engine::script::call_each_row(self, args, arity, returns, out);
        }
        let rows = args.len() / arity;
        out.reserve(rows * if returns == Returns::Vector { 3 } else { 1 });
        let mut failure: Option<(usize, FieldError)> = None;
        // SAFETY: the closure runs inside mlua's protected call with the function at
        // stack index 1; it keeps the stack balanced (resetting it to 2 after every row),
        // checks stack space before pushing, and only uses non-raising API functions
        // outside `lua_pcall`, so no Lua error unwinds through Rust frames.
        let result = unsafe {
            self.lua.exec_raw::<()>(self.func.clone(), |state| {
                if ffi::lua_checkstack(state, arity as c_int + 8) == 0 {
                    failure = Some((0, FieldError { message: "the Lua stack is full".into(), traceback: None }));
                    return;
                }
                ffi::lua_pushcfunction(state, traceback_handler);
                for (row, a) in args.chunks_exact(arity).enumerate() {
                    ffi::lua_pushvalue(state, 1);
                    for &x in a {
                        ffi::lua_pushnumber(state, x);
                    }
                    if ffi::lua_pcall(state, arity as c_int, 3, 2) != ffi::LUA_OK {
                        let text = to_string(state, -1);
                        let (message, traceback) = split_traceback(&text);
                        failure = Some((row, FieldError { message: format!("raised an error: {message}"), traceback }));
                        ffi::lua_settop(state, 2);
                        return;
                    }
                    if let Err(e) = read_results(state, returns, out) {
                        failure = Some((row, e));
                        ffi::lua_settop(state, 2);
                        return;
                    }
                    ffi::lua_settop(state, 2);
                }
                ffi::lua_settop(state, 1);
            })
        };
        if let Err(e) = result {
            return Err((0, raised(&e)));
        }
        failure.map_or(Ok(()), Err)
    }
}

/// Message handler: appends a traceback to the error, as the `lua` interpreter does.
unsafe extern "C-unwind" fn traceback_handler(state: *mut ffi::lua_State) -> c_int {
    // SAFETY: called by Lua as a message handler with the error object at index 1.
    unsafe {
        let msg = ffi::lua_tolstring(state, 1, std::ptr::null_mut());
        if msg.is_null() {
            ffi::lua_pushstring(state, c"(error object is not a string)".as_ptr());
            ffi::luaL_traceback(state, state, ffi::lua_tolstring(state, -1, std::ptr::null_mut()), 1);
        } else {
            ffi::luaL_traceback(state, state, msg, 1);
        }
        1
    }
}

unsafe fn to_string(state: *mut ffi::lua_State, idx: c_int) -> String {
    // SAFETY: `lua_tolstring` on a valid index; a null result means "not a string".
    unsafe {
        let p = ffi::lua_tolstring(state, idx, std::ptr::null_mut());
        if p.is_null() {
            "(error object is not a string)".into()
        } else {
            CStr::from_ptr(p).to_string_lossy().into_owned()
        }
    }
}

fn split_traceback(text: &str) -> (String, Option<String>) {
    match text.split_once("\nstack traceback:") {
        Some((m, tb)) => (m.to_string(), Some(format!("stack traceback:{tb}"))),
        None => (text.to_string(), None),
    }
}

/// Describes the value at `idx` for messages, like [`describe`] does for mlua values.
unsafe fn describe_raw(state: *mut ffi::lua_State, idx: c_int) -> String {
    // SAFETY: only type queries and non-raising conversions on a valid index.
    unsafe {
        match ffi::lua_type(state, idx) {
            ffi::LUA_TNIL | ffi::LUA_TNONE => "nil".into(),
            ffi::LUA_TNUMBER => {
                crate::args::describe(&mlua::Value::Number(ffi::lua_tonumberx(state, idx, std::ptr::null_mut())))
            }
            ffi::LUA_TBOOLEAN => format!("boolean {}", ffi::lua_toboolean(state, idx) != 0),
            ffi::LUA_TSTRING => {
                // Only the start of a long string goes into the message (a function that
                // returned 100 MB of text must not print it).
                let mut len = 0usize;
                let p = ffi::lua_tolstring(state, idx, &mut len);
                let bytes = std::slice::from_raw_parts(p.cast::<u8>(), len.min(160));
                let text: String = String::from_utf8_lossy(bytes).chars().take(40).collect();
                let more = if len > text.len() { "..." } else { "" };
                format!("string \"{text}{more}\" ({len} bytes)")
            }
            ffi::LUA_TTABLE => format!("a table with {} array entries", ffi::lua_rawlen(state, idx)),
            t => CStr::from_ptr(ffi::lua_typename(state, t)).to_string_lossy().into_owned(),
        }
    }
}

/// A finite number at `idx`, or a description of what is there.
unsafe fn number_at(state: *mut ffi::lua_State, idx: c_int) -> Result<f64, String> {
    // SAFETY: see `describe_raw`.
    unsafe {
        if ffi::lua_type(state, idx) == ffi::LUA_TNUMBER {
            let x = ffi::lua_tonumberx(state, idx, std::ptr::null_mut());
            if x.is_finite() {
                return Ok(x);
            }
        }
        Err(describe_raw(state, idx))
    }
}

/// Reads one call's results (three slots at the top of the stack).
unsafe fn read_results(state: *mut ffi::lua_State, returns: Returns, out: &mut Vec<f64>) -> Result<(), FieldError> {
    let bad = |got: String| FieldError { message: format!("returned {got}; expected {returns}"), traceback: None };
    // SAFETY: the three results of `lua_pcall(.., 3, ..)` are at -3, -2, -1.
    unsafe {
        match returns {
            Returns::Number => {
                out.push(number_at(state, -3).map_err(bad)?);
            }
            Returns::Vector => {
                if ffi::lua_type(state, -3) == ffi::LUA_TTABLE {
                    let n = ffi::lua_rawlen(state, -3);
                    if n != 3 {
                        return Err(bad(format!("a table with {n} array entries")));
                    }
                    for k in 1..=3 {
                        // Each value is popped before the next read, so the table stays at -3.
                        ffi::lua_rawgeti(state, -3, k);
                        let v = number_at(state, -1);
                        ffi::lua_settop(state, -2);
                        out.push(v.map_err(|got| bad(format!("a table whose entry {k} is {got}")))?);
                    }
                } else {
                    for idx in [-3, -2, -1] {
                        let v = number_at(state, idx).map_err(|got| {
                            if idx == -3 {
                                bad(got)
                            } else {
                                bad(format!("{} value(s) and then {got}", idx + 4))
                            }
                        })?;
                        out.push(v);
                    }
                }
            }
            Returns::Planes => unreachable!("planes take the general path"),
        }
    }
    Ok(())
}

/// A constant list of planes given directly in a parameter table.
pub fn planes_constant(v: &Value) -> Result<Vec<[grsh_engine::glam::DVec3; 2]>, String> {
    let mut flat = Vec::new();
    convert(&MultiValue::from_iter([v.clone()]), Returns::Planes, &mut flat)
        .map_err(|e| e.message.replacen("returned ", "", 1))?;
    Ok(flat
        .chunks_exact(6)
        .map(|c| [grsh_engine::glam::DVec3::new(c[0], c[1], c[2]), grsh_engine::glam::DVec3::new(c[3], c[4], c[5])])
        .collect())
}

/// The general (mlua) conversion of a function's results.
fn convert(values: &MultiValue, returns: Returns, out: &mut Vec<f64>) -> Result<(), FieldError> {
    let bad = |got: String| FieldError { message: format!("returned {got}; expected {returns}"), traceback: None };
    let first = values.front().cloned().unwrap_or(Value::Nil);
    let finite = |v: &Value| match v {
        Value::Integer(i) => Some(*i as f64),
        Value::Number(x) if x.is_finite() => Some(*x),
        _ => None,
    };
    match returns {
        Returns::Number => out.push(finite(&first).ok_or_else(|| bad(describe(&first)))?),
        Returns::Vector => {
            if let Value::Table(_) = first {
                let v = triple(&first).map_err(|w| bad(format!("{} (not {w})", describe(&first))))?;
                out.extend(v.to_array());
            } else {
                for (k, v) in values.iter().take(3).chain(std::iter::repeat(&Value::Nil)).take(3).enumerate() {
                    out.push(finite(v).ok_or_else(|| {
                        if k == 0 {
                            bad(describe(v))
                        } else {
                            bad(format!("{k} value(s) and then {}", describe(v)))
                        }
                    })?);
                }
            }
        }
        Returns::Planes => {
            let Value::Table(list) = &first else { return Err(bad(describe(&first))) };
            for i in 1..=list.raw_len() {
                let plane: Value = list.raw_get(i).unwrap_or(Value::Nil);
                let Value::Table(pt) = &plane else {
                    return Err(bad(format!("a list whose plane {i} is {}", describe(&plane))));
                };
                let (p, n) =
                    (pt.raw_get::<Value>(1).unwrap_or(Value::Nil), pt.raw_get::<Value>(2).unwrap_or(Value::Nil));
                let p = triple(&p).map_err(|w| bad(format!("a list whose plane {i} has a point that is not {w}")))?;
                let n = triple(&n).map_err(|w| bad(format!("a list whose plane {i} has a normal that is not {w}")))?;
                if n.length_squared() == 0.0 {
                    return Err(bad(format!("a list whose plane {i} has the zero vector as its normal")));
                }
                out.extend(p.to_array());
                out.extend(n.to_array());
            }
        }
    }
    Ok(())
}

/// A Lua error raised inside a field function, as a [`FieldError`].
fn raised(e: &mlua::Error) -> FieldError {
    let mut cur = e;
    let mut traceback = None;
    while let mlua::Error::CallbackError { cause, traceback: tb } = cur {
        traceback.get_or_insert_with(|| tb.clone());
        cur = cause;
    }
    let text = match cur {
        mlua::Error::RuntimeError(m) => m.clone(),
        other => other.to_string(),
    };
    let (message, tb) = split_traceback(&text);
    FieldError { message: format!("raised an error: {message}"), traceback: tb.or(traceback) }
}
