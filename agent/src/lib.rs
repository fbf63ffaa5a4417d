//! # ibc-agent
//!
//! Offline imitation learners evaluated in unseen environments: the
//! demonstration datasets ([`dataset`]: Minari's arrow layout, written and
//! read in Rust, and their collection), the DQN experts that generate them
//! ([`dqn`], [`expert`]), the offline learners on one shared layer
//! ([`learner`]: BC and BC+IRMv1 in [`bc`], CCIL in [`ccil`], policy files
//! in [`checkpoint`], one entry point in [`train`]), parallel evaluation
//! ([`rollout`]), Invariant Behavioral Cloning ([`ibc`]: the NF-iVAE with
//! SSM-VR, phase 2's parent discovery in [`parents`] on the FCIT test of
//! [`fcit`], the invariant policy), the paper's experiments as cached,
//! parallel sweeps ([`reproduce`]), and the `ibc` command-line tool.

#![warn(missing_docs)]

pub mod atomic;
pub mod bc;
pub mod ccil;
pub mod checkpoint;
pub mod dataset;
pub mod dqn;
pub mod expert;
pub mod fcit;
pub mod gif;
pub mod ibc;
pub mod jsonfile;
pub mod learner;
pub mod nn;
pub mod parents;
pub mod policy;
pub mod progress;
pub mod reproduce;
pub mod rollout;
pub mod tasks;
pub mod train;

pub use ibc_envs as envs;
