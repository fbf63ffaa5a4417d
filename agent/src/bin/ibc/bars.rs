//! The progress bars of `ibc`: the [`Progress`] sinks that draw what the
//! library reports (the library itself draws nothing).

use std::io::IsTerminal;
use std::sync::Mutex;

use ibc_agent::progress::Progress;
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

/// One bar for one stage of steps with a message (a DQN expert's
/// episodes, a sweep's jobs), cleared when done.
pub struct CountBar {
    bar: ProgressBar,
}

impl CountBar {
    /// A bar in `template`'s style, drawn when `show` (and stderr is a
    /// terminal).
    pub fn new(show: bool, template: &str) -> Self {
        CountBar {
            bar: terminal_bar(0, show, template),
        }
    }

    /// Removes the bar from the screen.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

impl Progress for CountBar {
    fn begin(&self, _stage: &str, total: u64) {
        self.bar.set_length(total);
        self.bar.set_position(0);
    }

    fn advance(&self, n: u64) {
        self.bar.inc(n);
    }

    fn message(&self, message: &str) {
        self.bar.set_message(message.to_string());
    }
}

/// One progress bar per stage of training on stderr; a finished stage's bar
/// stays on screen as a line of the log.
pub struct StageBars {
    show: bool,
    current: Mutex<Option<ProgressBar>>,
}

impl StageBars {
    /// Bars drawn when `show` (and stderr is a terminal).
    pub fn new(show: bool) -> Self {
        StageBars {
            show: show && std::io::stderr().is_terminal(),
            current: Mutex::new(None),
        }
    }

    /// Finishes the current stage's bar, leaving it on screen.
    pub fn finish(&self) {
        if let Ok(mut current) = self.current.lock()
            && let Some(bar) = current.take()
        {
            bar.finish();
            // indicatif leaves the cursor at the end of the finished bar's
            // line: the next bar, or stdout, starts on a line of its own.
            if self.show {
                eprintln!();
            }
        }
    }
}

impl Progress for StageBars {
    fn begin(&self, stage: &str, total: u64) {
        self.finish();
        let bar = terminal_bar(
            total,
            self.show,
            "{elapsed_precise} [{bar:30}] {pos}/{len} {msg} (eta {eta})",
        );
        bar.set_message(stage.to_string());
        if let Ok(mut current) = self.current.lock() {
            *current = Some(bar);
        }
    }

    fn advance(&self, n: u64) {
        if let Ok(current) = self.current.lock()
            && let Some(bar) = current.as_ref()
        {
            bar.inc(n);
        }
    }
}
