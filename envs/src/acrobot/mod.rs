//! Acrobot-v1, bit for bit with gymnasium 1.4's `AcrobotEnv`.
//!
//! Two links joined by an actuated joint hang from a fixed pivot; the goal is
//! to swing the free end above a target height.
//!
//! - **Action space**: `Discrete(3)`: torque -1, 0 or +1 on the joint between
//!   the links.
//! - **Observation space**: `Box([-1, -1, -1, -1, -4pi, -9pi],
//!   [1, 1, 1, 1, 4pi, 9pi], float32)`: cos and sin of both joint angles and
//!   both angular velocities.
//! - **Reward**: -1 per step, 0 on the terminal step.
//! - **Start state**: `uniform(-0.1, 0.1, 4)` cast to float32 (options
//!   `low`/`high` change the bounds); the state stays float32 until the first
//!   step.
//! - **Episode end**: terminated when `-cos(th1) - cos(th1 + th2) > 1`;
//!   truncated after 500 steps by the time limit.
//! - **Arguments**: none (book dynamics, no torque noise, as gymnasium).
//! - **Physical attributes**: [`AcrobotPhysics`], gymnasium's `dt`,
//!   `LINK_LENGTH_1`, ..., `torque_noise_max` and `book_or_nips`, which a
//!   caller may change between steps as assigning them on gymnasium's env
//!   does (the observation space keeps its bounds).
//!
//! One RK4 step of 0.2 s over gymnasium's `_dsdt` in its literal form
//! (e.g. `cos(th1 - pi/2)`), then angles wrapped to [-pi, pi] and velocities
//! clipped. The reset observation uses numpy's float32 sin/cos
//! ([`np_sin_f32`], [`np_cos_f32`]), which can differ by one ulp from the
//! correctly rounded value.

pub mod render;

use serde::{Deserialize, Serialize};

use crate::cartpole::discrete_action;
use crate::env::{Action, Dynamics, Info, ResetOptions, Transition};
use crate::error::EnvError;
use crate::render::RgbImage;

use crate::seeding::Pcg64;
use crate::spaces::{BoxSpace, Discrete, Space};
use render::render_acrobot_scene;

use std::f64::consts::PI;

/// Integration time step (s).
pub const DT: f64 = 0.2;
/// Length of link 1 (m).
pub const LINK_LENGTH_1: f64 = 1.0;
/// Length of link 2 (m).
pub const LINK_LENGTH_2: f64 = 1.0;
/// Mass of link 1 (kg).
pub const LINK_MASS_1: f64 = 1.0;
/// Mass of link 2 (kg).
pub const LINK_MASS_2: f64 = 1.0;
/// Position of link 1's centre of mass (m).
pub const LINK_COM_POS_1: f64 = 0.5;
/// Position of link 2's centre of mass (m).
pub const LINK_COM_POS_2: f64 = 0.5;
/// Moment of inertia of both links.
pub const LINK_MOI: f64 = 1.0;
/// Maximum angular velocity of joint 1.
pub const MAX_VEL_1: f64 = 4.0 * PI;
/// Maximum angular velocity of joint 2.
pub const MAX_VEL_2: f64 = 9.0 * PI;
/// The torques of the three actions.
pub const AVAIL_TORQUE: [f64; 3] = [-1.0, 0.0, 1.0];
/// Default time limit of Acrobot-v1.
pub const MAX_EPISODE_STEPS: u32 = 500;
/// Reward threshold of Acrobot-v1 in gymnasium's registry.
pub const REWARD_THRESHOLD: f64 = -100.0;
/// gymnasium's `torque_noise_max`: no noise on the applied torque.
pub const TORQUE_NOISE_MAX: f64 = 0.0;
/// gymnasium's `book_or_nips`: the book's dynamics, the only ones ported.
pub const BOOK_OR_NIPS: &str = "book";
const G: f64 = 9.8;

/// Acrobot's arguments. gymnasium's Acrobot-v1 takes none; the struct exists
/// so every task has a serializable configuration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AcrobotConfig {}

/// The state: float32 right after reset (as gymnasium's), float64 after.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum AcrobotState {
    /// The float32 start state.
    Reset([f32; 4]),
    /// The state after at least one step.
    Stepped([f64; 4]),
}

