//! Which era a script belongs to, and so how its transform calls compose.
//!
//! Pre-2016 scripts post-multiply (the last call written applies first); 2016+ scripts
//! pre-multiply. Nodes record their calls, so the era only has to be known when a scene is
//! flattened for a render. By then the script has shown evidence: an inline-table
//! `gr.mesh` or a call of the global `unpack` or `string.gfind` (Lua 5.1 idioms) mark the
//! old era; `gr.mesh` of an OBJ file or `table.unpack` mark the new one. The user can
//! force either with `--era`.

use std::fmt;
use std::str::FromStr;

use grsh_engine::TransformOrder;

/// The two eras of CS488 A4 scripts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Era {
    /// Pre-2016 (Lua 5.1 style): transforms post-multiply.
    Legacy,
    /// 2016 and later (Lua 5.3 style): transforms pre-multiply.
    Modern,
}

impl Era {
    pub fn order(self) -> TransformOrder {
        match self {
            Era::Legacy => TransformOrder::PostMultiply,
            Era::Modern => TransformOrder::PreMultiply,
        }
    }
}

impl fmt::Display for Era {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Era::Legacy => "legacy (pre-2016, post-multiplied transforms)",
            Era::Modern => "modern (2016+, pre-multiplied transforms)",
        })
    }
}

/// What the user asked for on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum EraSetting {
    #[default]
    Auto,
    Forced(Era),
}

impl FromStr for EraSetting {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Ok(EraSetting::Auto),
            "legacy" | "old" | "2015" | "pre2016" => Ok(EraSetting::Forced(Era::Legacy)),
            "modern" | "new" | "2016" => Ok(EraSetting::Forced(Era::Modern)),
            _ => Err(format!("unknown era `{s}`: use auto, legacy (pre-2016) or modern (2016+)")),
        }
    }
}

/// Evidence collected while a script runs.
#[derive(Debug, Default)]
pub struct EraTracker {
    pub setting: EraSetting,
    /// The first piece of evidence for each era, with where it was seen.
    legacy: Option<String>,
    modern: Option<String>,
    first: Option<Era>,
    warned: bool,
}

impl EraTracker {
    pub fn new(setting: EraSetting) -> EraTracker {
        EraTracker { setting, ..Default::default() }
    }

    pub fn note(&mut self, era: Era, why: impl FnOnce() -> String) {
        let slot = match era {
            Era::Legacy => &mut self.legacy,
            Era::Modern => &mut self.modern,
        };
        if slot.is_none() {
            *slot = Some(why());
            self.first.get_or_insert(era);
        }
    }

    /// The era to flatten with now, and a warning to print once if the evidence conflicts.
    pub fn decide(&mut self) -> (Era, Option<String>) {
        if let EraSetting::Forced(e) = self.setting {
            return (e, None);
        }
        match (&self.legacy, &self.modern) {
            (Some(_), None) => (Era::Legacy, None),
            (None, Some(_)) | (None, None) => (Era::Modern, None),
            (Some(l), Some(m)) => {
                let era = self.first.unwrap_or(Era::Modern);
                let warning = (!std::mem::replace(&mut self.warned, true)).then(|| {
                    format!(
                        "the script shows both eras ({l}; {m}); using {era}. Force one with --era legacy or --era modern"
                    )
                });
                (era, warning)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evidence_decides_and_flags_force() {
        let mut t = EraTracker::new(EraSetting::Auto);
        assert_eq!(t.decide().0, Era::Modern);
        t.note(Era::Legacy, || "inline mesh at a.lua:3".into());
        assert_eq!(t.decide().0, Era::Legacy);
        t.note(Era::Modern, || "table.unpack at a.lua:9".into());
        let (e, w) = t.decide();
        assert_eq!(e, Era::Legacy);
        assert!(w.unwrap().contains("both eras"));
        assert!(t.decide().1.is_none(), "warn once");
        let mut f = EraTracker::new("2016".parse().unwrap());
        f.note(Era::Legacy, || "x".into());
        assert_eq!(f.decide().0, Era::Modern);
        assert!("1999".parse::<EraSetting>().is_err());
    }
}
