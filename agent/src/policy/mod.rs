//! The third and fourth stages: a policy, its file and its evaluation. The
//! [`Policy`] trait every actor implements (an expert's greedy Q-network
//! [`GreedyQ`], uniform [`RandomPolicy`], a learner's [`LearnedPolicy`]);
//! the policy file a learner writes ([`PolicyCheckpoint`]: network, input
//! map, method, configuration and report); rollouts of any policy, single
//! episodes and seeded, parallel evaluations ([`evaluate_parallel`]); and
//! the aggregate over a panel of environments ([`PanelSummary`], the lists
//! a panel is written as read by [`parse_env_list`]).

mod actors;
mod file;
mod panel;
mod rollout;

pub use actors::{GreedyQ, ObsView, Policy, RandomPolicy};
pub use file::{CheckpointError, FORMAT, LatentEncoder, LearnedPolicy, Method, PolicyCheckpoint, PolicyInput, VERSION};
pub use panel::{
    EnvListError, MAX_PANEL_ENVS, PanelEnv, PanelError, PanelSummary, References, SOLVED_SHARE_AT, WorstEnv,
    parse_env_list,
};
pub use rollout::{
    EVAL_SEED, Episode, EvalSummary, SELECTION_SEED, evaluate, evaluate_batched, evaluate_parallel, last_seed,
    run_episode, true_state_dim,
};
