//! Spurious-correlate injection: multi-environment versions of any task.
//!
//! In environment `e` the observation is `x = [s, spurious(s, e), e]`, where
//! `s` is the task's own observation. The spurious dims are a linear mix of
//! some source dims of `s` plus Gaussian noise,
//! `spurious = s[source] @ M_e + N(0, noise_std^2)`, and the last dim is the
//! environment indicator `e`. They correlate with the expert's action in the
//! training environments, through a mixing that changes with `e`, so a
//! learner that leans on them fails in unseen environments.
//!
//! - Training environments (the paper's section 5): `M_0 = I_3`,
//!   `M_1 = 1 1^T + I_3`, over the last three dims of `s`, noise std 0.001.
//! - Unseen environments `e >= len(train_mixing)`: `M_e` holds the
//!   eigenvectors of `(A + A^T)/2 + 3 I` with `A ~ U[0, 1]^{d x d}` (a random
//!   orthonormal matrix, as the paper's test environment), drawn from a
//!   generator seeded by `(task id, e)` only, so the matrix of an environment
//!   is the same on every run and machine ([`unseen_mixing`]).
//! - The noise comes from a generator of its own, seeded from the reset seed
//!   through `SeedSequence(seed, spawn_key=(NOISE_STREAM,))`, so the true
//!   dims `s` stay bit-identical to the plain task's.
//!
//! - Optionally ([`CopycatConfig`]), de Haan et al. (2019)'s "copycat"
//!   nuisance: dims holding the *previous* action, between the spurious
//!   dims and the indicator, `x = [s, spurious, previous action, e]`. An
//!   expert's actions are autocorrelated, so the previous action predicts
//!   the next one in the demonstrations, yet copying it is no policy. The
//!   dims read `fill` right after reset (no previous action yet) and in the
//!   environments that do not copy.
//!
//! - Optionally ([`EntangleConfig`]), the entangled mode: one fixed
//!   orthogonal matrix `A`, the same in every environment, mixes the whole
//!   observation but the indicator, `x' = [A x[:-1], e]`, so no single
//!   coordinate is the true state ([`entangle_matrix`]). The true-cause
//!   mask is then undefined: [`SpuriousInjection::true_cause_mask`] reads
//!   all false.
//!
//! Every part is configurable ([`SpuriousConfig`]) and serializable.
//!
//! The configuration of every environment ([`SpuriousConfig`], with
//! [`CopycatConfig`]) is resolved for one environment index into a
//! [`SpuriousInjection`] (with its [`CopycatInjection`]), which writes the
//! injected observation; [`Spurious`] wraps any [`crate::Env`] with one, and
//! the vector env applies one to every copy.

mod config;
mod copycat;
mod entangle;
mod injection;
mod wrapper;

pub use config::{CopycatConfig, DEFAULT_NOISE_STD, EntangleConfig, SpuriousConfig};
pub use copycat::CopycatInjection;
pub use entangle::{ENTANGLE_STREAM, EntangleInjection, entangle_matrix};
pub use injection::{MIXING_STREAM, NOISE_STREAM, SpuriousInjection, unseen_mixing};
pub use wrapper::Spurious;
