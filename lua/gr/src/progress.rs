//! A progress bar for long renders on a terminal.
//!
//! The bar stays hidden for the first second, so quick renders print nothing but their
//! one-line summary; it never shows when stderr is not a terminal or with `--quiet`.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use grsh_engine::Progress;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

const SHOW_AFTER: Duration = Duration::from_secs(1);

pub struct TerminalProgress {
    enabled: bool,
    label: String,
    bar: Mutex<Option<ProgressBar>>,
    started: Mutex<Instant>,
    shown: AtomicBool,
}

impl TerminalProgress {
    pub fn new(quiet: bool, label: impl Into<String>) -> TerminalProgress {
        TerminalProgress {
            enabled: !quiet && std::io::stderr().is_terminal(),
            label: label.into(),
            bar: Mutex::new(None),
            started: Mutex::new(Instant::now()),
            shown: AtomicBool::new(false),
        }
    }
}

impl Progress for TerminalProgress {
    fn start(&self, phase: &str, total: u64) {
        if !self.enabled {
            return;
        }
        let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::hidden());
        if let Ok(style) =
            ProgressStyle::with_template("{prefix} {msg} [{bar:30}] {percent:>3}% {elapsed_precise} (eta {eta})")
        {
            bar.set_style(style.progress_chars("=> "));
        }
        bar.set_prefix(self.label.clone());
        bar.set_message(phase.to_string());
        *self.bar.lock().unwrap_or_else(|e| e.into_inner()) = Some(bar);
        *self.started.lock().unwrap_or_else(|e| e.into_inner()) = Instant::now();
        self.shown.store(false, Ordering::Relaxed);
    }

    fn advance(&self, units: u64) {
        if !self.enabled {
            return;
        }
        let guard = self.bar.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(bar) = guard.as_ref() {
            bar.inc(units);
            if !self.shown.load(Ordering::Relaxed)
                && self.started.lock().unwrap_or_else(|e| e.into_inner()).elapsed() > SHOW_AFTER
            {
                self.shown.store(true, Ordering::Relaxed);
                bar.set_draw_target(ProgressDrawTarget::stderr());
            }
        }
    }

    fn finish(&self) {
        if let Some(bar) = self.bar.lock().unwrap_or_else(|e| e.into_inner()).take() {
            bar.finish_and_clear();
        }
    }
}
