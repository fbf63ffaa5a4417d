//! # ibc-agent
//!
//! Offline imitation learners evaluated in unseen environments, the DQN
//! experts that generate their demonstrations, and the `ibc` command-line
//! tool.

#![warn(missing_docs)]

pub use ibc_envs as envs;

pub mod atomic;
pub mod dqn;
pub mod expert;
pub mod gif;
pub mod nn;
pub mod policy;
pub mod rollout;
pub mod tasks;
