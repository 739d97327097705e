//! Typed parameters for plugin primitives.
//!
//! Strings live only at the edge: the shell turns a script's `{key = value}` table into a
//! [`ParamSet`] checked against the factory's [`ParamSpec`] table once, so a misspelled key
//! or a value of the wrong kind is an error that lists the valid keys, and the plugin reads
//! typed values afterwards.

use std::collections::BTreeMap;
use std::fmt;
use std::sync::Arc;

use glam::DVec3;

use crate::error::{EngineError, Result};
use crate::script::{Returns, ScriptFn};
use crate::traits::StrandModifier;

/// The kind of value a parameter takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamKind {
    Number,
    /// A positive whole number.
    Count,
    Bool,
    Text,
    /// Three numbers.
    Vector,
    /// A script function returning the given shape, or a constant of that shape (a
    /// number for `Returns::Number`, three numbers for `Returns::Vector`).
    Field(Returns),
    /// A list of strand modifiers, each `{'name', {key = value, ...}}`, applied in order
    /// (see [`crate::traits::StrandModifier`]); absent means none.
    Modifiers,
}

impl fmt::Display for ParamKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ParamKind::Number => "a number",
            ParamKind::Count => "a positive whole number",
            ParamKind::Bool => "a boolean",
            ParamKind::Text => "a string",
            ParamKind::Vector => "a table of three numbers",
            ParamKind::Field(Returns::Number) => "a number or a function returning one",
            ParamKind::Field(Returns::Vector) => "a vector {x, y, z} or a function returning one",
            ParamKind::Field(Returns::Planes) => "a list of planes or a function returning one",
            ParamKind::Modifiers => "a list of modifiers {{'name', {key = value, ...}}, ...}",
        })
    }
}

/// A constant parameter value.
#[derive(Clone)]
pub enum ParamValue {
    Number(f64),
    Count(u64),
    Bool(bool),
    Text(String),
    Vector(DVec3),
    /// A list of planes, each a point and a normal (a constant `Returns::Planes` field).
    Planes(Vec<[DVec3; 2]>),
}

/// What a script gave for a parameter: a constant, or (for field parameters) a function,
/// or (for [`ParamKind::Modifiers`]) a list of checked modifiers.
#[derive(Clone)]
pub enum ParamArg {
    Value(ParamValue),
    Function(ScriptFn),
    Modifiers(Vec<ModifierUse>),
}

/// One entry of a modifier list: a registered [`StrandModifier`] and its checked
/// parameters (constants or script functions).
#[derive(Clone)]
pub struct ModifierUse {
    pub modifier: Arc<dyn StrandModifier>,
    pub params: ParamSet,
}

impl fmt::Debug for ModifierUse {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "modifier {} {:?}", self.modifier.name(), self.params)
    }
}

impl ModifierUse {
    /// Checks `given` against the modifier's parameter table; errors name the modifier.
    pub fn check<A: Into<ParamArg>>(modifier: Arc<dyn StrandModifier>, given: Vec<(String, A)>) -> Result<ModifierUse> {
        let params = ParamSet::check(modifier.params(), given)
            .map_err(|e| EngineError::Param(format!("modifier `{}`: {}", modifier.name(), strip_param(e))))?;
        Ok(ModifierUse { modifier, params })
    }
}

/// The message of a parameter error without its "parameter error: " prefix.
fn strip_param(e: EngineError) -> String {
    match e {
        EngineError::Param(m) => m,
        other => other.to_string(),
    }
}

impl From<ParamValue> for ParamArg {
    fn from(v: ParamValue) -> ParamArg {
        ParamArg::Value(v)
    }
}

impl fmt::Debug for ParamArg {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamArg::Value(v) => v.fmt(f),
            ParamArg::Function(func) => write!(f, "function {}", func.describe()),
            ParamArg::Modifiers(list) => {
                let names: Vec<&str> = list.iter().map(|m| m.modifier.name()).collect();
                write!(f, "modifiers [{}]", names.join(", "))
            }
        }
    }
}

impl fmt::Debug for ParamValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamValue::Number(x) => write!(f, "{x}"),
            ParamValue::Count(c) => write!(f, "{c}"),
            ParamValue::Bool(b) => write!(f, "{b}"),
            ParamValue::Text(s) => write!(f, "{s:?}"),
            ParamValue::Vector(v) => write!(f, "{{{}, {}, {}}}", v.x, v.y, v.z),
            ParamValue::Planes(p) => write!(f, "{} planes", p.len()),
        }
    }
}

