//! de Haan et al. (2019)'s copycat dims of one environment: the previous
//! action, as the task applied it.

use serde::{Deserialize, Serialize};

use crate::env::Action;
use crate::spaces::Space;

/// The previous-action dims of one environment, resolved: whether they
/// copy, the fill value and the action space they copy from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CopycatInjection {
    /// Whether the dims of this environment hold the previous action (else
    /// they always read `fill`).
    pub copies: bool,
    /// The value of the dims right after reset and when not copying.
    pub fill: f64,
    /// The task's action space, whose elements the dims hold.
    pub action_space: Space,
}

impl CopycatInjection {
    /// Number of dims: 1 for a `Discrete` space, the action dim for a `Box`.
    pub fn dim(&self) -> usize {
        match &self.action_space {
            Space::Discrete(_) => 1,
            Space::Box(b) => b.dim(),
        }
    }

    /// Bounds of the dims: the action space's (`Discrete`: `[start,
    /// start + n - 1]`), widened to include `fill`.
    pub fn bounds(&self) -> (Vec<f32>, Vec<f32>) {
        let (mut low, mut high) = match &self.action_space {
            Space::Discrete(d) => (vec![d.start as f32], vec![(d.start + d.n - 1) as f32]),
            Space::Box(b) => (b.low.clone(), b.high.clone()),
        };
        let fill = self.fill as f32;
        for (lo, hi) in low.iter_mut().zip(&mut high) {
            *lo = lo.min(fill);
            *hi = hi.max(fill);
        }
        (low, high)
    }

    /// Sets the dims as right after reset: every one `fill`.
    #[inline]
    pub fn clear(&self, prev: &mut [f32]) {
        prev.fill(self.fill as f32);
    }

    /// Sets the dims after a step with `action` (already accepted by the
    /// task): the action index as f32, or the action clipped to the bounds
    /// as the task applies it; `fill` when this environment does not copy.
    #[inline]
    pub fn record(&self, action: Action<'_>, prev: &mut [f32]) {
        if !self.copies {
            return self.clear(prev);
        }
        match (action, &self.action_space) {
            (Action::Discrete(a), Space::Discrete(_)) => prev.fill(a as f32),
            (Action::Continuous(a), Space::Box(b)) => {
                for (((p, &v), &lo), &hi) in prev.iter_mut().zip(a).zip(&b.low).zip(&b.high) {
                    *p = if v < lo {
                        lo
                    } else if v > hi {
                        hi
                    } else {
                        v
                    };
                }
            }
            // Of the wrong kind: the task rejects it, nothing was applied.
            _ => {}
        }
    }
}
