//! Frame ranges (`--frames 1-240`) and the record a run leaves of what it wrote
//! (`--done FILE`), which `grsh slurm` reads to tell finished tasks from missing ones.

use std::path::{Path, PathBuf};

/// Frames `first` to `last`, both included.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameRange {
    pub first: i64,
    pub last: i64,
}

impl Default for FrameRange {
    /// A run without `--frames` renders frame 1.
    fn default() -> Self {
        FrameRange { first: 1, last: 1 }
    }
}

impl FrameRange {
    pub fn len(&self) -> u64 {
        (self.last - self.first) as u64 + 1
    }
}

impl std::fmt::Display for FrameRange {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.first == self.last {
            write!(f, "{}", self.first)
        } else {
            write!(f, "{}-{}", self.first, self.last)
        }
    }
}

/// The largest frame number: seven digits is days of film at 24 fps, and keeps every
/// count and task id far from overflowing.
const MAX_FRAME: i64 = 9_999_999;

/// `FIRST-LAST` or one frame `N`, whole numbers from 0 to 9,999,999, FIRST ≤ LAST.
pub fn parse_frames(s: &str) -> Result<FrameRange, String> {
    let number = |t: &str| -> Result<i64, String> {
        let n: i64 = t.trim().parse().map_err(|_| format!("frame `{t}` is not a whole number (e.g. 1-240)"))?;
        if !(0..=MAX_FRAME).contains(&n) {
            return Err(format!("frame {n} is out of range: frames are numbered 0 to {MAX_FRAME}"));
        }
        Ok(n)
    };
    let (first, last) = match s.split_once('-') {
        Some((a, b)) => (number(a)?, number(b)?),
        None => {
            let n = number(s)?;
            (n, n)
        }
    };
    if first > last {
        return Err(format!("`{s}` runs backwards: write the first frame first, e.g. {last}-{first}"));
    }
    Ok(FrameRange { first, last })
}

/// Writes the list of files a run wrote, one per line (atomically, so a reader never
/// takes half a list for a finished task).
pub fn write_done(path: &Path, files: &[PathBuf]) -> Result<(), String> {
    let mut text = String::new();
    for f in files {
        let s = f.to_str().ok_or_else(|| format!("{} is not UTF-8, which --done cannot list", f.display()))?;
        if s.contains('\n') {
            return Err(format!("{s:?} holds a line break, which --done cannot list"));
        }
        text.push_str(s);
        text.push('\n');
    }
    grsh_engine::output::write_atomically(path, &[], |w| w.write_all(text.as_bytes())).map_err(|e| e.to_string())
}

/// The files a `--done` list names, relative paths taken from `base`; `None` when there
/// is no list.
pub fn read_done(path: &Path, base: &Path) -> Option<Vec<PathBuf>> {
    let text = std::fs::read_to_string(path).ok()?;
    Some(text.lines().filter(|l| !l.is_empty()).map(|l| base.join(l)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_parse_and_refuse() {
        assert_eq!(parse_frames("1-240").unwrap(), FrameRange { first: 1, last: 240 });
        assert_eq!(parse_frames("17").unwrap(), FrameRange { first: 17, last: 17 });
        assert_eq!(parse_frames("1-240").unwrap().len(), 240);
        assert!(parse_frames("5-2").unwrap_err().contains("backwards"));
        assert!(parse_frames("a-3").unwrap_err().contains("not a whole number"));
        assert!(parse_frames("1-99999999").unwrap_err().contains("out of range"));
    }
}