impl PartialEq for ParamValue {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (ParamValue::Number(a), ParamValue::Number(b)) => a == b,
            (ParamValue::Count(a), ParamValue::Count(b)) => a == b,
            (ParamValue::Bool(a), ParamValue::Bool(b)) => a == b,
            (ParamValue::Text(a), ParamValue::Text(b)) => a == b,
            (ParamValue::Vector(a), ParamValue::Vector(b)) => a == b,
            (ParamValue::Planes(a), ParamValue::Planes(b)) => a == b,
            _ => false,
        }
    }
}

impl ParamValue {
    /// A number given as `f32` (a stage's option), as the `f64` it prints as: a default of
    /// `0.02f32` lists as 0.02, not 0.019999999552965164.
    pub fn number_f32(x: f32) -> ParamValue {
        ParamValue::Number(x.to_string().parse().unwrap_or(f64::from(x)))
    }

    pub fn kind(&self) -> ParamKind {
        match self {
            ParamValue::Number(_) => ParamKind::Number,
            ParamValue::Count(_) => ParamKind::Count,
            ParamValue::Bool(_) => ParamKind::Bool,
            ParamValue::Text(_) => ParamKind::Text,
            ParamValue::Vector(_) => ParamKind::Vector,
            ParamValue::Planes(_) => ParamKind::Field(Returns::Planes),
        }
    }

    /// Whether this value may be given for a parameter of kind `kind`.
    pub fn fits(&self, kind: ParamKind) -> bool {
        match (kind, self) {
            (ParamKind::Field(Returns::Number), ParamValue::Number(_) | ParamValue::Count(_)) => true,
            (ParamKind::Field(Returns::Vector), ParamValue::Vector(_)) => true,
            (ParamKind::Field(Returns::Planes), ParamValue::Planes(_)) => true,
            (ParamKind::Number, ParamValue::Number(_) | ParamValue::Count(_)) => true,
            (k, v) => v.kind() == k,
        }
    }
}

/// One entry of a factory's parameter table.
#[derive(Clone, Debug)]
pub struct ParamSpec {
    pub name: &'static str,
    pub kind: ParamKind,
    /// `None` makes the parameter required.
    pub default: Option<ParamValue>,
    /// One sentence, with units.
    pub doc: &'static str,
}

impl ParamSpec {
    pub const fn required(name: &'static str, kind: ParamKind, doc: &'static str) -> ParamSpec {
        ParamSpec { name, kind, default: None, doc }
    }

    pub fn optional(name: &'static str, default: ParamValue, doc: &'static str) -> ParamSpec {
        ParamSpec { name, kind: default.kind(), default: Some(default), doc }
    }

    /// A field parameter (constant or script function) with a constant default.
    pub fn field(name: &'static str, returns: Returns, default: ParamValue, doc: &'static str) -> ParamSpec {
        ParamSpec { name, kind: ParamKind::Field(returns), default: Some(default), doc }
    }

    /// A list of strand modifiers; absent means none.
    pub const fn modifiers(name: &'static str, doc: &'static str) -> ParamSpec {
        ParamSpec { name, kind: ParamKind::Modifiers, default: None, doc }
    }

    /// How listings show the default: `default VALUE`, `default none` (an empty modifier
    /// list) or `required`.
    pub fn default_words(&self) -> String {
        match (&self.default, self.kind) {
            (Some(d), _) => format!("default {d:?}"),
            (None, ParamKind::Modifiers) => "default none".into(),
            (None, _) => "required".into(),
        }
    }
}

/// Checked parameter values: every spec's key is present, with the right kind.
#[derive(Clone, Debug, Default)]
pub struct ParamSet {
    values: BTreeMap<&'static str, ParamArg>,
}