impl AcrobotState {
    /// The state as f64 `[theta1, theta2, dtheta1, dtheta2]`.
    pub fn as_f64(&self) -> [f64; 4] {
        match *self {
            AcrobotState::Reset(s) => s.map(f64::from),
            AcrobotState::Stepped(s) => s,
        }
    }
}

/// The physical attributes gymnasium's `AcrobotEnv` reads at every step
/// (class attributes there, which an instance may override), under its
/// names in snake case.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AcrobotPhysics {
    /// Integration time step (s), `dt`.
    pub dt: f64,
    /// `LINK_LENGTH_1` (m).
    pub link_length_1: f64,
    /// `LINK_LENGTH_2` (m); only drawn, as in gymnasium.
    pub link_length_2: f64,
    /// `LINK_MASS_1` (kg).
    pub link_mass_1: f64,
    /// `LINK_MASS_2` (kg).
    pub link_mass_2: f64,
    /// `LINK_COM_POS_1` (m).
    pub link_com_pos_1: f64,
    /// `LINK_COM_POS_2` (m).
    pub link_com_pos_2: f64,
    /// `LINK_MOI`, the moment of inertia of both links.
    pub link_moi: f64,
    /// `MAX_VEL_1`, the bound of joint 1's angular velocity.
    pub max_vel_1: f64,
    /// `MAX_VEL_2`, the bound of joint 2's angular velocity.
    pub max_vel_2: f64,
    /// `AVAIL_TORQUE`, the torques of the three actions.
    pub avail_torque: [f64; 3],
    /// `torque_noise_max`: when positive, every step adds
    /// `uniform(-torque_noise_max, torque_noise_max)` from the env's
    /// generator to the torque.
    pub torque_noise_max: f64,
    /// `book_or_nips == "nips"`: the paper's dynamics (no `dtheta1**2` term
    /// in `ddtheta2`); otherwise the book's.
    pub nips: bool,
}

impl Default for AcrobotPhysics {
    fn default() -> Self {
        Self::GYMNASIUM
    }
}

impl AcrobotPhysics {
    /// gymnasium's values (the constants of this module).
    pub const GYMNASIUM: Self = Self {
        dt: DT,
        link_length_1: LINK_LENGTH_1,
        link_length_2: LINK_LENGTH_2,
        link_mass_1: LINK_MASS_1,
        link_mass_2: LINK_MASS_2,
        link_com_pos_1: LINK_COM_POS_1,
        link_com_pos_2: LINK_COM_POS_2,
        link_moi: LINK_MOI,
        max_vel_1: MAX_VEL_1,
        max_vel_2: MAX_VEL_2,
        avail_torque: AVAIL_TORQUE,
        torque_noise_max: TORQUE_NOISE_MAX,
        nips: false,
    };
}

/// Acrobot's state and dynamics.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Acrobot {
    config: AcrobotConfig,
    state: Option<AcrobotState>,
    /// Absent from snapshots taken before the attributes could change.
    #[serde(default)]
    physics: AcrobotPhysics,
}

unsafe extern "C" {
    /// The C library's `pow`, which numpy's float64 scalar `**` calls.
    #[link_name = "pow"]
    fn libm_pow(x: f64, y: f64) -> f64;
}

/// `x**2` on a numpy float64 scalar: the C library's `pow(x, 2.0)`, which is
/// not always the correctly rounded `x * x`.
///
/// glibc documents its `pow` as accurate to 0.52 ulp in round-to-nearest.
/// So whenever the exact square lies within 0.45 ulp of `p = x * x` (its
/// rounding error `e` is computed exactly by Dekker's product), every other
/// double is more than 0.52 ulp away and `pow` must return `p` too; only the
/// remaining ~10% of inputs, near a rounding midpoint, call `pow` itself.
/// A test checks the shortcut against `pow` on millions of inputs.
#[inline(always)]
fn np_square(x: f64) -> f64 {
    let p = x * x;
    // Dekker's split keeps every partial product exact for |x| < 2^500.
    if p.is_normal() && p < 1e300 && p > 1e-290 {
        let c = 134_217_729.0 * x; // 2^27 + 1
        let xh = c - (c - x);
        let xl = x - xh;
        let e = ((xh * xh - p) + 2.0 * xh * xl) + xl * xl;
        let ulp = f64::from_bits(p.to_bits() & 0x7ff0_0000_0000_0000) * f64::EPSILON;
        if e.abs() < 0.45 * ulp {
            return p;
        }
    }
    libm_square(x)
}

