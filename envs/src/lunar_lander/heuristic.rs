//! gymnasium's reference controller for LunarLander, `heuristic(env, s)`.

use crate::env::Action;

/// The action chosen by [`heuristic`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HeuristicAction {
    /// An action of `LunarLander-v3` (0..4).
    Discrete(i64),
    /// An action of `LunarLanderContinuous-v3` (each component in [-1, 1]).
    Continuous([f32; 2]),
}

impl HeuristicAction {
    /// The action in the form [`crate::Env::step`] takes.
    pub fn as_action(&self) -> Action<'_> {
        match self {
            HeuristicAction::Discrete(a) => Action::Discrete(*a),
            HeuristicAction::Continuous(a) => Action::Continuous(a),
        }
    }
}

/// A port of gymnasium's `heuristic(env, s)` for the observation `s`.
///
/// The lander points towards the pad (target angle `0.5 s0 + s2`, clipped to
/// ±0.4 rad) and hovers at a height proportional to its horizontal offset
/// (`0.55 |s0|`); after a leg touches, it only brakes its descent. Discrete:
/// main engine (2) if the hover correction exceeds the angle correction and
/// 0.05, else the right (3) or left (1) engine for angle corrections beyond
/// ±0.05, else nothing. Continuous: `clip([20 hover - 1, -20 angle], -1, 1)`.
///
/// The arithmetic is float32, as numpy 2 evaluates gymnasium's code on its
/// float32 observations.
pub fn heuristic(s: &[f32; 8], continuous: bool) -> HeuristicAction {
    let angle_targ = (s[0] * 0.5 + s[2] * 1.0).clamp(-0.4, 0.4);
    let hover_targ = 0.55 * s[0].abs();
    let mut angle_todo = (angle_targ - s[4]) * 0.5 - s[5] * 1.0;
    let mut hover_todo = (hover_targ - s[1]) * 0.5 - s[3] * 0.5;
    if s[6] != 0.0 || s[7] != 0.0 {
        angle_todo = 0.0;
        hover_todo = -s[3] * 0.5;
    }
    if continuous {
        HeuristicAction::Continuous([
            (hover_todo * 20.0 - 1.0).clamp(-1.0, 1.0),
            (-angle_todo * 20.0).clamp(-1.0, 1.0),
        ])
    } else {
        let a = if hover_todo > angle_todo.abs() && hover_todo > 0.05 {
            2
        } else if angle_todo < -0.05 {
            3
        } else if angle_todo > 0.05 {
            1
        } else {
            0
        };
        HeuristicAction::Discrete(a)
    }
}
