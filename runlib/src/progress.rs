//! How long work shows how far it is, without this library knowing how: the command line gives
//! terminal progress bars (indicatif), the Python package and `--json` runs give [`Quiet`].

/// One progress bar at a time, and lines printed above it.
pub trait Bars: Sync {
    /// A new bar of `len` units labelled `message` (the previous one ends).
    fn start(&self, len: u64, message: &str);
    fn set_message(&self, message: &str);
    fn set_length(&self, len: u64);
    fn set_position(&self, position: u64);
    fn inc(&self, units: u64) {
        let _ = units;
    }
    /// A line on standard error, above the bar.
    fn println(&self, line: &str) {
        eprintln!("{line}");
    }
    /// The bar ends and is cleared.
    fn finish(&self);
}

/// No bars; lines still go to standard error.
pub struct Quiet;

impl Bars for Quiet {
    fn start(&self, _: u64, _: &str) {}
    fn set_message(&self, _: &str) {}
    fn set_length(&self, _: u64) {}
    fn set_position(&self, _: u64) {}
    fn finish(&self) {}
}

/// Stops a run after `at` units (a panic, as a kill would), for tests of resuming.
#[cfg(test)]
pub(crate) struct KillAt(pub u64);

#[cfg(test)]
impl Bars for KillAt {
    fn start(&self, _: u64, _: &str) {}
    fn set_message(&self, _: &str) {}
    fn set_length(&self, _: u64) {}
    fn set_position(&self, position: u64) {
        assert!(position < self.0, "killed");
    }
    fn finish(&self) {}
}