/// `pow(x, 2.0)` from the C library, never folded into `x * x`.
#[inline(never)]
fn libm_square(x: f64) -> f64 {
    // SAFETY: `pow` is a pure C function on two doubles.
    unsafe { libm_pow(x, std::hint::black_box(2.0)) }
}

/// The attributes `_dsdt` reads, with the squares of the lengths
/// (`lc1**2`, ...: Python's `pow` on floats) taken once per step.
#[derive(Clone, Copy)]
struct DsdtParams {
    m1: f64,
    m2: f64,
    l1: f64,
    lc1: f64,
    lc2: f64,
    i: f64,
    lc1_sq: f64,
    l1_sq: f64,
    lc2_sq: f64,
    nips: bool,
}

impl DsdtParams {
    #[inline(always)]
    fn new(p: &AcrobotPhysics) -> Self {
        Self {
            m1: p.link_mass_1,
            m2: p.link_mass_2,
            l1: p.link_length_1,
            lc1: p.link_com_pos_1,
            lc2: p.link_com_pos_2,
            i: p.link_moi,
            lc1_sq: np_square(p.link_com_pos_1),
            l1_sq: np_square(p.link_length_1),
            lc2_sq: np_square(p.link_com_pos_2),
            nips: p.nips,
        }
    }
}

#[inline(always)]
fn dsdt(s: &[f64; 5], p: &DsdtParams) -> [f64; 5] {
    let DsdtParams {
        m1, m2, l1, lc1, lc2, ..
    } = *p;
    let (i1, i2) = (p.i, p.i);
    let a = s[4];
    let (theta1, theta2, dtheta1, dtheta2) = (s[0], s[1], s[2], s[3]);
    let cos_t2 = theta2.cos();
    let sin_t2 = theta2.sin();
    let d1 = m1 * p.lc1_sq + m2 * (p.l1_sq + p.lc2_sq + 2.0 * l1 * lc2 * cos_t2) + i1 + i2;
    let d2 = m2 * (p.lc2_sq + l1 * lc2 * cos_t2) + i2;
    let phi2 = m2 * lc2 * G * (theta1 + theta2 - PI / 2.0).cos();
    let phi1 = -m2 * l1 * lc2 * np_square(dtheta2) * sin_t2 - 2.0 * m2 * l1 * lc2 * dtheta2 * dtheta1 * sin_t2
        + (m1 * lc1 + m2 * l1) * G * (theta1 - PI / 2.0).cos()
        + phi2;
    let ddtheta2 = if p.nips {
        (a + d2 / d1 * phi1 - phi2) / (m2 * p.lc2_sq + i2 - np_square(d2) / d1)
    } else {
        (a + d2 / d1 * phi1 - m2 * l1 * lc2 * np_square(dtheta1) * sin_t2 - phi2)
            / (m2 * p.lc2_sq + i2 - np_square(d2) / d1)
    };
    let ddtheta1 = -(d2 * ddtheta2 + phi1) / d1;
    [dtheta1, dtheta2, ddtheta1, ddtheta2, 0.0]
}

#[inline(always)]
fn axpy(y: &[f64; 5], h: f64, k: &[f64; 5]) -> [f64; 5] {
    [
        y[0] + h * k[0],
        y[1] + h * k[1],
        y[2] + h * k[2],
        y[3] + h * k[3],
        y[4] + h * k[4],
    ]
}

/// gymnasium's `wrap(x, m, M)`: repeated subtraction or addition of `M - m`,
/// bit for bit. gymnasium's loop runs `|x| / (M - m)` times and never ends
/// once `x - (M - m) == x`; far outside the range (which only absurd reset
/// options reach) this uses one Euclidean remainder instead, so a step always
/// terminates.
#[inline(always)]
fn wrap(mut x: f64, m: f64, big_m: f64) -> f64 {
    let diff = big_m - m;
    if x.abs() > 1e4 * diff {
        return m + (x - m).rem_euclid(diff);
    }
    while x > big_m {
        x -= diff;
    }
    while x < m {
        x += diff;
    }
    x
}

