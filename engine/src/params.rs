//! Typed parameters for plugin primitives.
//!
//! Strings live only at the edge: the shell turns a script's `{key = value}` table into a
//! [`ParamSet`] checked against the factory's [`ParamSpec`] table once, so a misspelled key
//! or a value of the wrong kind is an error that lists the valid keys, and the plugin reads
//! typed values afterwards.

use std::collections::BTreeMap;
use std::fmt;

use glam::DVec3;

use crate::error::{EngineError, Result};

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
}

impl fmt::Display for ParamKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ParamKind::Number => "a number",
            ParamKind::Count => "a positive whole number",
            ParamKind::Bool => "a boolean",
            ParamKind::Text => "a string",
            ParamKind::Vector => "a table of three numbers",
        })
    }
}

/// A parameter's value.
#[derive(Clone, Debug, PartialEq)]
pub enum ParamValue {
    Number(f64),
    Count(u64),
    Bool(bool),
    Text(String),
    Vector(DVec3),
}

impl ParamValue {
    pub fn kind(&self) -> ParamKind {
        match self {
            ParamValue::Number(_) => ParamKind::Number,
            ParamValue::Count(_) => ParamKind::Count,
            ParamValue::Bool(_) => ParamKind::Bool,
            ParamValue::Text(_) => ParamKind::Text,
            ParamValue::Vector(_) => ParamKind::Vector,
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
}

/// Checked parameter values: every spec's key is present, with the right kind.
#[derive(Clone, Debug, Default)]
pub struct ParamSet {
    values: BTreeMap<&'static str, ParamValue>,
}

impl ParamSet {
    /// Checks `given` against `specs`: unknown keys, wrong kinds, non-finite numbers and
    /// missing required keys are errors; absent optional keys take their defaults.
    pub fn check(specs: &[ParamSpec], given: Vec<(String, ParamValue)>) -> Result<ParamSet> {
        let mut values = BTreeMap::new();
        for (key, value) in given {
            let Some(spec) = specs.iter().find(|s| s.name == key) else {
                let valid: Vec<&str> = specs.iter().map(|s| s.name).collect();
                return Err(EngineError::Param(format!(
                    "unknown parameter `{key}`; valid parameters are: {}",
                    valid.join(", ")
                )));
            };
            let value = match (spec.kind, value) {
                (ParamKind::Number, ParamValue::Count(c)) => ParamValue::Number(c as f64),
                (_, v) => v,
            };
            if value.kind() != spec.kind {
                return Err(EngineError::Param(format!("`{key}` must be {}, got {value:?}", spec.kind)));
            }
            let finite = match &value {
                ParamValue::Number(x) => x.is_finite(),
                ParamValue::Vector(v) => v.is_finite(),
                _ => true,
            };
            if !finite {
                return Err(EngineError::Param(format!("`{key}` must be finite, got {value:?}")));
            }
            values.insert(spec.name, value);
        }
        for spec in specs {
            if !values.contains_key(spec.name) {
                match &spec.default {
                    Some(d) => {
                        values.insert(spec.name, d.clone());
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
        let e = ParamSet::check(&specs(), vec![("radus".into(), ParamValue::Number(1.0))]).unwrap_err();
        assert!(e.to_string().contains("valid parameters are: radius, segments"), "{e}");
    }

    #[test]
    fn defaults_and_required() {
        let p = ParamSet::check(&specs(), vec![("radius".into(), ParamValue::Count(2))]).unwrap();
        assert_eq!(p.number("radius").unwrap(), 2.0);
        assert_eq!(p.count("segments").unwrap(), 16);
        assert!(ParamSet::check(&specs(), vec![]).unwrap_err().to_string().contains("missing required"));
        assert!(ParamSet::check(&specs(), vec![("radius".into(), ParamValue::Number(f64::NAN))]).is_err());
    }
}
