//! Terminal progress bars (indicatif) for the run library's long work.

use indicatif::{ProgressBar, ProgressStyle};
use runlib::progress::{Bars, Quiet};
use std::sync::Mutex;

/// Terminal bars, or none when `quiet` (`--json`, `--quiet`).
pub fn bars(quiet: bool) -> Box<dyn Bars> {
    match quiet {
        true => Box::new(Quiet),
        false => Box::new(Terminal::new()),
    }
}

/// One bar at a time on standard error; hidden where standard error is not a terminal.
pub struct Terminal {
    bar: Mutex<Option<ProgressBar>>,
}

impl Terminal {
    pub fn new() -> Self {
        Self { bar: Mutex::new(None) }
    }

    fn with(&self, f: impl FnOnce(&ProgressBar)) {
        if let Some(b) = self.bar.lock().expect("progress bar").as_ref() {
            f(b)
        }
    }
}

impl Bars for Terminal {
    fn start(&self, len: u64, message: &str) {
        let bar = ProgressBar::new(len);
        bar.set_style(
            ProgressStyle::with_template("{msg:34} {bar:30} {pos}/{len} {elapsed} (ETA {eta})")
                .expect("valid template"),
        );
        bar.set_message(message.to_string());
        if let Some(old) = self.bar.lock().expect("progress bar").replace(bar) {
            old.finish_and_clear();
        }
    }

    fn set_message(&self, message: &str) {
        self.with(|b| b.set_message(message.to_string()));
    }

    fn set_length(&self, len: u64) {
        self.with(|b| b.set_length(len));
    }

    fn set_position(&self, position: u64) {
        self.with(|b| b.set_position(position));
    }

    fn inc(&self, units: u64) {
        self.with(|b| b.inc(units));
    }

    fn println(&self, line: &str) {
        match self.bar.lock().expect("progress bar").as_ref() {
            Some(b) => b.suspend(|| eprintln!("{line}")),
            None => eprintln!("{line}"),
        }
    }

    fn finish(&self) {
        if let Some(b) = self.bar.lock().expect("progress bar").take() {
            b.finish_and_clear();
        }
    }
}
