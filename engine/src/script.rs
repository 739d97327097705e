//! Functions a scene script supplies to a plugin (hair's length, force field and clipping
//! planes), seen through a language-neutral interface.
//!
//! The engine knows no Lua: the shell wraps each script function in a [`ScriptFunction`]
//! that converts numbers in and checked numbers out. Plugins call it with plain `f64`
//! arguments and say what shape of result they expect; the wrapper turns a bad return
//! (nil, the wrong type, a wrong-size table, NaN or infinity, a raised error) into a
//! [`FieldError`] that says what came back, and the plugin adds which function and which
//! follicle it was.

use std::fmt;
use std::rc::Rc;

/// The shape of a script function's result.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Returns {
    /// One finite number.
    Number,
    /// Three finite numbers: a table `{x, y, z}` or three return values.
    Vector,
    /// A list of planes `{ {{px, py, pz}, {nx, ny, nz}}, ... }`, six numbers each; an
    /// empty list is fine.
    Planes,
}

impl fmt::Display for Returns {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Returns::Number => "a number",
            Returns::Vector => "a vector {x, y, z} (or three numbers)",
            Returns::Planes => "a list of planes { {{px, py, pz}, {nx, ny, nz}}, ... }",
        })
    }
}

/// Why a call of a script function gave no usable result.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct FieldError {
    /// What the function returned, or the error it raised, in words.
    pub message: String,
    /// The script's traceback, when the function raised an error.
    pub traceback: Option<String>,
}

impl fmt::Display for FieldError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)?;
        if let Some(tb) = &self.traceback {
            write!(f, "\n{tb}")?;
        }
        Ok(())
    }
}

/// A function from the script. Not `Send`: scripting languages are single-threaded, so
/// plugins call these on the thread that created the primitive.
pub trait ScriptFunction {
    /// How to name it in messages, e.g. "`style_force` (face.lua:12)".
    fn describe(&self) -> String;

    /// Calls it with `args` and appends the result's numbers to `out` (1 for a number, 3
    /// for a vector, 6 per plane).
    fn call(&self, args: &[f64], returns: Returns, out: &mut Vec<f64>) -> Result<(), FieldError>;

    /// Calls it once per row of `args` (`args.len() / arity` rows), appending each
    /// result to `out`; `Returns::Planes` is not allowed here. Implementations batch the
    /// calls to cut per-call overhead. On failure, says which row failed.
    fn call_rows(
        &self,
        args: &[f64],
        arity: usize,
        returns: Returns,
        out: &mut Vec<f64>,
    ) -> Result<(), (usize, FieldError)> {
        call_each_row(self, args, arity, returns, out)
    }
}

/// [`ScriptFunction::call_rows`] done one [`ScriptFunction::call`] per row: the default,
/// and the fallback of implementations whose batched path does not cover a shape.
pub fn call_each_row<F: ScriptFunction + ?Sized>(
    f: &F,
    args: &[f64],
    arity: usize,
    returns: Returns,
    out: &mut Vec<f64>,
) -> Result<(), (usize, FieldError)> {
    for (row, a) in args.chunks_exact(arity.max(1)).enumerate() {
        f.call(a, returns, out).map_err(|e| (row, e))?;
    }
    Ok(())
}

/// A shared handle to a script function (`Rc`: script functions stay on their thread).
pub type ScriptFn = Rc<dyn ScriptFunction>;
