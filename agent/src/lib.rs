//! # ibc-agent
//!
//! Offline imitation learners evaluated in unseen environments. This crate
//! currently re-exports the environment layer; the learners land with their
//! own issues.

#![warn(missing_docs)]

pub use ibc_envs as envs;