/// gymnasium's `bound(x, m, M)`: `min(max(x, m), M)` with Python's semantics.
#[inline(always)]
fn bound(x: f64, m: f64, big_m: f64) -> f64 {
    let lo = if m > x { m } else { x };
    if big_m < lo { big_m } else { lo }
}

impl Acrobot {
    /// An Acrobot; it has no state until reset.
    pub fn new(config: AcrobotConfig) -> Self {
        Self {
            config,
            state: None,
            physics: AcrobotPhysics::default(),
        }
    }

    /// The physical attributes the next steps use.
    pub fn physics_params(&self) -> &AcrobotPhysics {
        &self.physics
    }

    /// Changes the physical attributes, from the next step on (as assigning
    /// them on gymnasium's env does).
    pub fn set_physics_params(&mut self, physics: AcrobotPhysics) {
        self.physics = physics;
    }

    /// The arguments.
    pub fn config(&self) -> &AcrobotConfig {
        &self.config
    }

    /// The state, if reset.
    pub fn state(&self) -> Option<AcrobotState> {
        self.state
    }

    /// Sets the state (as assigning `env.unwrapped.state` does).
    pub fn set_state(&mut self, state: AcrobotState) {
        self.state = Some(state);
    }

    /// One step of gymnasium's integrator with its default attributes: RK4
    /// over `[0, dt]`, wrap, bound.
    #[inline(always)]
    pub fn physics(s: [f64; 4], torque: f64) -> [f64; 4] {
        Self::physics_with(&AcrobotPhysics::GYMNASIUM, s, torque)
    }

    /// [`Acrobot::physics`] with the attributes `p` (the torque already
    /// chosen, noise included).
    #[inline(always)]
    pub fn physics_with(p: &AcrobotPhysics, s: [f64; 4], torque: f64) -> [f64; 4] {
        let dp = DsdtParams::new(p);
        let y0 = [s[0], s[1], s[2], s[3], torque];
        let dt = p.dt - 0.0;
        let dt2 = dt / 2.0;
        let k1 = dsdt(&y0, &dp);
        let k2 = dsdt(&axpy(&y0, dt2, &k1), &dp);
        let k3 = dsdt(&axpy(&y0, dt2, &k2), &dp);
        let k4 = dsdt(&axpy(&y0, dt, &k3), &dp);
        let c = dt / 6.0;
        let mut ns = [0.0; 4];
        for i in 0..4 {
            ns[i] = y0[i] + c * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        ns[0] = wrap(ns[0], -PI, PI);
        ns[1] = wrap(ns[1], -PI, PI);
        ns[2] = bound(ns[2], -p.max_vel_1, p.max_vel_1);
        ns[3] = bound(ns[3], -p.max_vel_2, p.max_vel_2);
        ns
    }

    /// gymnasium's `_terminal`.
    #[inline(always)]
    pub fn is_terminal(s: &[f64; 4]) -> bool {
        -s[0].cos() - (s[1] + s[0]).cos() > 1.0
    }

    /// The observation space (shared with the vector env).
    pub fn space() -> BoxSpace {
        let high = [1.0, 1.0, 1.0, 1.0, MAX_VEL_1 as f32, MAX_VEL_2 as f32];
        BoxSpace::new(high.iter().map(|h| -h).collect(), high.to_vec())
    }
}

impl Dynamics for Acrobot {
    fn id(&self) -> &'static str {
        "Acrobot-v1"
    }
    fn observation_space(&self) -> BoxSpace {
        Self::space()
    }
    fn action_space(&self) -> Space {
        Space::Discrete(Discrete::new(3))
    }
    fn reset(&mut self, rng: &mut Pcg64, options: &ResetOptions) -> Result<(), EnvError> {
        let (low, high) = options.bounds(-0.1, 0.1)?;
        let mut s = [0.0f32; 4];
        for v in &mut s {
            *v = rng.uniform(low, high) as f32;
        }
        self.state = Some(AcrobotState::Reset(s));
        Ok(())
    }
    #[inline]
    fn step(&mut self, action: Action<'_>, rng: &mut Pcg64) -> Result<Transition, EnvError> {
        let a = discrete_action(action, 3)?;
        let s = self.state.ok_or(EnvError::ResetNeeded)?.as_f64();
        let p = &self.physics;
        let mut torque = p.avail_torque[a as usize];
        if p.torque_noise_max > 0.0 {
            torque += rng.uniform(-p.torque_noise_max, p.torque_noise_max);
        }
        let ns = Self::physics_with(p, s, torque);
        self.state = Some(AcrobotState::Stepped(ns));
        let terminated = Self::is_terminal(&ns);
        Ok(Transition {
            reward: if terminated { 0.0 } else { -1.0 },
            terminated,
            info: Info::default(),
        })
    }
    #[inline]
    fn observe(&self, out: &mut [f32]) {
        match self.state {
            Some(AcrobotState::Stepped(s)) => {
                out[0] = s[0].cos() as f32;
                out[1] = s[0].sin() as f32;
                out[2] = s[1].cos() as f32;
                out[3] = s[1].sin() as f32;
                out[4] = s[2] as f32;
                out[5] = s[3] as f32;
            }
            Some(AcrobotState::Reset(s)) => {
                out[0] = np_cos_f32(s[0]);
                out[1] = np_sin_f32(s[0]);
                out[2] = np_cos_f32(s[1]);
                out[3] = np_sin_f32(s[1]);
                out[4] = s[2];
                out[5] = s[3];
            }
            None => {}
        }
    }
    fn has_state(&self) -> bool {
        self.state.is_some()
    }
    fn render(&self) -> Result<RgbImage, EnvError> {
        let s = self.state.ok_or(EnvError::ResetNeeded)?;
        let p = &self.physics;
        Ok(render_acrobot_scene(&s.as_f64(), p.link_length_1, p.link_length_2))
    }
    fn max_episode_steps(&self) -> u32 {
        MAX_EPISODE_STEPS
    }
    fn step_cost_hint_ns(&self) -> u32 {
        // Measured by `cargo bench -p ibc-envs` (BENCHMARKS.md).
        450
    }
}

