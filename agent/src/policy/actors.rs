//! The [`Policy`] trait that rollouts and evaluation drive, and the two
//! policies every task has: an expert's greedy Q-network and uniform random
//! actions. Later learners (BC, IBC) implement the same trait.

use ibc_envs::{Action, Pcg64, SeedSequence, Space};

use crate::nn::{self, DenseMlp, Scratch};

/// Which part of the observation a policy reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ObsView {
    /// The whole observation `x = [s, spurious(s, e), e]` (a learner).
    #[default]
    Full,
    /// Only the task's true state `s`, the leading dims of `x` (an expert:
    /// the experts are trained on the plain task and act on `s` whatever
    /// the environment, `docs/experts.md`).
    TrueState,
}

/// A policy: maps an observation to an action.
pub trait Policy {
    /// The action for `obs` (already cut to [`Policy::view`] by the caller).
    /// A continuous action may borrow the policy's own buffer.
    fn act(&mut self, obs: &[f32]) -> Action<'_>;

    /// Which part of the observation [`Policy::act`] expects.
    fn view(&self) -> ObsView {
        ObsView::Full
    }

    /// Called at the start of every episode (for stateful policies).
    fn reset(&mut self) {}
}

/// The greedy policy of a Q-network: `argmax_a Q(s, a)` (ties to the lowest
/// action), on the true state.
#[derive(Debug, Clone)]
pub struct GreedyQ {
    net: DenseMlp,
    scratch: Scratch,
}

impl GreedyQ {
    /// The greedy policy of `net`.
    pub fn new(net: DenseMlp) -> Self {
        let scratch = net.scratch();
        Self { net, scratch }
    }

    /// The Q-network.
    pub fn net(&self) -> &DenseMlp {
        &self.net
    }

    /// `Q(s, .)` for one state.
    pub fn q_values(&mut self, s: &[f32]) -> &[f32] {
        self.net.forward(s, &mut self.scratch)
    }
}

impl Policy for GreedyQ {
    fn act(&mut self, obs: &[f32]) -> Action<'_> {
        Action::Discrete(nn::argmax(self.net.forward(obs, &mut self.scratch)) as i64)
    }
    fn view(&self) -> ObsView {
        ObsView::TrueState
    }
}

/// Uniformly random actions from the action space, drawn from a generator
/// of its own.
#[derive(Debug, Clone)]
pub struct RandomPolicy {
    space: Space,
    rng: Pcg64,
    buf: Vec<f32>,
}

/// The seed-sequence stream of [`RandomPolicy`] (apart from the
/// environments' own streams).
const RANDOM_POLICY_STREAM: u128 = 0x7261_6e64;

impl RandomPolicy {
    /// Random actions in `space`, reproducible from `seed`.
    pub fn new(space: Space, seed: u64) -> Self {
        let rng = Pcg64::from_seed_sequence(&SeedSequence::with_spawn_key(u128::from(seed), &[RANDOM_POLICY_STREAM]));
        let dim = match &space {
            Space::Box(b) => b.dim(),
            Space::Discrete(_) => 0,
        };
        Self {
            space,
            rng,
            buf: vec![0.0; dim],
        }
    }
}

impl Policy for RandomPolicy {
    fn act(&mut self, _obs: &[f32]) -> Action<'_> {
        match &self.space {
            Space::Discrete(d) => Action::Discrete(d.sample(&mut self.rng)),
            Space::Box(b) => {
                b.sample_into(&mut self.rng, &mut self.buf);
                Action::Continuous(&self.buf)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{DenseLayer, DenseMlp};
    use ibc_envs::Discrete;

    #[test]
    fn greedy_q_picks_the_largest_value_on_the_true_state() {
        // Q(s) = [s0, s1]: action 1 iff s1 > s0.
        let net = DenseMlp::new(
            vec![DenseLayer {
                input: 2,
                output: 2,
                weights: vec![1.0, 0.0, 0.0, 1.0],
                bias: vec![0.0, 0.0],
            }],
            nn::Activation::Relu,
        )
        .unwrap();
        let mut p = GreedyQ::new(net);
        assert_eq!(p.view(), ObsView::TrueState);
        assert_eq!(p.act(&[0.1, 0.9]), Action::Discrete(1));
        assert_eq!(p.act(&[0.9, 0.1]), Action::Discrete(0));
        assert_eq!(p.q_values(&[0.25, 0.5]), &[0.25, 0.5]);
    }

    #[test]
    fn random_policy_is_reproducible_and_covers_the_space() {
        let space = Space::Discrete(Discrete::new(3));
        let draw = |seed| {
            let mut p = RandomPolicy::new(space.clone(), seed);
            (0..300)
                .map(|_| match p.act(&[]) {
                    Action::Discrete(a) => a,
                    Action::Continuous(_) => -1,
                })
                .collect::<Vec<_>>()
        };
        let a = draw(5);
        assert_eq!(a, draw(5));
        assert_ne!(a, draw(6));
        for k in 0..3 {
            let n = a.iter().filter(|&&x| x == k).count();
            assert!((70..130).contains(&n), "action {k} drawn {n} times of 300");
        }
    }
}
