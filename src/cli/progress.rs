//! The library's progress reports as an indicatif bar (drawn only on a terminal).

use indicatif::{ProgressBar, ProgressStyle};
use nico_gaze::progress::Progress;

/// A bar with a fixed template, created when the task starts.
pub struct Bar {
    template: &'static str,
    bar: std::sync::OnceLock<ProgressBar>,
}

impl Bar {
    pub fn new(template: &'static str) -> Self {
        Self {
            template,
            bar: std::sync::OnceLock::new(),
        }
    }
}

impl Progress for Bar {
    fn start(&self, steps: u64) {
        let bar = ProgressBar::new(steps);
        if let Ok(style) = ProgressStyle::with_template(self.template) {
            bar.set_style(style);
        }
        // A second task on the same bar keeps the first bar.
        let _ = self.bar.set(bar);
    }

    fn step(&self) {
        if let Some(bar) = self.bar.get() {
            bar.inc(1);
        }
    }

    fn finish(&self) {
        if let Some(bar) = self.bar.get() {
            bar.finish_and_clear();
        }
    }
}
