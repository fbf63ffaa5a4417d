//! CartPole-v1, bit for bit with gymnasium 1.4's `CartPoleEnv`.
//!
//! A pole is attached by an un-actuated joint to a cart moving on a
//! frictionless track; the agent pushes the cart left or right.
//!
//! - **Action space**: `Discrete(2)`: 0 pushes the cart left, 1 right
//!   (a force of 10 N).
//! - **Observation space**: `Box([-4.8, -inf, -0.41887903, -inf],
//!   [4.8, inf, 0.41887903, inf], float32)`: cart position, cart velocity,
//!   pole angle, pole angular velocity.
//! - **Reward**: +1 for every step, including the terminating one; with
//!   `sutton_barto_reward`, 0 per step and -1 on termination. Steps taken
//!   after termination give 0 (-1 with `sutton_barto_reward`) and warn once.
//! - **Start state**: four uniform draws in (-0.05, 0.05) from the
//!   environment's generator; reset options `low`/`high` change the bounds.
//! - **Episode end**: terminated when |x| > 2.4 or |theta| > 12 degrees;
//!   truncated after 500 steps by the time limit (a wrapper concern).
//! - **Arguments**: [`CartPoleConfig::sutton_barto_reward`].
//! - **Physical attributes**: [`CartPolePhysics`], gymnasium's `gravity`,
//!   `masscart`, ..., `x_threshold`, which a caller may change between steps
//!   as assigning `env.unwrapped.gravity` does in gymnasium (the observation
//!   space keeps its bounds; `total_mass` and `polemass_length` are
//!   attributes of their own, not recomputed).
//!
//! The dynamics are evaluated in f64 in exactly gymnasium's order (explicit
//! Euler with the old velocities, no fused multiply-add), so trajectories
//! match gymnasium's to the last bit. Observations are the state cast to f32.
//!
//! Version history: v1 raised the time limit to 500 (gymnasium); this port
//! follows gymnasium 1.4.0, including `sutton_barto_reward` (gymnasium 1.0).

pub mod render;

use serde::{Deserialize, Serialize};

use crate::env::{Action, Dynamics, Info, ResetOptions, Transition};
use crate::error::EnvError;
use crate::render::RgbImage;

use crate::seeding::Pcg64;
use crate::spaces::{BoxSpace, Discrete, Space};
use render::render_cartpole_scene;

/// Gravity (m/s^2).
pub const GRAVITY: f64 = 9.8;
/// Mass of the cart (kg).
pub const MASS_CART: f64 = 1.0;
/// Mass of the pole (kg).
pub const MASS_POLE: f64 = 0.1;
/// Half the pole's length (m).
pub const HALF_LENGTH: f64 = 0.5;
/// Magnitude of the push (N).
pub const FORCE_MAG: f64 = 10.0;
/// Seconds between state updates.
pub const TAU: f64 = 0.02;
/// Cart position beyond which the episode terminates (m).
pub const X_THRESHOLD: f64 = 2.4;
/// Default time limit of CartPole-v1.
pub const MAX_EPISODE_STEPS: u32 = 500;
/// Reward threshold of CartPole-v1 in gymnasium's registry.
pub const REWARD_THRESHOLD: f64 = 475.0;

/// Mass of cart and pole (kg), `masspole + masscart` as gymnasium sums it.
pub const TOTAL_MASS: f64 = MASS_POLE + MASS_CART;
/// `masspole * length` (kg m), as gymnasium computes it.
pub const POLEMASS_LENGTH: f64 = MASS_POLE * HALF_LENGTH;
/// gymnasium's `kinematics_integrator`: explicit Euler, the only one ported.
pub const KINEMATICS_INTEGRATOR: &str = "euler";
/// Pole angle beyond which the episode terminates: `12 * 2 * pi / 360` rad.
pub const THETA_THRESHOLD: f64 = 12.0 * 2.0 * std::f64::consts::PI / 360.0;

const WARN_AFTER_TERMINATED: &str = "You are calling 'step()' even though this environment has already returned terminated = True. You should always call 'reset()' once you receive 'terminated = True' -- any further steps are undefined behavior.";

/// CartPole's arguments (gymnasium `make` kwargs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CartPoleConfig {
    /// Reward 0 per step and -1 on termination (Sutton and Barto's original).
    pub sutton_barto_reward: bool,
}

