//! Argument checking for `gr` functions: one place that turns Lua values into typed
//! values and, when it cannot, says which function, which argument, what was expected and
//! what was given, prefixed with the script's file and line.

use grsh_engine::glam::DVec3;
use mlua::{Lua, MultiValue, Value};

/// `file:line` of the Lua code that called the running Rust function.
pub fn caller_location(lua: &Lua) -> String {
    // Level 0 is the Rust function itself; the first level with a current line is the
    // Lua code that called it (it may be deeper when called through a metamethod).
    for level in 1..8 {
        let found = lua.inspect_stack(level, |d| {
            let line = d.current_line()?;
            let src = d.source().short_src.map(|s| s.into_owned())?;
            // mlua dispatches userdata `__index` through a helper chunk of its own; the
            // script's line is further up.
            if src.starts_with("__mlua") {
                return None;
            }
            Some(format!("{src}:{line}"))
        });
        match found {
            Some(Some(loc)) => return loc,
            Some(None) => continue,
            None => break,
        }
    }
    "?".to_string()
}

/// A Lua runtime error located at the caller.
pub fn located(lua: &Lua, message: impl std::fmt::Display) -> mlua::Error {
    mlua::Error::RuntimeError(format!("{}: {message}", caller_location(lua)))
}

/// A short description of a value for messages: its type, and the value when small.
pub fn describe(v: &Value) -> String {
    match v {
        Value::Nil => "nil".into(),
        Value::Boolean(b) => format!("boolean {b}"),
        Value::Integer(i) => format!("number {i}"),
        // Lua's own `%.14g` style, so 1e300 is not printed as 301 digits.
        Value::Number(n) if n.is_finite() && (n.abs() >= 1e15 || (*n != 0.0 && n.abs() < 1e-5)) => {
            format!("number {n:e}")
        }
        Value::Number(n) => format!("number {n}"),
        Value::String(s) => {
            let s = s.to_string_lossy();
            if s.chars().count() > 40 {
                format!("string \"{}...\"", s.chars().take(40).collect::<String>())
            } else {
                format!("string \"{s}\"")
            }
        }
        Value::Table(t) => format!("a table with {} array entries", t.raw_len()),
        Value::UserData(u) => {
            if u.is::<crate::gr::NodeRef>() {
                "a node".into()
            } else if u.is::<crate::gr::LuaMaterial>() {
                "a material".into()
            } else if u.is::<crate::gr::LuaLight>() {
                "a light".into()
            } else {
                "userdata".into()
            }
        }
        other => other.type_name().to_string(),
    }
}

/// The arguments of one call of a `gr` function, with what each is called.
pub struct Args<'a> {
    lua: &'a Lua,
    func: &'a str,
    names: &'a [&'a str],
    values: Vec<Value>,
}