// numpy's SIMD float32 sine/cosine (Cody-Waite reduction by pi/2 and
// minimax polynomials evaluated with fused multiply-add), used by
// `np.sin`/`np.cos` on float32 input on x86-64 with FMA3. Reproducing it keeps
// Acrobot's reset observation bit-identical to gymnasium's.
const TWO_OVER_PI: f32 = f32::from_bits(0x3f22_f983);
const PIO2_HIGH: f32 = f32::from_bits(0xbfc9_0fd8);
const PIO2_MED: f32 = f32::from_bits(0xb4a8_885a);
const PIO2_LOW: f32 = f32::from_bits(0xa7c2_34c4);
const MAX_CODY_COS: f32 = f32::from_bits(0x478b9a08); // 71476.0625
const MAX_CODY_SIN: f32 = f32::from_bits(0x47e55dff); // 117435.992

#[inline]
fn np_sincos_f32(x: f32, cos: bool) -> f32 {
    if x.is_nan() {
        return f32::NAN;
    }
    let limit = if cos { MAX_CODY_COS } else { MAX_CODY_SIN };
    if x.abs() > limit {
        // numpy falls back to the C library's float32 functions for large
        // arguments.
        return if cos { x.cos() } else { x.sin() };
    }
    let magic = f32::from_bits(0x4b40_0000); // 0x1.8p23
    let quadrant = (x * TWO_OVER_PI + magic) - magic;
    let mut r = quadrant.mul_add(PIO2_HIGH, x);
    r = quadrant.mul_add(PIO2_MED, r);
    r = quadrant.mul_add(PIO2_LOW, r);
    let r2 = r * r;
    let c = f32::from_bits(0x37cc_730b)
        .mul_add(r2, f32::from_bits(0xbab6_036e))
        .mul_add(r2, f32::from_bits(0x3d2a_aa9e))
        .mul_add(r2, -0.5)
        .mul_add(r2, 1.0);
    let s = f32::from_bits(0x363e_9dde)
        .mul_add(r2, f32::from_bits(0xb950_35dd))
        .mul_add(r2, f32::from_bits(0x3c08_88cd))
        .mul_add(r2, f32::from_bits(0xbe2a_aaab))
        .mul_add(r2, 0.0)
        .mul_add(r, r);
    let mut q = quadrant as i32;
    if cos {
        q += 1;
    }
    let v = if q & 1 == 0 { s } else { c };
    if q & 2 == 2 { 0.0 - v } else { v }
}

/// `np.sin` on a float32 scalar (numpy's SIMD algorithm).
pub fn np_sin_f32(x: f32) -> f32 {
    np_sincos_f32(x, false)
}