/// The physical attributes gymnasium's `CartPoleEnv` reads at every step,
/// under its names. gymnasium computes `total_mass` and `polemass_length`
/// once in `__init__`, so assigning `masspole` leaves them as they were: here
/// too each field stands alone.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CartPolePhysics {
    /// Gravity (m/s^2), `gravity`.
    pub gravity: f64,
    /// Mass of the cart (kg), `masscart`.
    pub masscart: f64,
    /// Mass of the pole (kg), `masspole`.
    pub masspole: f64,
    /// `total_mass` (kg).
    pub total_mass: f64,
    /// Half the pole's length (m), `length`.
    pub length: f64,
    /// `polemass_length` (kg m).
    pub polemass_length: f64,
    /// Magnitude of the push (N), `force_mag`.
    pub force_mag: f64,
    /// Seconds between state updates, `tau`.
    pub tau: f64,
    /// `kinematics_integrator == "euler"`: explicit Euler; otherwise
    /// gymnasium's semi-implicit Euler.
    pub euler: bool,
    /// Pole angle beyond which the episode terminates (rad),
    /// `theta_threshold_radians`.
    pub theta_threshold_radians: f64,
    /// Cart position beyond which the episode terminates (m), `x_threshold`.
    pub x_threshold: f64,
}

impl Default for CartPolePhysics {
    fn default() -> Self {
        Self::GYMNASIUM
    }
}

impl CartPolePhysics {
    /// gymnasium's values (the constants of this module).
    pub const GYMNASIUM: Self = Self {
        gravity: GRAVITY,
        masscart: MASS_CART,
        masspole: MASS_POLE,
        total_mass: TOTAL_MASS,
        length: HALF_LENGTH,
        polemass_length: POLEMASS_LENGTH,
        force_mag: FORCE_MAG,
        tau: TAU,
        euler: true,
        theta_threshold_radians: THETA_THRESHOLD,
        x_threshold: X_THRESHOLD,
    };

    /// One step of the physics with these attributes, gymnasium's exact
    /// arithmetic (`CartPoleEnv.step`).
    #[inline(always)]
    pub fn step(&self, s: [f64; 4], push_right: bool) -> [f64; 4] {
        let [x, x_dot, theta, theta_dot] = s;
        let force = if push_right { self.force_mag } else { -self.force_mag };
        let costheta = theta.cos();
        let sintheta = theta.sin();
        let temp = (force + self.polemass_length * (theta_dot * theta_dot) * sintheta) / self.total_mass;
        let thetaacc = (self.gravity * sintheta - costheta * temp)
            / (self.length * (4.0 / 3.0 - self.masspole * (costheta * costheta) / self.total_mass));
        let xacc = temp - self.polemass_length * thetaacc * costheta / self.total_mass;
        let tau = self.tau;
        if self.euler {
            [
                x + tau * x_dot,
                x_dot + tau * xacc,
                theta + tau * theta_dot,
                theta_dot + tau * thetaacc,
            ]
        } else {
            let x_dot = x_dot + tau * xacc;
            let theta_dot = theta_dot + tau * thetaacc;
            [x + tau * x_dot, x_dot, theta + tau * theta_dot, theta_dot]
        }
    }

    /// gymnasium's termination test with these thresholds.
    #[inline(always)]
    pub fn is_terminal(&self, s: &[f64; 4]) -> bool {
        let (xt, tt) = (self.x_threshold, self.theta_threshold_radians);
        s[0] < -xt || s[0] > xt || s[2] < -tt || s[2] > tt
    }
}

/// CartPole's state and dynamics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CartPole {
    config: CartPoleConfig,
    state: Option<[f64; 4]>,
    steps_beyond_terminated: Option<u32>,
    /// Absent from snapshots taken before the attributes could change.
    #[serde(default)]
    physics: CartPolePhysics,
}

impl CartPole {
    /// A CartPole with the given arguments; it has no state until reset.
    pub fn new(config: CartPoleConfig) -> Self {
        Self {
            config,
            state: None,
            steps_beyond_terminated: None,
            physics: CartPolePhysics::default(),
        }
    }

    /// The physical attributes the next steps use.
    pub fn physics_params(&self) -> &CartPolePhysics {
        &self.physics
    }

    /// Changes the physical attributes, from the next step on (as assigning
    /// them on gymnasium's env does).
    pub fn set_physics_params(&mut self, physics: CartPolePhysics) {
        self.physics = physics;
    }

    /// The arguments.
    pub fn config(&self) -> &CartPoleConfig {
        &self.config
    }

    /// The f64 state `[x, x_dot, theta, theta_dot]`, if reset.
    pub fn state(&self) -> Option<[f64; 4]> {
        self.state
    }

    /// Sets the state (as assigning `env.unwrapped.state` does in gymnasium)
    /// and clears the termination bookkeeping.
    pub fn set_state(&mut self, state: [f64; 4]) {
        self.state = Some(state);
        self.steps_beyond_terminated = None;
    }

    /// One Euler step of the physics with gymnasium's default attributes,
    /// its exact arithmetic.
    #[inline(always)]
    pub fn physics(s: [f64; 4], push_right: bool) -> [f64; 4] {
        CartPolePhysics::GYMNASIUM.step(s, push_right)
    }

