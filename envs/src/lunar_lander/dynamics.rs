//! LunarLander's [`Dynamics`]: an action decoded into engine powers, the
//! forces of one step (initial push, wind, turbulence, engines), the
//! physics, then the contact flags, the rest rule, the observation, the
//! reward and termination, in the order of gymnasium's `step`.

use rapier2d::prelude::*;

use super::world::{v, wrap};
use super::{
    ANGULAR_SLEEP_TOLERANCE, Episode, FPS, Flame, LEG_DOWN, LINEAR_SLEEP_TOLERANCE, LunarLander, MAIN_ENGINE_POWER,
    MAIN_ENGINE_Y_LOCATION, MAX_EPISODE_STEPS, SCALE, SIDE_ENGINE_AWAY, SIDE_ENGINE_HEIGHT, SIDE_ENGINE_POWER,
    STEPS_TO_SLEEP, VIEWPORT_H, VIEWPORT_W, render,
};
use crate::env::{Action, Dynamics, ResetOptions, Transition};
use crate::error::EnvError;
use crate::render::RgbImage;
use crate::seeding::Pcg64;
use crate::spaces::{BoxSpace, Discrete, Space};

/// A decoded action: main and side engine power and side direction.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Engines {
    main: f64,
    side: f64,
    direction: f64,
}

fn invalid(action: Action<'_>, space: &Space) -> EnvError {
    EnvError::InvalidAction {
        action: action.to_string(),
        space: space.to_string(),
    }
}

impl LunarLander {
    /// Decodes and validates an action (gymnasium's clipping for continuous
    /// actions).
    fn engines(&self, action: Action<'_>) -> Result<Engines, EnvError> {
        if self.config.continuous {
            let Action::Continuous(a) = action else {
                return Err(invalid(action, &self.action_space()));
            };
            let [a0, a1] = a else {
                return Err(invalid(action, &self.action_space()));
            };
            if !a0.is_finite() || !a1.is_finite() {
                return Err(invalid(action, &self.action_space()));
            }
            let a0 = f64::from(a0.clamp(-1.0, 1.0));
            let a1 = f64::from(a1.clamp(-1.0, 1.0));
            let main = if a0 > 0.0 {
                (a0.clamp(0.0, 1.0) + 1.0) * 0.5
            } else {
                0.0
            };
            let (side, direction) = if a1.abs() > 0.5 {
                (a1.abs().clamp(0.5, 1.0), a1.signum())
            } else {
                (0.0, 0.0)
            };
            Ok(Engines { main, side, direction })
        } else {
            match action {
                Action::Discrete(a @ 0..=3) => Ok(Engines {
                    main: if a == 2 { 1.0 } else { 0.0 },
                    side: if a == 1 || a == 3 { 1.0 } else { 0.0 },
                    direction: if a == 1 || a == 3 { (a - 2) as f64 } else { 0.0 },
                }),
                other => Err(invalid(other, &self.action_space())),
            }
        }
    }