/// A field parameter as given: a constant or a script function.
#[derive(Clone, Copy)]
pub enum FieldParam<'a> {
    Const(&'a ParamValue),
    Function(&'a ScriptFn),
}

impl ParamSet {
    /// Checks `given` against `specs`: unknown keys, wrong kinds, non-finite numbers and
    /// missing required keys are errors; absent optional keys take their defaults.
    pub fn check<A: Into<ParamArg>>(specs: &[ParamSpec], given: Vec<(String, A)>) -> Result<ParamSet> {
        let mut values = BTreeMap::new();
        for (key, arg) in given {
            let value = match arg.into() {
                ParamArg::Function(func) => {
                    let Some(spec) = specs.iter().find(|s| s.name == key) else {
                        let valid: Vec<&str> = specs.iter().map(|s| s.name).collect();
                        return Err(EngineError::Param(format!(
                            "unknown parameter `{key}`; valid parameters are: {}",
                            valid.join(", ")
                        )));
                    };
                    if !matches!(spec.kind, ParamKind::Field(_)) {
                        return Err(EngineError::Param(format!("`{key}` must be {}, not a function", spec.kind)));
                    }
                    values.insert(spec.name, ParamArg::Function(func));
                    continue;
                }
                ParamArg::Modifiers(list) => match specs.iter().find(|s| s.name == key) {
                    Some(spec) if spec.kind == ParamKind::Modifiers => {
                        values.insert(spec.name, ParamArg::Modifiers(list));
                        continue;
                    }
                    Some(spec) => {
                        return Err(EngineError::Param(format!("`{key}` must be {}, not a modifier list", spec.kind)))
                    }
                    None => {
                        let valid: Vec<&str> = specs.iter().map(|s| s.name).collect();
                        return Err(EngineError::Param(format!(
                            "unknown parameter `{key}`; valid parameters are: {}",
                            valid.join(", ")
                        )));
                    }
                },
                ParamArg::Value(v) => v,
            };
            let Some(spec) = specs.iter().find(|s| s.name == key) else {
                let valid: Vec<&str> = specs.iter().map(|s| s.name).collect();
                return Err(EngineError::Param(format!(
                    "unknown parameter `{key}`; valid parameters are: {}",
                    valid.join(", ")
                )));
            };
            let value = match (spec.kind, value) {
                (ParamKind::Number | ParamKind::Field(Returns::Number), ParamValue::Count(c)) => {
                    ParamValue::Number(c as f64)
                }
                (_, v) => v,
            };
            if !value.fits(spec.kind) {
                return Err(EngineError::Param(format!("`{key}` must be {}, got {value:?}", spec.kind)));
            }
            let finite = match &value {
                ParamValue::Number(x) => x.is_finite(),
                ParamValue::Vector(v) => v.is_finite(),
                ParamValue::Planes(p) => p.iter().all(|[a, b]| a.is_finite() && b.is_finite()),
                _ => true,
            };
            if !finite {
                return Err(EngineError::Param(format!("`{key}` must be finite, got {value:?}")));
            }
            values.insert(spec.name, ParamArg::Value(value));
        }
        for spec in specs {
            if !values.contains_key(spec.name) {
                if spec.kind == ParamKind::Modifiers {
                    values.insert(spec.name, ParamArg::Modifiers(Vec::new()));
                    continue;
                }
                match &spec.default {
                    Some(d) => {
                        values.insert(spec.name, ParamArg::Value(d.clone()));
                    }
                    None => {
                        return Err(EngineError::Param(format!(
                            "missing required parameter `{}` ({}: {})",
                            spec.name, spec.kind, spec.doc
                        )))
                    }
                }
            }
        }
        Ok(ParamSet { values })
    }

    fn get(&self, key: &str) -> Result<&ParamValue> {
        match self.values.get(key) {
            Some(ParamArg::Value(v)) => Ok(v),
            Some(ParamArg::Function(f)) => {
                Err(EngineError::Param(format!("`{key}` is the function {}, not a constant", f.describe())))
            }
            Some(ParamArg::Modifiers(_)) => {
                Err(EngineError::Param(format!("`{key}` is a modifier list, not a constant")))
            }
            None => Err(EngineError::Param(format!("no parameter `{key}` was declared"))),
        }
    }

    /// A modifier-list parameter (empty when the script gave none).
    pub fn modifiers(&self, key: &str) -> Result<&[ModifierUse]> {
        match self.values.get(key) {
            Some(ParamArg::Modifiers(list)) => Ok(list),
            Some(other) => Err(EngineError::Param(format!("`{key}` is {other:?}, not a modifier list"))),
            None => Err(EngineError::Param(format!("no parameter `{key}` was declared"))),
        }
    }

    /// A field parameter: the constant or the function the script gave.
    pub fn field(&self, key: &str) -> Result<FieldParam<'_>> {
        match self.values.get(key) {
            Some(ParamArg::Value(v)) => Ok(FieldParam::Const(v)),
            Some(ParamArg::Function(f)) => Ok(FieldParam::Function(f)),
            Some(ParamArg::Modifiers(_)) => Err(EngineError::Param(format!("`{key}` is a modifier list, not a field"))),
            None => Err(EngineError::Param(format!("no parameter `{key}` was declared"))),
        }
    }

    pub fn number(&self, key: &str) -> Result<f64> {
        match self.get(key)? {
            ParamValue::Number(x) => Ok(*x),
            ParamValue::Count(c) => Ok(*c as f64),
            v => Err(EngineError::Param(format!("`{key}` is {v:?}, not a number"))),
        }
    }

    pub fn count(&self, key: &str) -> Result<u64> {
        match self.get(key)? {
            ParamValue::Count(c) => Ok(*c),
            v => Err(EngineError::Param(format!("`{key}` is {v:?}, not a count"))),
        }
    }

    pub fn bool(&self, key: &str) -> Result<bool> {
        match self.get(key)? {
            ParamValue::Bool(b) => Ok(*b),
            v => Err(EngineError::Param(format!("`{key}` is {v:?}, not a boolean"))),
        }
    }

    pub fn text(&self, key: &str) -> Result<&str> {
        match self.get(key)? {
            ParamValue::Text(s) => Ok(s),
            v => Err(EngineError::Param(format!("`{key}` is {v:?}, not a string"))),
        }
    }

    pub fn vector(&self, key: &str) -> Result<DVec3> {
        match self.get(key)? {
            ParamValue::Vector(v) => Ok(*v),
            v => Err(EngineError::Param(format!("`{key}` is {v:?}, not a vector"))),
        }
    }
}