/// `np.cos` on a float32 scalar (numpy's SIMD algorithm).
pub fn np_cos_f32(x: f32) -> f32 {
    np_sincos_f32(x, true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{Env, TaskEnv};

    #[test]
    fn square_shortcut_agrees_with_libm_pow() {
        let mut rng = Pcg64::from_seed(2024);
        let mut fallbacks = 0usize;
        let n = 2_000_000;
        for i in 0..n {
            // Magnitudes from 1e-6 to 1e6, the range of Acrobot's terms.
            let x = (rng.random() * 2.0 - 1.0) * 10f64.powf(rng.uniform(-6.0, 6.0));
            let x = if i % 2 == 0 { x } else { -x };
            let fast = np_square(x);
            let reference = libm_square(x);
            assert_eq!(fast.to_bits(), reference.to_bits(), "x = {x:e}");
            if fast != x * x {
                fallbacks += 1;
            }
        }
        // pow differs from x*x on a small fraction of inputs: the shortcut
        // must actually be exercised on both sides.
        assert!(fallbacks > 0 && fallbacks < n / 100, "{fallbacks}");
    }

    #[test]
    fn wrap_terminates_far_out_of_range() {
        assert_eq!(wrap(1.0, -PI, PI), 1.0);
        assert_eq!(wrap(3.0 * PI, -PI, PI), 3.0 * PI - 2.0 * PI);
        for x in [1e20, -1e20, 1e300, f64::MAX] {
            let w = wrap(x, -PI, PI);
            assert!((-PI..=PI).contains(&w), "{x} -> {w}");
        }
        assert!(wrap(f64::NAN, -PI, PI).is_nan());
        // Huge reset bounds: steps still finish.
        let mut env = TaskEnv::new(Acrobot::default());
        env.reset(
            Some(0),
            &ResetOptions {
                low: Some(1e30),
                high: Some(1e30),
            },
        )
        .unwrap();
        for _ in 0..5 {
            env.step(Action::Discrete(1)).unwrap();
        }
    }

    #[test]
    fn changed_physics_changes_the_step() {
        let s = [0.3, -0.2, 0.5, -1.0];
        let default = AcrobotPhysics::default();
        assert_eq!(Acrobot::physics_with(&default, s, 1.0), Acrobot::physics(s, 1.0));
        let nips = AcrobotPhysics { nips: true, ..default };
        assert_ne!(Acrobot::physics_with(&nips, s, 1.0), Acrobot::physics(s, 1.0));
        // Torque noise draws from the env's generator: two seeds, two steps.
        let noisy = AcrobotPhysics {
            torque_noise_max: 0.5,
            ..default
        };
        let step = |seed| {
            let mut a = Acrobot::default();
            a.set_physics_params(noisy);
            let mut rng = Pcg64::from_seed(seed);
            a.set_state(AcrobotState::Stepped(s));
            a.step(Action::Discrete(1), &mut rng).unwrap();
            a.state().unwrap().as_f64()
        };
        assert_ne!(step(1), step(2));
        assert_eq!(step(1), step(1));
    }

    #[test]
    fn float32_trig_is_accurate() {
        let mut x = -3.0f32;
        while x < 3.0 {
            let c = f64::from(np_cos_f32(x));
            let s = f64::from(np_sin_f32(x));
            assert!((c - f64::from(x).cos()).abs() < 2e-7, "cos {x}");
            assert!((s - f64::from(x).sin()).abs() < 2e-7, "sin {x}");
            x += 0.001;
        }
    }

    #[test]
    fn episode_runs_and_obs_stay_in_space() {
        let mut env = TaskEnv::new(Acrobot::default());
        let space = env.observation_space().clone();
        let (obs, _) = env.reset(Some(0), &ResetOptions::default()).unwrap();
        assert!(space.contains(obs));
        let mut rng = Pcg64::from_seed(1);
        for _ in 0..1000 {
            let a = rng.integers(0, 3);
            let s = env.step(Action::Discrete(a)).unwrap();
            assert!(s.obs.iter().all(|v| v.is_finite()));
            assert_eq!(s.reward, if s.terminated { 0.0 } else { -1.0 });
        }
        assert!(matches!(
            env.step(Action::Discrete(3)),
            Err(EnvError::InvalidAction { .. })
        ));
    }
}
