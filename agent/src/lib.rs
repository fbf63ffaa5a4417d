//! # ibc-agent
//!
//! Offline imitation learners evaluated in unseen environments, laid out
//! along the path a demonstration takes:
//!
//! 1. [`data`]: demonstrations. Minari datasets written and read in Rust,
//!    their collection from a policy, and the table a learner reads them
//!    into ([`data::Demonstrations`]) with its minibatch sampler.
//! 2. [`methods`]: the offline learners, BC and BC+IRMv1 ([`methods::bc`]),
//!    CCIL ([`methods::ccil`]) and Invariant Behavioral Cloning
//!    ([`methods::ibc`]: the NF-iVAE, phase 2's parent discovery, the
//!    invariant policy), behind one typed layer ([`methods::Method`],
//!    [`methods::MethodConfig`], [`methods::MethodReport`]) and one entry
//!    point ([`methods::train()`]). They build on [`nn`] (the MLPs, the
//!    policy network, the losses) and [`stats`] (the FCIT independence test
//!    and the MCC of identifiability).
//! 3. [`policy`]: the policy file a learner writes
//!    ([`policy::PolicyCheckpoint`]) and the [`policy::Policy`] trait every
//!    actor implements;
//! 4. evaluation, also in [`policy`]: seeded, parallel rollouts of any
//!    policy in any environment of its family
//!    ([`policy::evaluate_parallel`]);
//! 5. [`experiments`]: the paper's experiments as cached, parallel sweeps
//!    over methods, numbers of trajectories and seeds, and their report.
//!
//! Beside the pipeline: the DQN experts that generate the demonstrations
//! ([`experts`]), the per-task facts ([`tasks`]) and the progress sink every
//! long computation reports to ([`progress`]). The `ibc` command-line tool
//! (`src/bin/ibc`) drives every stage.

#![warn(missing_docs)]

mod atomic;
pub mod data;
pub mod experiments;
pub mod experts;
mod jsonfile;
pub mod methods;
pub mod nn;
pub mod policy;
pub mod progress;
pub mod stats;
pub mod tasks;

pub use atomic::{check_writable, check_writable_dir, write_atomic};
pub use ibc_envs as envs;

/// The demonstration datasets by the name of what they hold: an alias of
/// [`data`] (`ibc_agent::dataset::Dataset` is [`data::Dataset`]).
pub use data as dataset;
/// The training entry point by the name of what it does: an alias of
/// [`methods`] (`ibc_agent::train::train` is [`methods::train()`]).
pub use methods as train;