    /// gymnasium's termination test on a state, with the default thresholds.
    #[inline(always)]
    pub fn is_terminal(s: &[f64; 4]) -> bool {
        s[0] < -X_THRESHOLD || s[0] > X_THRESHOLD || s[2] < -THETA_THRESHOLD || s[2] > THETA_THRESHOLD
    }

    /// The observation space (shared with the vector env).
    pub fn space() -> BoxSpace {
        let high = [
            (X_THRESHOLD * 2.0) as f32,
            f32::INFINITY,
            (THETA_THRESHOLD * 2.0) as f32,
            f32::INFINITY,
        ];
        BoxSpace::new(high.iter().map(|h| -h).collect(), high.to_vec())
    }
}

impl Default for CartPole {
    fn default() -> Self {
        Self::new(CartPoleConfig::default())
    }
}

/// Validates a CartPole action: an integer in {0, 1}.
#[inline(always)]
pub(crate) fn discrete_action(action: Action<'_>, n: i64) -> Result<i64, EnvError> {
    match action {
        Action::Discrete(a) if (0..n).contains(&a) => Ok(a),
        other => Err(EnvError::InvalidAction {
            action: other.to_string(),
            space: Discrete::new(n).to_string(),
        }),
    }
}

impl Dynamics for CartPole {
    fn id(&self) -> &'static str {
        "CartPole-v1"
    }
    fn observation_space(&self) -> BoxSpace {
        Self::space()
    }
    fn action_space(&self) -> Space {
        Space::Discrete(Discrete::new(2))
    }
    fn reset(&mut self, rng: &mut Pcg64, options: &ResetOptions) -> Result<(), EnvError> {
        let (low, high) = options.bounds(-0.05, 0.05)?;
        let mut s = [0.0; 4];
        for v in &mut s {
            *v = rng.uniform(low, high);
        }
        self.set_state(s);
        Ok(())
    }
    #[inline]
    fn step(&mut self, action: Action<'_>, rng: &mut Pcg64) -> Result<Transition, EnvError> {
        discrete_action(action, 2)?;
        if self.state.is_none() {
            return Err(EnvError::ResetNeeded);
        }
        Ok(self.step_valid(action, rng))
    }
    #[inline]
    fn step_valid(&mut self, action: Action<'_>, _rng: &mut Pcg64) -> Transition {
        let push_right = matches!(action, Action::Discrete(1));
        let Some(s) = self.state else {
            return Transition::default();
        };
        let next = self.physics.step(s, push_right);
        self.state = Some(next);
        let terminated = self.physics.is_terminal(&next);
        let sb = self.config.sutton_barto_reward;
        let mut info = Info::default();
        let reward = if !terminated {
            if sb { 0.0 } else { 1.0 }
        } else {
            match self.steps_beyond_terminated {
                None => {
                    self.steps_beyond_terminated = Some(0);
                    if sb { -1.0 } else { 1.0 }
                }
                Some(n) => {
                    if n == 0 {
                        info.warning = Some(WARN_AFTER_TERMINATED);
                    }
                    self.steps_beyond_terminated = Some(n.saturating_add(1));
                    if sb { -1.0 } else { 0.0 }
                }
            }
        };
        Transition {
            reward,
            terminated,
            info,
        }
    }
    #[inline]
    fn observe(&self, out: &mut [f32]) {
        if let Some(s) = &self.state {
            for (o, v) in out.iter_mut().zip(s) {
                *o = *v as f32;
            }
        }
    }
    fn has_state(&self) -> bool {
        self.state.is_some()
    }
    fn render(&self) -> Result<RgbImage, EnvError> {
        let s = self.state.ok_or(EnvError::ResetNeeded)?;
        Ok(render_cartpole_scene(&s, self.physics.x_threshold, self.physics.length))
    }
    fn max_episode_steps(&self) -> u32 {
        MAX_EPISODE_STEPS
    }
    fn step_cost_hint_ns(&self) -> u32 {
        // Measured by `cargo bench -p ibc-envs` (BENCHMARKS.md).
        45
    }
    fn batched_reset(&self, options: &ResetOptions) -> Option<Result<(usize, f64, f64), EnvError>> {
        Some(options.bounds(-0.05, 0.05).map(|(l, h)| (4, l, h)))
    }
    fn reset_from_draws(&mut self, draws: &[f64]) {
        let mut s = [0.0; 4];
        s.copy_from_slice(&draws[..4]);
        self.set_state(s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{Env, TaskEnv};

    #[test]
    fn reset_seed_42_matches_gymnasium() {
        let mut env = TaskEnv::new(CartPole::default());
        env.reset(Some(42), &ResetOptions::default()).unwrap();
        assert_eq!(
            env.dynamics().state().unwrap(),
            [
                0.027395604855596334,
                -0.006112156024794771,
                0.03585979199113824,
                0.019736802905936393
            ]
        );
    }

    #[test]
    fn reward_after_termination_is_zero_and_warns_once() {
        let mut env = TaskEnv::new(CartPole::default());
        env.reset(Some(0), &ResetOptions::default()).unwrap();
        let mut steps = 0;
        while !env.step(Action::Discrete(1)).unwrap().terminated {
            steps += 1;
            assert!(steps < 500);
        }
        let s = env.step(Action::Discrete(1)).unwrap();
        assert_eq!((s.reward, s.info.warning.is_some()), (0.0, true));
        let s = env.step(Action::Discrete(1)).unwrap();
        assert_eq!((s.reward, s.info.warning.is_some()), (0.0, false));
    }

    #[test]
    fn sutton_barto_reward() {
        let mut env = TaskEnv::new(CartPole::new(CartPoleConfig {
            sutton_barto_reward: true,
        }));
        env.reset(Some(1), &ResetOptions::default()).unwrap();
        loop {
            let s = env.step(Action::Discrete(0)).unwrap();
            if s.terminated {
                assert_eq!(s.reward, -1.0);
                break;
            }
            assert_eq!(s.reward, 0.0);
        }
    }

    #[test]
    fn invalid_action_leaves_state() {
        let mut env = TaskEnv::new(CartPole::default());
        assert_eq!(env.step(Action::Discrete(0)).unwrap_err(), EnvError::ResetNeeded);
        env.reset(Some(3), &ResetOptions::default()).unwrap();
        let before = env.dynamics().state();
        assert!(matches!(
            env.step(Action::Discrete(2)),
            Err(EnvError::InvalidAction { .. })
        ));
        assert!(matches!(
            env.step(Action::Continuous(&[0.0])),
            Err(EnvError::InvalidAction { .. })
        ));
        assert_eq!(env.dynamics().state(), before);
        assert!(env.step(Action::Discrete(1)).is_ok());
    }

    #[test]
    fn default_physics_is_the_constant_physics() {
        let p = CartPolePhysics::default();
        let mut rng = Pcg64::from_seed(5);
        for _ in 0..1000 {
            let s = [(); 4].map(|_| rng.uniform(-3.0, 3.0));
            let push = rng.integers(0, 2) == 1;
            assert_eq!(p.step(s, push), CartPole::physics(s, push));
            assert_eq!(p.is_terminal(&s), CartPole::is_terminal(&s));
        }
    }

    #[test]
    fn semi_implicit_euler_uses_the_new_velocities() {
        let p = CartPolePhysics {
            euler: false,
            ..CartPolePhysics::default()
        };
        let s = [0.1, 0.2, 0.03, -0.4];
        let e = CartPolePhysics::default().step(s, true);
        let si = p.step(s, true);
        assert_eq!((si[1], si[3]), (e[1], e[3]));
        assert_eq!(si[0], s[0] + p.tau * si[1]);
        assert_eq!(si[2], s[2] + p.tau * si[3]);
    }

    #[test]
    fn changed_physics_changes_the_step_and_survives_a_snapshot() {
        let mut env = TaskEnv::new(CartPole::default());
        env.reset(Some(2), &ResetOptions::default()).unwrap();
        let mut other = env.clone();
        other.dynamics_mut().set_physics_params(CartPolePhysics {
            gravity: 20.0,
            ..CartPolePhysics::default()
        });
        let snap = other.snapshot();
        let mut restored = TaskEnv::new(CartPole::default());
        restored.restore(&snap).unwrap();
        assert_eq!(restored.dynamics().physics_params().gravity, 20.0);
        let a = env.step(Action::Discrete(1)).unwrap().obs.to_vec();
        let b = other.step(Action::Discrete(1)).unwrap().obs.to_vec();
        let c = restored.step(Action::Discrete(1)).unwrap().obs.to_vec();
        assert_ne!(a, b);
        assert_eq!(b, c);
        // A snapshot from before the attributes existed has the defaults.
        let mut old = env.snapshot();
        old["dynamics"].as_object_mut().unwrap().remove("physics");
        restored.restore(&old).unwrap();
        assert_eq!(*restored.dynamics().physics_params(), CartPolePhysics::default());
    }

    #[test]
    fn reset_options_bounds() {
        let mut env = TaskEnv::new(CartPole::default());
        let opts = ResetOptions {
            low: Some(-0.2),
            high: Some(-0.1),
        };
        env.reset(Some(0), &opts).unwrap();
        assert!(env.dynamics().state().unwrap().iter().all(|v| (-0.2..-0.1).contains(v)));
        let bad = ResetOptions {
            low: Some(0.5),
            high: Some(0.1),
        };
        assert!(matches!(env.reset(Some(0), &bad), Err(EnvError::InvalidOption(_))));
    }
}
