//! The networks: small MLPs as burn modules and their plain f32 inference
//! twins ([`Mlp`], [`DenseMlp`]), forward-mode jets through an MLP for
//! IBC's SSM-VR loss ([`jet`]), the policy network every offline learner
//! trains and its dense twin ([`PolicyNet`], [`DensePolicyNet`]), and the
//! losses ([`cross_entropy`], the IRMv1 gradient [`irm_scale_gradient`]).

pub mod jet;
mod loss;
mod mlp;
mod policy_net;

pub use loss::{cross_entropy, irm_scale_gradient, scalar};
pub use mlp::{Activation, DenseLayer, DenseMlp, Mlp, MlpConfig, NnError, Scratch, argmax, cpu};
pub use policy_net::{DensePolicyNet, PolicyNet, PolicyNetConfig, PolicyScratch, greedy};
