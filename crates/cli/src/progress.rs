//! Progress of the long commands: a bar on a terminal, plain lines
//! otherwise (logs and pipes get no control characters).

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressStyle};

/// Progress of one job of `len` units, shown on stderr.
pub(crate) struct Progress {
    bar: Option<ProgressBar>,
    label: String,
    /// Plain mode: print the count every this many units.
    every: u64,
}

impl Progress {
    /// Starts a job; in plain mode its label is printed now, without a newline.
    pub(crate) fn new(label: &str, len: u64, every: u64) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let bar = ProgressBar::new(len);
            let style = ProgressStyle::with_template(
                "{prefix:<24} [{bar:32}] {pos}/{len} {elapsed_precise} (eta {eta})",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
            bar.set_style(style);
            bar.set_prefix(label.to_string());
            bar
        });
        if bar.is_none() {
            eprint!("{label:<24}");
        }
        Self {
            bar,
            label: label.to_string(),
            every: every.max(1),
        }
    }

    /// `pos` units are done.
    pub(crate) fn set(&self, pos: u64) {
        match &self.bar {
            Some(b) => b.set_position(pos),
            None if pos > 0 && pos.is_multiple_of(self.every) => eprint!(" {pos}"),
            None => {}
        }
    }

    /// One more unit is done (thread-safe).
    pub(crate) fn inc(&self) {
        if let Some(b) = &self.bar {
            b.inc(1);
        }
    }

    /// Ends the job with a closing message.
    pub(crate) fn finish(self, message: &str) {
        match self.bar {
            Some(b) => {
                b.finish_and_clear();
                eprintln!("{:<24} {message}", self.label);
            }
            None => eprintln!(" {message}"),
        }
    }
}
