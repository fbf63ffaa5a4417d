//! Where demonstrations come from: the DQN experts ([`dqn`]) and their
//! weight files ([`Expert`]; the shipped ones in [`shipped`], their recipes
//! in [`recipe`]).

pub mod dqn;
mod file;

pub use file::{Evaluation, Expert, ExpertError, FORMAT, TrainingRecord, VERSION, recipe, shipped};
