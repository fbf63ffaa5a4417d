//! # ibc-agent
//!
//! Offline imitation learners evaluated in unseen environments. So far this
//! crate holds the demonstration datasets ([`dataset`]: Minari's arrow
//! layout, written and read in Rust, and their collection) and re-exports the
//! environment layer; the learners land with their own issues.

#![warn(missing_docs)]

pub mod dataset;

pub use ibc_envs as envs;
