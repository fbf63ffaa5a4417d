//! # ibc-envs
//!
//! Gymnasium-compatible control tasks for research on causal confusion in
//! imitation learning: CartPole-v1 and Acrobot-v1 bit for bit with
//! gymnasium 1.4, LunarLander-v3 (and its continuous variant) on rapier2d
//! following every rule of gymnasium's Box2D version ([`lunar_lander`]),
//! multi-environment versions of any task with spurious
//! correlates injected into the observation ([`spurious`]), numpy-exact
//! seeding ([`seeding`]), and a native vector env ([`vector`]).
//!
//! ## Modules
//!
//! - The tasks, one per module: [`cartpole`], [`acrobot`] and
//!   [`lunar_lander`]. Each module doc states the task's spaces, reward,
//!   start state, episode end, arguments and versions, gymnasium style; its
//!   constants stand at its top and its frames are drawn in its own
//!   `render` submodule.
//! - [`env`](mod@env): what a task implements ([`Dynamics`]), the gymnasium-like
//!   [`Env`] API over it ([`TaskEnv`]) and the time limit ([`TimeLimit`]).
//! - [`spurious`]: the injected observation dims of environment `e`
//!   (configuration, copycat dims, the injection, the [`Spurious`] wrapper).
//! - [`vector`]: `N` copies stepped in one call, with gymnasium's autoreset.
//! - [`registry`]: task ids and [`EnvSpec`], and [`make`]/[`make_vec`]
//!   building what a spec describes.
//! - [`seeding`]: numpy's `SeedSequence` and `PCG64`, bit for bit.
//! - [`spaces`], [`error`] and [`render`]: the spaces, the error type, and
//!   [`RgbImage`] with the drawing primitives the scenes share.
//!
//! ```
//! use ibc_envs::{Action, CartPole, Env, ResetOptions, Spurious, SpuriousConfig, TaskEnv, TimeLimit};
//!
//! // Training environment 1 of spurious CartPole, with gymnasium's time limit.
//! let plain = TimeLimit::new(TaskEnv::new(CartPole::default()), 500);
//! let mut env = Spurious::new(plain, 1, &SpuriousConfig::default()).unwrap();
//! let (obs, _) = env.reset(Some(42), &ResetOptions::default()).unwrap();
//! assert_eq!(obs.len(), 8); // 4 true dims, 3 spurious, the indicator
//! let step = env.step(Action::Discrete(1)).unwrap();
//! assert_eq!(step.reward, 1.0);
//! ```

#![warn(missing_docs)]

pub mod acrobot;
pub mod cartpole;
pub mod env;
pub mod error;
pub mod lunar_lander;
pub mod registry;
pub mod render;
pub mod seeding;
pub mod spaces;
pub mod spurious;
pub mod vector;

pub use acrobot::{Acrobot, AcrobotConfig};
pub use cartpole::{CartPole, CartPoleConfig};
pub use env::{Action, Dynamics, Env, Info, ResetOptions, Step, TaskEnv, TimeLimit, Transition};
pub use error::EnvError;
pub use lunar_lander::{LunarLander, LunarLanderConfig};
pub use registry::{BatchEnv, EnvSpec, Task, make, make_vec};
pub use render::RgbImage;
pub use seeding::{Pcg64, Seed, SeedSequence};
pub use spaces::{BoxSpace, Discrete, Space};
pub use spurious::{
    CopycatConfig, CopycatInjection, EntangleConfig, EntangleInjection, Spurious, SpuriousConfig, SpuriousInjection,
};
pub use vector::{AutoresetMode, BatchAction, RngMode, VectorConfig, VectorEnv};
