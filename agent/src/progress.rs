//! How far a learner is: the stages of training and their steps, reported
//! to a [`Progress`] sink (the `ibc train` progress bar; [`Silent`]
//! elsewhere). Reporting only counts: a run gives the same policy whatever
//! sink it reports to.
//!
//! A stage is announced once with its number of steps and then advanced; a
//! stage whose steps run on two threads at once (IBC's phase 3) is announced
//! once with both counts, and both threads advance it.

use std::io::IsTerminal;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// An indicatif bar of `len` steps in `template`'s style on stderr, drawn
/// only when `show` and stderr is a terminal (hidden otherwise): the one
/// bar of `expert train`, `train` and `reproduce`.
pub fn terminal_bar(len: u64, show: bool, template: &str) -> ProgressBar {
    let target = if show && std::io::stderr().is_terminal() {
        ProgressDrawTarget::stderr()
    } else {
        ProgressDrawTarget::hidden()
    };
    let bar = ProgressBar::with_draw_target(Some(len), target);
    if let Ok(style) = ProgressStyle::with_template(template) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

/// Receives a learner's progress. Implementations must be cheap: `advance`
/// is called once per Adam update.
pub trait Progress: Sync {
    /// A new stage begins (`"phase 1 (NF-iVAE)"`), of `total` steps.
    fn begin(&self, stage: &str, total: u64);
    /// `n` more steps of the current stage are done.
    fn advance(&self, n: u64);
}

/// Reports nowhere.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;

impl Progress for Silent {
    fn begin(&self, _stage: &str, _total: u64) {}
    fn advance(&self, _n: u64) {}
}

#[cfg(test)]
pub(crate) mod record {
    use std::sync::Mutex;

    use super::Progress;

    /// Records every stage with its announced total and the steps advanced
    /// while it was current.
    #[derive(Debug, Default)]
    pub struct Recorder {
        pub stages: Mutex<Vec<(String, u64, u64)>>,
    }

    impl Progress for Recorder {
        fn begin(&self, stage: &str, total: u64) {
            self.stages.lock().unwrap().push((stage.to_string(), total, 0));
        }
        fn advance(&self, n: u64) {
            let mut stages = self.stages.lock().unwrap();
            let last = stages.last_mut().expect("advance before any stage began");
            last.2 += n;
        }
    }
}
