//! LunarLander's arguments, checked and warned about as gymnasium does.

use serde::{Deserialize, Serialize};

use crate::error::EnvError;

/// LunarLander's arguments (gymnasium `make` kwargs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LunarLanderConfig {
    /// Continuous actions (`LunarLanderContinuous-v3`).
    pub continuous: bool,
    /// Gravity (m/s^2), in (-12, 0).
    pub gravity: f64,
    /// Apply wind and turbulence while no leg touches the ground.
    pub enable_wind: bool,
    /// Maximum wind force (gymnasium recommends [0, 20]).
    pub wind_power: f64,
    /// Maximum turbulence torque (gymnasium recommends [0, 2]).
    pub turbulence_power: f64,
}

impl Default for LunarLanderConfig {
    fn default() -> Self {
        Self {
            continuous: false,
            gravity: -10.0,
            enable_wind: false,
            wind_power: 15.0,
            turbulence_power: 1.5,
        }
    }
}

impl LunarLanderConfig {
    /// gymnasium's argument check: `-12 < gravity < 0`. Non-finite wind or
    /// turbulence powers are rejected too (gymnasium would simulate NaNs).
    pub fn validate(&self) -> Result<(), EnvError> {
        if !(-12.0 < self.gravity && self.gravity < 0.0) {
            return Err(EnvError::InvalidConfig(format!(
                "gravity (current value: {}) must be between -12 and 0",
                self.gravity
            )));
        }
        if !self.wind_power.is_finite() || !self.turbulence_power.is_finite() {
            return Err(EnvError::InvalidConfig(format!(
                "wind_power ({}) and turbulence_power ({}) must be finite",
                self.wind_power, self.turbulence_power
            )));
        }
        Ok(())
    }

    /// The warnings gymnasium logs for these arguments (wind power outside
    /// [0, 20], turbulence power outside [0, 2]).
    pub fn warnings(&self) -> Vec<String> {
        let mut out = Vec::new();
        if 0.0 > self.wind_power || self.wind_power > 20.0 {
            out.push(format!(
                "wind_power value is recommended to be between 0.0 and 20.0, (current value: {})",
                self.wind_power
            ));
        }
        if 0.0 > self.turbulence_power || self.turbulence_power > 2.0 {
            out.push(format!(
                "turbulence_power value is recommended to be between 0.0 and 2.0, (current value: {})",
                self.turbulence_power
            ));
        }
        out
    }
}
