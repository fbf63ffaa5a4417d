//! [`Spurious`]: any [`Env`] with the injection of one environment index.

use super::{SpuriousConfig, SpuriousInjection};
use crate::env::{Action, Env, Info, ResetOptions, Step};
use crate::error::EnvError;
use crate::render::RgbImage;
use crate::seeding::{Pcg64, Seed};
use crate::spaces::{BoxSpace, Space};

/// Wraps any [`Env`] with the injection of one environment index.
#[derive(Debug, Clone)]
pub struct Spurious<E: Env> {
    inner: E,
    injection: SpuriousInjection,
    noise: Pcg64,
    noise_seeded: bool,
    space: BoxSpace,
    obs: Vec<f32>,
    /// The previous-action values (copycat; empty without).
    prev: Vec<f32>,
    /// The un-entangled observation (entangled mode; empty without).
    scratch: Vec<f32>,
}

impl<E: Env> Spurious<E> {
    /// Environment `env_index` of `inner` under `config`.
    pub fn new(inner: E, env_index: u32, config: &SpuriousConfig) -> Result<Self, EnvError> {
        let base = inner.observation_space().clone();
        let injection =
            SpuriousInjection::with_action_space(inner.id(), base.dim(), inner.action_space(), env_index, config)?;
        let space = injection.observation_space(&base);
        Ok(Self {
            obs: vec![0.0; injection.obs_dim()],
            prev: injection.initial_prev(),
            scratch: vec![0.0; injection.scratch_len()],
            inner,
            injection,
            noise: Pcg64::from_seed(0),
            noise_seeded: false,
            space,
        })
    }

    /// The entangling matrix `A` (row-major, over every dim but the
    /// indicator), or `None` when not entangled.
    pub fn entangle_matrix(&self) -> Option<&[f64]> {
        self.injection.entangle_matrix()
    }

    /// The injection in use (mixing matrix, noise, indicator).
    pub fn injection(&self) -> &SpuriousInjection {
        &self.injection
    }

    /// The wrapped environment.
    pub fn inner(&self) -> &E {
        &self.inner
    }

    /// Mutable access to the wrapped environment.
    pub fn inner_mut(&mut self) -> &mut E {
        &mut self.inner
    }

    /// The noise generator.
    pub fn noise_rng(&self) -> &Pcg64 {
        &self.noise
    }

    /// The values of the previous-action dims (copycat): `fill` after reset,
    /// else what the last step's action left there. Empty without copycat.
    pub fn prev_action(&self) -> &[f32] {
        &self.prev
    }
}

impl<E: Env> Env for Spurious<E> {
    fn id(&self) -> &str {
        self.inner.id()
    }
    fn observation_space(&self) -> &BoxSpace {
        &self.space
    }
    fn action_space(&self) -> &Space {
        self.inner.action_space()
    }
    fn reset(&mut self, seed: Option<u64>, options: &ResetOptions) -> Result<(&[f32], Info), EnvError> {
        match seed {
            Some(s) => self.reseed(&Seed::from(s)),
            None if !self.noise_seeded => {
                self.noise = Pcg64::from_os_entropy();
                self.noise_seeded = true;
            }
            None => {}
        }
        let (s, info) = self.inner.reset(None, options)?;
        self.injection.clear_prev(&mut self.prev);
        self.injection
            .inject_with_prev_into(s, &self.prev, &mut self.noise, &mut self.scratch, &mut self.obs);
        Ok((&self.obs, info))
    }
    fn reseed(&mut self, seed: &Seed) {
        self.noise = SpuriousInjection::noise_rng(seed);
        self.noise_seeded = true;
        self.inner.reseed(seed);
    }
    #[inline]
    fn step(&mut self, action: Action<'_>) -> Result<Step<'_>, EnvError> {
        let st = self.inner.step(action)?;
        self.injection.record_action(action, &mut self.prev);
        self.injection
            .inject_with_prev_into(st.obs, &self.prev, &mut self.noise, &mut self.scratch, &mut self.obs);
        Ok(Step {
            obs: &self.obs,
            reward: st.reward,
            terminated: st.terminated,
            truncated: st.truncated,
            info: st.info,
        })
    }
    fn render(&self) -> Result<RgbImage, EnvError> {
        self.inner.render()
    }
    fn np_random(&self) -> &Pcg64 {
        self.inner.np_random()
    }
    fn np_random_mut(&mut self) -> &mut Pcg64 {
        self.inner.np_random_mut()
    }
    fn close(&mut self) {
        self.inner.close()
    }
    fn true_cause_mask(&self) -> Vec<bool> {
        self.injection.true_cause_mask()
    }
    fn snapshot(&self) -> serde_json::Value {
        serde_json::json!({
            "inner": self.inner.snapshot(),
            "noise": crate::env::state_value(self.noise.state()),
            "noise_seeded": self.noise_seeded,
            "obs": self.obs,
            "prev": self.prev,
        })
    }
    fn restore(&mut self, v: &serde_json::Value) -> Result<(), EnvError> {
        let inner = crate::env::sub_snapshot(v, "inner")?;
        let noise: crate::seeding::Pcg64State = crate::env::field(v, "noise")?;
        let noise_seeded = crate::env::field(v, "noise_seeded")?;
        let obs: Vec<f32> = crate::env::field(v, "obs")?;
        if obs.len() != self.obs.len() {
            return Err(EnvError::InvalidConfig(format!(
                "snapshot observation has {} dims, expected {}",
                obs.len(),
                self.obs.len()
            )));
        }
        // Absent in snapshots taken before copycat existed: `fill`.
        let prev: Vec<f32> = match v.get("prev") {
            Some(_) => crate::env::field(v, "prev")?,
            None => self.injection.initial_prev(),
        };
        if prev.len() != self.prev.len() {
            return Err(EnvError::InvalidConfig(format!(
                "snapshot has {} previous-action dims, expected {}",
                prev.len(),
                self.prev.len()
            )));
        }
        self.inner.restore(inner)?;
        self.noise.set_state(noise);
        self.noise_seeded = noise_seeded;
        self.obs = obs;
        self.prev = prev;
        Ok(())
    }
}
