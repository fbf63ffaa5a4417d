//! The second stage: the offline learners, demonstrations in, a policy
//! file out. Behavioral cloning and BC+IRMv1 ([`bc`]), CCIL ([`ccil`]) and
//! Invariant Behavioral Cloning with its three phases ([`ibc`]), behind one
//! typed layer: a [`Method`], its configuration ([`MethodConfig`]) and its
//! report ([`MethodReport`], whose [`MethodReport::headline`] is what the
//! command line and the sweeps print), trained by one entry point
//! ([`train()`]).

pub mod bc;
pub mod ccil;
pub mod ibc;
mod report;
mod train;

pub use crate::data::LearnError;
pub use crate::policy::Method;
pub use report::{Headline, MethodReport};
pub use train::{MethodConfig, Trained, check_width, demonstrations, train, train_with_progress};