    /// One step of gymnasium's `step` for a decoded action.
    fn advance(&mut self, eng: Engines, rng: &mut Pcg64) -> Transition {
        let config = self.config;
        let Some(e) = self.episode.as_deref_mut() else {
            return Transition::default();
        };
        let w = &mut e.world;
        let Some(lander) = w.bodies.get_mut(w.lander) else {
            return Transition::default();
        };
        lander.reset_forces(false);
        lander.reset_torques(false);
        // Applying a force or an impulse wakes a Box2D body up.
        let mut wake = false;
        if let Some([fx, fy]) = e.initial_force.take() {
            lander.add_force(v(fx, fy), false);
            wake = true;
        }
        if config.enable_wind && !(e.leg_contact[0] || e.leg_contact[1]) {
            let k = e.wind_idx as f64;
            let wind_mag = ((0.02 * k).sin() + (std::f64::consts::PI * 0.01 * k).sin()).tanh() * config.wind_power;
            e.wind_idx += 1;
            lander.add_force(v(wind_mag, 0.0), false);
            let k = e.torque_idx as f64;
            let torque_mag =
                ((0.02 * k).sin() + (std::f64::consts::PI * 0.01 * k).sin()).tanh() * config.turbulence_power;
            e.torque_idx += 1;
            lander.add_torque(torque_mag as f32, false);
            wake = true;
        }

        let tip = (e.angle.sin(), e.angle.cos());
        let side = (-tip.1, tip.0);
        let dispersion = [rng.uniform(-1.0, 1.0) / SCALE, rng.uniform(-1.0, 1.0) / SCALE];
        let pos = lander.translation();
        let (px, py) = (f64::from(pos.x), f64::from(pos.y));
        e.flames = [None; 2];

        if eng.main > 0.0 {
            let m = eng.main;
            let ox = tip.0 * (MAIN_ENGINE_Y_LOCATION / SCALE + 2.0 * dispersion[0]) + side.0 * dispersion[1];
            let oy = -tip.1 * (MAIN_ENGINE_Y_LOCATION / SCALE + 2.0 * dispersion[0]) - side.1 * dispersion[1];
            let (ix, iy) = (px + ox, py + oy);
            let impulse = (-ox * MAIN_ENGINE_POWER * m, -oy * MAIN_ENGINE_POWER * m);
            // A multibody's velocities live in joint space, so the impulse
            // is applied as the force giving the same change over the step.
            lander.add_force_at_point(v(impulse.0 * FPS, impulse.1 * FPS), v(ix, iy), false);
            e.flames[0] = Some(Flame { x: ix, y: iy, power: m });
            wake = true;
        }
        if eng.side > 0.0 {
            let s = eng.side;
            let d = eng.direction;
            let ox = tip.0 * dispersion[0] + side.0 * (3.0 * dispersion[1] + d * SIDE_ENGINE_AWAY / SCALE);
            let oy = -tip.1 * dispersion[0] - side.1 * (3.0 * dispersion[1] + d * SIDE_ENGINE_AWAY / SCALE);
            let ix = px + ox - tip.0 * 17.0 / SCALE;
            let iy = py + oy + tip.1 * SIDE_ENGINE_HEIGHT / SCALE;
            let impulse = (-ox * SIDE_ENGINE_POWER * s, -oy * SIDE_ENGINE_POWER * s);
            lander.add_force_at_point(v(impulse.0 * FPS, impulse.1 * FPS), v(ix, iy), false);
            e.flames[1] = Some(Flame { x: ix, y: iy, power: s });
            wake = true;
        }

        if wake && !e.awake {
            e.awake = true;
            e.sleep_steps = 0;
        }
        // A sleeping Box2D island is not simulated.
        if e.awake {
            e.world.simulate_step(&e.terrain);
            Self::after_physics(e);
        }
        Self::finish(e, eng)
    }

    /// Contact flags, unwrapped angle and the rest rule after a physics step.
    fn after_physics(e: &mut Episode) {
        let w = &mut e.world;
        if w.touching(w.lander_collider) != 0 {
            e.game_over = true;
        }
        // gymnasium's contact listener sets a leg's flag when a contact with
        // a ground edge begins and clears it when any such contact ends, so
        // a leg that slides from one terrain chunk onto the next reads 0
        // while it still stands on the ground. Box2D reports the begin of
        // the newer contact first, so a step with both ends with 0.
        for k in 0..2 {
            let now = w.touching(w.leg_colliders[k]);
            let (began, ended) = (now & !e.leg_touch[k], e.leg_touch[k] & !now);
            if began != 0 {
                e.leg_contact[k] = true;
            }
            if ended != 0 {
                e.leg_contact[k] = false;
            }
            e.leg_touch[k] = now;
        }
        let lin2 = LINEAR_SLEEP_TOLERANCE * LINEAR_SLEEP_TOLERANCE;
        let ang2 = ANGULAR_SLEEP_TOLERANCE * ANGULAR_SLEEP_TOLERANCE;
        let mut resting = true;
        for h in [w.lander, w.legs[0], w.legs[1]] {
            if let Some(b) = w.bodies.get(h) {
                let l = b.linvel();
                let (lx, ly) = (f64::from(l.x), f64::from(l.y));
                let a = f64::from(b.angvel());
                if lx * lx + ly * ly > lin2 || a * a > ang2 {
                    resting = false;
                }
            }
        }
        e.sleep_steps = if resting { e.sleep_steps.saturating_add(1) } else { 0 };
        if let Some(lander) = w.bodies.get_mut(w.lander) {
            let raw = lander.rotation().angle();
            e.angle += wrap(f64::from(raw) - f64::from(e.raw_angle));
            e.raw_angle = raw;
        }
        if e.sleep_steps >= STEPS_TO_SLEEP {
            // Box2D zeroes the velocities of the bodies it puts to sleep; the
            // multibody's joint-space velocities drive the bodies' ones.
            e.awake = false;
            e.sleep_steps = 0;
            for h in [w.lander, w.legs[0], w.legs[1]] {
                if let Some(b) = w.bodies.get_mut(h) {
                    b.set_linvel(Vector::ZERO, false);
                    b.set_angvel(0.0, false);
                }
            }
            if let Some(link) = w.multibody_joints.rigid_body_link(w.lander).copied()
                && let Some(mb) = w.multibody_joints.get_multibody_mut(link.multibody)
            {
                mb.generalized_velocity_mut().fill(0.0);
            }
        }
    }