impl<'a> Args<'a> {
    /// Checks the argument count: `names.len()` arguments, all required.
    pub fn exact(lua: &'a Lua, func: &'a str, names: &'a [&'a str], values: MultiValue) -> mlua::Result<Args<'a>> {
        Args::between(lua, func, names, names.len(), values)
    }

    /// Checks the argument count: between `min` and `names.len()`.
    pub fn between(
        lua: &'a Lua,
        func: &'a str,
        names: &'a [&'a str],
        min: usize,
        values: MultiValue,
    ) -> mlua::Result<Args<'a>> {
        let values: Vec<Value> = values.into_iter().collect();
        let n = values.len();
        if n < min || n > names.len() {
            let expected = if min == names.len() {
                format!("{min} argument{}", if min == 1 { "" } else { "s" })
            } else {
                format!("{min} to {} arguments", names.len())
            };
            return Err(located(lua, format!("{func} expects {expected} ({}), got {n}", names.join(", "))));
        }
        Ok(Args { lua, func, names, values })
    }

    pub fn value(&self, i: usize) -> &Value {
        self.values.get(i).unwrap_or(&Value::Nil)
    }

    /// An error about argument `i` (0-based).
    pub fn bad(&self, i: usize, expected: &str) -> mlua::Error {
        located(
            self.lua,
            format!(
                "{}: argument {} ({}) must be {expected}, got {}",
                self.func,
                i + 1,
                self.names[i],
                describe(self.value(i))
            ),
        )
    }

    pub fn string(&self, i: usize) -> mlua::Result<String> {
        match self.value(i) {
            Value::String(s) => Ok(s.to_string_lossy()),
            _ => Err(self.bad(i, "a string")),
        }
    }

    /// A file name, byte for byte: a Lua string need not be UTF-8, and neither need a
    /// file's name (`gr.mesh('m', 'bad\255.obj')` must open that file).
    pub fn path(&self, i: usize) -> mlua::Result<std::path::PathBuf> {
        use std::os::unix::ffi::OsStrExt;
        match self.value(i) {
            Value::String(s) => Ok(std::path::PathBuf::from(std::ffi::OsStr::from_bytes(&s.as_bytes()))),
            _ => Err(self.bad(i, "a string")),
        }
    }

    pub fn number(&self, i: usize) -> mlua::Result<f64> {
        match as_number(self.value(i)) {
            Some(x) => representable(x).map_err(|what| self.bad(i, &what)),
            None => Err(self.bad(i, "a number")),
        }
    }

    /// A whole number of at least 1.
    pub fn count(&self, i: usize) -> mlua::Result<u32> {
        match as_number(self.value(i)) {
            Some(x) if x >= 1.0 && x.fract() == 0.0 && x <= u32::MAX as f64 => Ok(x as u32),
            _ => Err(self.bad(i, "a whole number of at least 1")),
        }
    }

    pub fn triple(&self, i: usize) -> mlua::Result<DVec3> {
        triple(self.value(i)).map_err(|what| self.bad(i, &what))
    }
}

/// The largest magnitude a number from a script may have: geometry, colours, falloffs
/// and strands are computed in single precision, where anything larger is infinite (and
/// then NaN: black pixels, NaN strands).
pub const NUMBER_LIMIT: f64 = f32::MAX as f64;

/// `x` if it is finite and fits single precision; otherwise what it must be, for a
/// message. Every number a script gives `gr` passes through here.
pub fn representable(x: f64) -> Result<f64, String> {
    if !x.is_finite() {
        Err("a finite number".into())
    } else if x.abs() > NUMBER_LIMIT {
        Err(format!("a number of size at most {NUMBER_LIMIT:.3e} (grsh computes in single precision), not {x:e}"))
    } else {
        Ok(x)
    }
}

pub fn as_number(v: &Value) -> Option<f64> {
    match v {
        Value::Integer(i) => Some(*i as f64),
        Value::Number(n) => Some(*n),
        _ => None,
    }
}

/// A table of exactly three finite numbers; the error says what was wrong.
pub fn triple(v: &Value) -> Result<DVec3, String> {
    const WHAT: &str = "a table of three numbers {x, y, z}";
    let Value::Table(t) = v else { return Err(WHAT.into()) };
    let n = t.raw_len();
    if n != 3 {
        return Err(format!("{WHAT} (this table has {n})"));
    }
    let mut out = [0.0; 3];
    for (k, slot) in out.iter_mut().enumerate() {
        let e: Value = t.raw_get(k + 1).unwrap_or(Value::Nil);
        match as_number(&e) {
            Some(x) if x.is_finite() && x.abs() <= NUMBER_LIMIT => *slot = x,
            Some(x) if x.is_finite() => {
                return Err(format!(
                    "{WHAT} of size at most {NUMBER_LIMIT:.3e} (grsh computes in single precision; entry {} is {x:e})",
                    k + 1
                ))
            }
            Some(x) => return Err(format!("{WHAT} of finite numbers (entry {} is {x})", k + 1)),
            None => return Err(format!("{WHAT} (entry {} is {})", k + 1, describe(&e))),
        }
    }
    Ok(DVec3::from_array(out))
}
