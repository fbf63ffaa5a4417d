//! The statistics the pipeline relies on: the fast conditional
//! independence test behind IBC's phase 2 ([`fcit`]) and the
//! identifiability metric of phase 1's latents ([`mcc`]).

pub mod fcit;
pub mod mcc;