    /// Observation, reward and termination.
    fn finish(e: &mut Episode, eng: Engines) -> Transition {
        let w = &e.world;
        let (pos, vel, omega) = match w.bodies.get(w.lander) {
            Some(b) => (b.translation(), b.linvel(), b.angvel()),
            None => return Transition::default(),
        };
        let half_w = f64::from(VIEWPORT_W) / SCALE / 2.0;
        let half_h = f64::from(VIEWPORT_H) / SCALE / 2.0;
        let s = [
            (f64::from(pos.x) - half_w) / half_w,
            (f64::from(pos.y) - (e.terrain.helipad_y + LEG_DOWN / SCALE)) / half_h,
            f64::from(vel.x) * half_w / FPS,
            f64::from(vel.y) * half_h / FPS,
            e.angle,
            20.0 * f64::from(omega) / FPS,
            if e.leg_contact[0] { 1.0 } else { 0.0 },
            if e.leg_contact[1] { 1.0 } else { 0.0 },
        ];
        e.state = s;
        let shaping = -100.0 * (s[0] * s[0] + s[1] * s[1]).sqrt()
            - 100.0 * (s[2] * s[2] + s[3] * s[3]).sqrt()
            - 100.0 * s[4].abs()
            + 10.0 * s[6]
            + 10.0 * s[7];
        let mut reward = match e.prev_shaping {
            Some(p) => shaping - p,
            None => 0.0,
        };
        e.prev_shaping = Some(shaping);
        reward -= eng.main * 0.30;
        reward -= eng.side * 0.03;
        let mut terminated = false;
        if e.game_over || s[0].abs() >= 1.0 {
            terminated = true;
            reward = -100.0;
        }
        if !e.awake {
            terminated = true;
            reward = 100.0;
        }
        Transition {
            reward,
            terminated,
            info: Default::default(),
        }
    }
}

impl Dynamics for LunarLander {
    fn id(&self) -> &'static str {
        if self.config.continuous {
            "LunarLanderContinuous-v3"
        } else {
            "LunarLander-v3"
        }
    }
    fn observation_space(&self) -> BoxSpace {
        Self::space()
    }
    fn action_space(&self) -> Space {
        if self.config.continuous {
            Space::Box(BoxSpace::new(vec![-1.0; 2], vec![1.0; 2]))
        } else {
            Space::Discrete(Discrete::new(4))
        }
    }
    fn reset(&mut self, rng: &mut Pcg64, _options: &ResetOptions) -> Result<(), EnvError> {
        self.config.validate()?;
        let episode = self.build(rng)?;
        self.episode = Some(Box::new(episode));
        let noop = Engines {
            main: 0.0,
            side: 0.0,
            direction: 0.0,
        };
        self.advance(noop, rng);
        Ok(())
    }
    #[inline]
    fn step(&mut self, action: Action<'_>, rng: &mut Pcg64) -> Result<Transition, EnvError> {
        let eng = self.engines(action)?;
        if self.episode.is_none() {
            return Err(EnvError::ResetNeeded);
        }
        Ok(self.advance(eng, rng))
    }
    #[inline]
    fn step_valid(&mut self, action: Action<'_>, rng: &mut Pcg64) -> Transition {
        match self.engines(action) {
            Ok(eng) => self.advance(eng, rng),
            Err(_) => Transition::default(),
        }
    }
    #[inline]
    fn observe(&self, out: &mut [f32]) {
        if let Some(e) = &self.episode {
            for (o, v) in out.iter_mut().zip(&e.state) {
                *o = *v as f32;
            }
        }
    }
    fn has_state(&self) -> bool {
        self.episode.is_some()
    }
    fn render(&self) -> Result<RgbImage, EnvError> {
        let e = self.episode.as_deref().ok_or(EnvError::ResetNeeded)?;
        render::render(e)
    }
    fn max_episode_steps(&self) -> u32 {
        MAX_EPISODE_STEPS
    }
    fn step_cost_hint_ns(&self) -> u32 {
        // Measured by `cargo bench -p ibc-envs` (BENCHMARKS.md).
        10_000
    }
}
