//! How far a long computation is: the stages of a learner's training, a
//! DQN expert's episodes or a sweep's jobs, and their steps, reported to a
//! [`Progress`] sink (the progress bars of the `ibc` binary, the one place
//! that draws them; [`Silent`] elsewhere). Reporting only counts: a run
//! gives the same result whatever sink it reports to.
//!
//! A stage is announced once with its number of steps and then advanced; a
//! stage whose steps run on two threads at once (IBC's phase 3) is announced
//! once with both counts, and both threads advance it.

/// Receives progress. Implementations must be cheap: a learner calls
/// `advance` once per Adam update.
pub trait Progress: Sync {
    /// A new stage begins (`"phase 1 (NF-iVAE)"`), of `total` steps.
    fn begin(&self, stage: &str, total: u64);
    /// `n` more steps of the current stage are done.
    fn advance(&self, n: u64);
    /// What the current stage is doing now (a DQN expert's moving-average
    /// return, the sweep's last job); ignored unless the sink shows it.
    fn message(&self, _message: &str) {}

    /// Whether the caller asks the computation to stop (Ctrl-C in Python).
    /// The learners ask once per update and stop with
    /// `LearnError::Interrupted`, so a stopped run returns no policy and
    /// writes nothing. A sink that never stops answers `false`.
    fn interrupted(&self) -> bool {
        false
    }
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
