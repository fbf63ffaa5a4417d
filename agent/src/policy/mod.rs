//! The third and fourth stages: a policy, its file and its evaluation. The
//! [`Policy`] trait every actor implements (an expert's greedy Q-network
//! [`GreedyQ`], uniform [`RandomPolicy`], a learner's [`LearnedPolicy`]);
//! the policy file a learner writes ([`PolicyCheckpoint`]: network, input
//! map, method, configuration and report); and rollouts of any policy,
//! single episodes and seeded, parallel evaluations ([`evaluate_parallel`]).

mod actors;
mod file;
mod rollout;

pub use actors::{GreedyQ, ObsView, Policy, RandomPolicy};
pub use file::{CheckpointError, FORMAT, LatentEncoder, LearnedPolicy, Method, PolicyCheckpoint, PolicyInput, VERSION};
pub use rollout::{
    EVAL_SEED, Episode, EvalSummary, SELECTION_SEED, evaluate, evaluate_parallel, last_seed, run_episode,
    true_state_dim,
};
