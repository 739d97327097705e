//! One memory budget for every size a script or a flag controls, checked before the big
//! allocations so that a careless `segments = 65536` is an error that names the
//! parameter and the estimate instead of "memory allocation of N bytes failed" and an
//! abort.
//!
//! The budget is `grsh --memory-limit` (sizes like `4G`), or by default half the
//! physical memory (from `/proc/meminfo`; 8 GiB where that cannot be read). It is
//! process-wide: [`set_limit`] once at start-up, [`check`] wherever a size is known
//! before allocating. The Lua state gets the same limit (mlua's memory limit).

use std::sync::atomic::{AtomicU64, Ordering};

use crate::error::{EngineError, Result};

/// The budget in bytes; 0 until [`set_limit`] (then [`default_limit`] applies).
static LIMIT: AtomicU64 = AtomicU64::new(0);

/// Sets the budget for the rest of the process.
pub fn set_limit(bytes: u64) {
    LIMIT.store(bytes.max(1), Ordering::Relaxed);
}

/// The budget in bytes.
pub fn limit() -> u64 {
    match LIMIT.load(Ordering::Relaxed) {
        0 => default_limit(),
        n => n,
    }
}

/// [`default_limit`], read once: [`check`] runs in loops (once a follicle while hair is
/// clipped), and reading `/proc/meminfo` at each call (about 20 µs) was a sixth of the
/// CPU time of `grsh bench face`, which grows the face demo's grooms: 7.9 s → 5.0 s.
static DEFAULT: std::sync::OnceLock<u64> = std::sync::OnceLock::new();

/// Half the physical memory, or 8 GiB where it cannot be found (read once a process).
pub fn default_limit() -> u64 {
    *DEFAULT.get_or_init(read_default_limit)
}

fn read_default_limit() -> u64 {
    let total = std::fs::read_to_string("/proc/meminfo").ok().and_then(|text| {
        let line = text.lines().find(|l| l.starts_with("MemTotal:"))?;
        let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kib.saturating_mul(1024))
    });
    total.map_or(8 << 30, |t| t / 2)
}

/// Refuses `bytes` (an estimate of what `what` will allocate) when it is over the
/// budget; `advice` says what to change.
pub fn check(what: &str, bytes: f64, advice: &str) -> Result<()> {
    let limit = limit();
    if bytes.is_finite() && bytes <= limit as f64 {
        return Ok(());
    }
    Err(EngineError::Param(format!(
        "{what} would need about {} of memory, more than the budget of {} (--memory-limit); {advice}",
        human(bytes),
        human(limit as f64)
    )))
}

/// `1.5 GiB`, `300 MiB`, `2.1e+03 TiB`.
pub fn human(bytes: f64) -> String {
    const UNITS: [&str; 5] = ["bytes", "KiB", "MiB", "GiB", "TiB"];
    if !bytes.is_finite() {
        return "more than can be counted".into();
    }
    let mut v = bytes;
    let mut unit = 0;
    while v >= 1024.0 && unit + 1 < UNITS.len() {
        v /= 1024.0;
        unit += 1;
    }
    if v >= 1e4 {
        format!("{v:.1e} {}", UNITS[unit])
    } else if unit == 0 {
        format!("{v:.0} {}", UNITS[unit])
    } else {
        format!("{v:.1} {}", UNITS[unit])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_read_in_words() {
        assert_eq!(human(512.0), "512 bytes");
        assert_eq!(human(1536.0), "1.5 KiB");
        assert_eq!(human(4.0 * (1u64 << 30) as f64), "4.0 GiB");
        assert!(human(1e20).ends_with("TiB"), "{}", human(1e20));
        assert!(default_limit() > 0);
    }
}
