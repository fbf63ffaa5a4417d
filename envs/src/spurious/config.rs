//! How the spurious dims of every environment are built, as the user
//! configures them, and the checks against a task.

use serde::{Deserialize, Serialize};

use crate::error::EnvError;

/// Default noise std of the spurious dims (the paper's 0.001).
pub const DEFAULT_NOISE_STD: f64 = 0.001;

/// The largest finite float32, as f64.
const F32_MAX: f64 = f32::MAX as f64;

/// de Haan et al. (2019)'s copycat case: observation dims that hold the
/// previous action. One dim for a `Discrete` space (the action index), one
/// per action dim for a `Box` space (the action as the task applied it,
/// clipped to the bounds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CopycatConfig {
    /// The environments whose dims copy the previous action; `None` means
    /// every environment (training and unseen). In the others the dims read
    /// `fill`.
    pub envs: Option<Vec<u32>>,
    /// The value of the dims right after reset (there is no previous action
    /// yet) and in the environments that do not copy. Must be finite as an
    /// f32.
    pub fill: f64,
}

impl Default for CopycatConfig {
    fn default() -> Self {
        Self { envs: None, fill: 0.0 }
    }
}

impl CopycatConfig {
    /// Whether the dims of environment `e` copy the previous action.
    pub fn copies_in(&self, e: u32) -> bool {
        self.envs.as_ref().is_none_or(|envs| envs.contains(&e))
    }

    /// Checks `fill`.
    pub fn validate(&self) -> Result<(), EnvError> {
        if !(self.fill.is_finite() && (self.fill as f32).is_finite()) {
            return Err(EnvError::InvalidConfig(format!(
                "copycat fill must be a finite float32 value, got {}",
                self.fill
            )));
        }
        Ok(())
    }
}

/// The entangled observation mode: one fixed orthogonal matrix `A` (the
/// same in every environment, a function of the task id, the seed and the
/// number of dims) mixes the whole observation but the indicator,
/// `x' = [A x[:-1], e]`, so no single coordinate is the true state (see
/// [`entangle_matrix`](super::entangle_matrix)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EntangleConfig {
    /// The seed of the matrix (combined with the task id, so each task has
    /// its own).
    pub seed: u64,
}

/// How the spurious dims of every environment are built.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpuriousConfig {
    /// Indices into `s` of the dims the spurious dims mix; `None` means the
    /// last three.
    pub source_dims: Option<Vec<usize>>,
    /// Number of spurious dims `k`.
    pub num_spurious: usize,
    /// Mixing matrices of the training environments, each row-major with
    /// `len(source_dims)` rows and `k` columns. Environment `e` uses matrix
    /// `e`; environments past the end are unseen.
    pub train_mixing: Vec<Vec<f64>>,
    /// Std of the Gaussian noise added to each spurious dim.
    pub noise_std: f64,
    /// Whether to append the environment indicator `e`.
    pub indicator: bool,
    /// Previous-action dims (de Haan's copycat case) after the spurious
    /// dims; `None` leaves them out.
    pub copycat: Option<CopycatConfig>,
    /// Entangled observations: `None` (the default) leaves the observation
    /// as it is; `Some` mixes everything but the indicator with one fixed
    /// orthogonal matrix. Left out of the serialization when `None`, so
    /// configurations without it serialize as before.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub entangle: Option<EntangleConfig>,
}

impl Default for SpuriousConfig {
    fn default() -> Self {
        let identity = vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let m1 = vec![2.0, 1.0, 1.0, 1.0, 2.0, 1.0, 1.0, 1.0, 2.0];
        Self {
            source_dims: None,
            num_spurious: 3,
            train_mixing: vec![identity, m1],
            noise_std: DEFAULT_NOISE_STD,
            indicator: true,
            copycat: None,
            entangle: None,
        }
    }
}

impl SpuriousConfig {
    /// The number of training environments.
    pub fn num_train_envs(&self) -> usize {
        self.train_mixing.len()
    }

    /// The source dims for a task with `obs_dim` true dims.
    pub fn resolved_source_dims(&self, obs_dim: usize) -> Result<Vec<usize>, EnvError> {
        let dims = match &self.source_dims {
            Some(d) => d.clone(),
            None => {
                if obs_dim < 3 {
                    return Err(EnvError::InvalidConfig(format!(
                        "the default source dims are the last three, but the task has only {obs_dim} dims"
                    )));
                }
                (obs_dim - 3..obs_dim).collect()
            }
        };
        if dims.is_empty() {
            return Err(EnvError::InvalidConfig("source_dims must not be empty".into()));
        }
        if let Some(&bad) = dims.iter().find(|&&d| d >= obs_dim) {
            return Err(EnvError::InvalidConfig(format!(
                "source dim {bad} is out of range for a task with {obs_dim} dims"
            )));
        }
        Ok(dims)
    }

    /// Checks the configuration against a task with `obs_dim` true dims.
    ///
    /// `num_spurious` may be 0 only with `copycat` (the previous action is
    /// then the only nuisance besides the indicator); with no spurious dims
    /// there is nothing to mix, and only the number of `train_mixing`
    /// matrices is used (the number of training environments), not their
    /// entries.
    pub fn validate(&self, obs_dim: usize) -> Result<(), EnvError> {
        let d = self.resolved_source_dims(obs_dim)?.len();
        let k = self.num_spurious;
        if let Some(c) = &self.copycat {
            c.validate()?;
        }
        if k == 0 && self.copycat.is_none() {
            return Err(EnvError::InvalidConfig(
                "num_spurious must be at least 1 (0 is allowed only with copycat)".into(),
            ));
        }
        // Copycat's nuisance is a copy of the previous action: entangling it
        // with the state would hide the copy that case is about, and leave
        // no spurious dims whose mixing varies across environments.
        if k == 0 && self.entangle.is_some() {
            return Err(EnvError::InvalidConfig(
                "entangle needs spurious dims (num_spurious >= 1): with copycat only there is no mixed nuisance to entangle"
                    .into(),
            ));
        }
        if k > d {
            return Err(EnvError::InvalidConfig(format!(
                "num_spurious ({k}) exceeds the number of source dims ({d}): unseen environments mix with orthonormal columns"
            )));
        }
        // Observations are float32: a value past its range would read inf.
        if !(self.noise_std >= 0.0 && self.noise_std <= F32_MAX) {
            return Err(EnvError::InvalidConfig(format!(
                "noise_std must be finite (as a float32) and non-negative, got {}",
                self.noise_std
            )));
        }
        for (e, m) in self.train_mixing.iter().enumerate().filter(|_| k > 0) {
            if m.len() != d * k {
                return Err(EnvError::InvalidConfig(format!(
                    "train_mixing[{e}] has {} entries, expected len(source_dims) x num_spurious = {d} x {k} = {} \
                     (the default matrices are 3 x 3: other shapes need their own train_mixing)",
                    m.len(),
                    d * k
                )));
            }
            if m.iter().any(|v| !v.is_finite() || v.abs() > F32_MAX) {
                return Err(EnvError::InvalidConfig(format!(
                    "train_mixing[{e}] has a non-finite entry (or one past the float32 range)"
                )));
            }
        }
        Ok(())
    }
}