/// The checked constant parameters of one pipeline stage (a renderer, a shadow
/// provider, a compositor, or the frame itself): unlike a [`ParamSet`] it holds no script
/// function, so it can travel to a render thread.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StageParams {
    values: BTreeMap<&'static str, ParamValue>,
}

impl StageParams {
    /// Checks `given` against `specs` as [`ParamSet::check`] does, after turning whole
    /// numbers into counts where a spec asks for one (scripts and the command line have
    /// only numbers). Keys not in `specs` are errors listing the valid ones.
    pub fn check(specs: &[ParamSpec], given: &[(String, ParamValue)]) -> Result<StageParams> {
        let coerced: Vec<(String, ParamValue)> = given
            .iter()
            .map(|(k, v)| {
                let kind = specs.iter().find(|s| s.name == k).map(|s| s.kind);
                let v = match (kind, v) {
                    (Some(ParamKind::Count), ParamValue::Number(x)) if *x >= 1.0 && x.fract() == 0.0 && *x < 9.0e15 => {
                        ParamValue::Count(*x as u64)
                    }
                    (_, v) => v.clone(),
                };
                (k.clone(), v)
            })
            .collect();
        let set = ParamSet::check(specs, coerced)?;
        let values = set
            .values
            .into_iter()
            .filter_map(|(k, v)| match v {
                ParamArg::Value(v) => Some((k, v)),
                ParamArg::Function(_) | ParamArg::Modifiers(_) => None,
            })
            .collect();
        Ok(StageParams { values })
    }

    /// Every key with its value, in name order.
    pub fn iter(&self) -> impl Iterator<Item = (&'static str, &ParamValue)> + '_ {
        self.values.iter().map(|(k, v)| (*k, v))
    }

    fn get(&self, key: &str) -> Result<&ParamValue> {
        self.values.get(key).ok_or_else(|| EngineError::Param(format!("no parameter `{key}` was declared")))
    }

    pub fn number(&self, key: &str) -> Result<f64> {
        match self.get(key)? {
            ParamValue::Number(x) => Ok(*x),
            ParamValue::Count(c) => Ok(*c as f64),
            v => Err(EngineError::Param(format!("`{key}` is {v:?}, not a number"))),
        }
    }

    pub fn count(&self, key: &str) -> Result<u64> {
        match self.get(key)? {
            ParamValue::Count(c) => Ok(*c),
            v => Err(EngineError::Param(format!("`{key}` is {v:?}, not a count"))),
        }
    }

    pub fn bool(&self, key: &str) -> Result<bool> {
        match self.get(key)? {
            ParamValue::Bool(b) => Ok(*b),
            v => Err(EngineError::Param(format!("`{key}` is {v:?}, not a boolean"))),
        }
    }

    pub fn text(&self, key: &str) -> Result<&str> {
        match self.get(key)? {
            ParamValue::Text(s) => Ok(s),
            v => Err(EngineError::Param(format!("`{key}` is {v:?}, not a string"))),
        }
    }

    pub fn vector(&self, key: &str) -> Result<DVec3> {
        match self.get(key)? {
            ParamValue::Vector(v) => Ok(*v),
            v => Err(EngineError::Param(format!("`{key}` is {v:?}, not a vector"))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn specs() -> Vec<ParamSpec> {
        vec![
            ParamSpec::required("radius", ParamKind::Number, "radius in scene units"),
            ParamSpec::optional("segments", ParamValue::Count(16), "segments per strand"),
        ]
    }

    #[test]
    fn unknown_keys_list_the_valid_ones() {
        let e = ParamSet::check(&specs(), vec![("radus".to_string(), ParamValue::Number(1.0))]).unwrap_err();
        assert!(e.to_string().contains("valid parameters are: radius, segments"), "{e}");
    }

    #[test]
    fn defaults_and_required() {
        let p = ParamSet::check(&specs(), vec![("radius".into(), ParamValue::Count(2))]).unwrap();
        assert_eq!(p.number("radius").unwrap(), 2.0);
        assert_eq!(p.count("segments").unwrap(), 16);
        assert!(ParamSet::check::<ParamValue>(&specs(), vec![]).unwrap_err().to_string().contains("missing required"));
        assert!(ParamSet::check(&specs(), vec![("radius".into(), ParamValue::Number(f64::NAN))]).is_err());
    }
}
