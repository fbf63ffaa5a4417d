//! LunarLander-v3 and LunarLanderContinuous-v3 on rapier2d, following every
//! rule of gymnasium 1.4's Box2D `LunarLander`.
//!
//! A lander with two spring-loaded legs starts at the top centre of the
//! screen with a random push and must land on the helipad between the two
//! flags at (0, 0) in observation coordinates.
//!
//! - **Action space**: `Discrete(4)` (0 no-op, 1 fire the left orientation
//!   engine, 2 the main engine, 3 the right orientation engine) or, with
//!   [`LunarLanderConfig::continuous`], `Box(-1, 1, (2,), float32)`: the main
//!   engine fires for `a0 > 0` at power `(clip(a0, 0, 1) + 1) / 2`, the side
//!   engines for `|a1| > 0.5` at power `clip(|a1|, 0.5, 1)`, direction
//!   `sign(a1)`. Continuous actions are clipped to [-1, 1] as gymnasium does;
//!   non-finite components are rejected with [`EnvError::InvalidAction`].
//! - **Observation space**: `Box([-2.5, -2.5, -10, -10, -2pi, -10, 0, 0],
//!   [2.5, 2.5, 10, 10, 2pi, 10, 1, 1], float32)`: `(x - 10) / 10`,
//!   `(y - (H/4 + 18/30)) / (H/2)`, `vx * 10 / 50`, `vy * (H/2) / 50`, the
//!   (unwrapped) angle, `20 * omega / 50`, and the two leg-contact flags.
//! - **Reward**: the change of the shaping
//!   `-100 |(s0, s1)| - 100 |(s2, s3)| - 100 |s4| + 10 s6 + 10 s7`, minus 0.3
//!   per step at full main-engine power
//!   and 0.03 at full side-engine power; -100 on a crash or on leaving the
//!   screen, +100 when the lander comes to rest.
//! - **Start state**: terrain from 12 `uniform(0, H/2)` draws, an initial
//!   force of two `uniform(-1000, 1000)` draws applied during the first
//!   physics step, with wind two `integers(-9999, 9999)` offsets; `reset`
//!   returns the observation after one internal no-op step (which draws two
//!   dispersion values, like every step). Reset options are ignored, as in
//!   gymnasium.
//! - **Episode end**: terminated when the lander's body touches the ground,
//!   when `|s0| >= 1`, or when the lander is at rest (Box2D's sleep rule:
//!   every body slower than 0.01 m/s and 0.0349 rad/s for 0.5 s); truncated
//!   after 1000 steps by the time limit (a wrapper concern).
//! - **Arguments**: [`LunarLanderConfig`]: `continuous`, `gravity` (in
//!   (-12, 0)), `enable_wind`, `wind_power`, `turbulence_power`.
//!
//! ## Physics
//!
//! Box2D is replaced by rapier2d (f32, `enhanced-determinism`), so
//! trajectories are close to but not the same as gymnasium's; every rule
//! above is the same. The world is built exactly as gymnasium builds it
//! (lander polygon of density 5, legs of density 1 on motorised revolute
//! joints with limits, ground edges), friction is combined by geometric mean
//! and restitution by maximum as in Box2D, and continuous collision detection
//! is enabled on the lander and legs (Box2D always sweeps dynamic bodies
//! against static ones; rapier 0.36 sweeps every fast body whatever the
//! flag says). Every shape carries
//! Box2D's 0.01 m polygon skin.
//! The legs hang on multibody (joint-space) revolute joints with the
//! reference angle pybox2d gives them, so the 40 N m motors act with the
//! legs' real inertia about the joint (see `World::set_leg_motors`).
//! Forces (the initial push, wind) are cleared after every step, since
//! rapier keeps them and Box2D does not. Engine impulses act at world
//! points; on a multibody they are applied as the force that gives the same
//! velocity change over the step. Box2D's island sleeping is replaced by an
//! explicit rest rule (rapier's own sleeping is disabled) and the unwrapped
//! Box2D angle by summing wrapped per-step rotations. A shape touches the
//! ground when the distance is at most [`TOUCH_DISTANCE`], and the legs'
//! contact flags follow gymnasium's contact listener (set when a contact
//! with a ground edge begins, cleared when one ends). See
//! [`solver_parameters`] for the solver settings.
//!
//! Far from the ground, with both legs held at their inner limits, a step
//! is flown as one rigid body instead (`World::fly`): the three bodies'
//! combined mass and inertia under gravity and the step's force and torque,
//! in the same eight semi-implicit Euler substeps rapier takes. Box2D's
//! motors press the legs into their limits there with up to 40 N m, so the
//! legs and the lander move as one; the multibody solver, 60% of a step's
//! time, takes over while any vertex is within four steps' travel at its
//! speed plus 0.5 m (rapier's soft-CCD prediction distance) of the terrain
//! line. [`LunarLander::last_step_flown`] says which steps were flown.
//!
//! Rapier's CCD stops a fast leg at its time of impact by moving the leg's
//! pose alone, not the joint angle the multibody keeps, so the next step
//! would re-pose the leg from that angle deep in the ground (without the
//! fix below: a vertex more than 2 cm down in 0.07% of random-action steps,
//! once 0.46 m). A step whose outcome has a vertex more than 2 cm below the
//! terrain line or a hinge opened is therefore run again from the same
//! state in 4, 16 or 64 shorter rapier steps, where contacts stop the leg
//! (see `World::simulate_step`); steps that come out physical are not
//! changed. The copy of the world kept for a re-run is made only before a
//! step that may reach the ground, and it allocates.
//!
//! Known deviation: a few steps stay deep after the finest re-run (3 to 17
//! of 10^6 random-action steps, by action stream, have a leg vertex more
//! than 2 cm below the terrain line, most 2-5 cm, a few of a leg come
//! round one of the terrain's open ends, up to 0.49 m; Box2D keeps every
//! vertex above the surface). [`LunarLander::ground_penetrations`] and
//! [`LunarLander::joint_gaps`] measure it.
//!
//! The legs' joint limits are soft and heavily damped (rapier's default,
//! rigid ones correct an overrun within a substep by a velocity that stays,
//! so a leg hitting its outer limit hard bounced the lander up spinning and
//! 3 of 200 random-action episodes left the observation space), the legs
//! start at the joint angles Box2D's reset step leaves them at, and the
//! bodies report the multibody's end-of-step velocities (rapier's lag a
//! substep). Known deviation: in 2 of 29,979 random-action steps (none of
//! them flown) the mechanical energy still grows by more than the engines
//! and leg motors can give, once by 40 J: a leg touching down under a
//! lander spinning at 5-12 rad/s; [`LunarLander::mechanical_energy`]
//! measures it. And in 10^6 random-action steps 271 (in about 6 of 10,000
//! episodes) have the angle past -2 pi, outside the observation space
//! (none in 300 episodes of the fidelity survey).
//!
//! Version history (gymnasium): v3 resets the wind offsets at every reset,
//! fixes world destruction and widens the observation bounds; v2 counts fuel
//! and added wind; v1 added leg contact to the observation.

mod config;
mod dynamics;
mod heuristic;
mod render;
mod terrain;
mod world;

pub use config::LunarLanderConfig;
pub use heuristic::{HeuristicAction, heuristic};
pub use terrain::Terrain;
pub use world::{BOX2D_LINEAR_SLOP, BOX2D_SKIN, SOLVER_ITERATIONS, TOUCH_DISTANCE, solver_parameters};

use rapier2d::prelude::*;
use serde::{Deserialize, Serialize};

use crate::error::EnvError;
use crate::seeding::Pcg64;
use crate::spaces::BoxSpace;
use world::World;

/// Simulation frequency (Hz); one step is `1 / FPS` s.
pub const FPS: f64 = 50.0;
/// Pixels per metre.
pub const SCALE: f64 = 30.0;
/// Main-engine impulse factor.
pub const MAIN_ENGINE_POWER: f64 = 13.0;
/// Side-engine impulse factor.
pub const SIDE_ENGINE_POWER: f64 = 0.6;
/// Bound of each component of the initial force (N).
pub const INITIAL_RANDOM: f64 = 1000.0;
/// Vertices of the lander's body (pixels, divided by [`SCALE`]).
pub const LANDER_POLY: [(f64, f64); 6] = [
    (-14.0, 17.0),
    (-17.0, 0.0),
    (-17.0, -10.0),
    (17.0, -10.0),
    (17.0, 0.0),
    (14.0, 17.0),
];
/// Horizontal distance of the legs from the body centre (pixels).
pub const LEG_AWAY: f64 = 20.0;
/// Vertical offset of the leg joint (pixels).
pub const LEG_DOWN: f64 = 18.0;
/// Half-width of a leg (pixels).
pub const LEG_W: f64 = 2.0;
/// Half-height of a leg (pixels).
pub const LEG_H: f64 = 8.0;
/// Maximum torque of the leg motors (N m).
pub const LEG_SPRING_TORQUE: f64 = 40.0;
/// Height of the side engines (pixels).
pub const SIDE_ENGINE_HEIGHT: f64 = 14.0;
/// Horizontal offset of the side engines (pixels).
pub const SIDE_ENGINE_AWAY: f64 = 12.0;
/// Vertical position of the main engine on the body (pixels).
pub const MAIN_ENGINE_Y_LOCATION: f64 = 4.0;
/// Frame width (pixels).
pub const VIEWPORT_W: u32 = 600;
/// Frame height (pixels).
pub const VIEWPORT_H: u32 = 400;
/// World width (m).
pub const W: f64 = VIEWPORT_W as f64 / SCALE;
/// World height (m).
pub const H: f64 = VIEWPORT_H as f64 / SCALE;
/// Number of terrain chunks.
pub const CHUNKS: usize = 11;
/// Default time limit of LunarLander-v3.
pub const MAX_EPISODE_STEPS: u32 = 1000;
/// Reward threshold of LunarLander-v3 in gymnasium's registry.
pub const REWARD_THRESHOLD: f64 = 200.0;
/// Box2D's linear sleep tolerance (m/s).
pub const LINEAR_SLEEP_TOLERANCE: f64 = 0.01;
/// Box2D's angular sleep tolerance (2 degrees per second, in rad/s).
pub const ANGULAR_SLEEP_TOLERANCE: f64 = 2.0 / 180.0 * std::f64::consts::PI;
/// Steps every body must stay under the sleep tolerances before the lander
/// is at rest: Box2D's `b2_timeToSleep` (0.5 s) at 50 Hz (25 f32 additions
/// of 0.02 reach 0.50000006 >= 0.5).
pub const STEPS_TO_SLEEP: u32 = 25;

/// Engine firing of the last step, for drawing flames: impulse point (m) and
/// power.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Flame {
    x: f64,
    y: f64,
    power: f64,
}

/// The state of one episode.
#[derive(Clone, Serialize, Deserialize)]
struct Episode {
    world: World,
    terrain: Terrain,
    /// The push drawn at reset, applied during the first physics step.
    initial_force: Option<[f64; 2]>,
    wind_idx: i64,
    torque_idx: i64,
    /// gymnasium's `ground_contact` flags of the legs.
    leg_contact: [bool; 2],
    /// The ground edges each leg touched after the last step (bit masks).
    leg_touch: [u16; 2],
    game_over: bool,
    awake: bool,
    sleep_steps: u32,
    /// Box2D-style unwrapped angle of the lander.
    angle: f64,
    /// rapier's angle in (-pi, pi] at the last step.
    raw_angle: f32,
    prev_shaping: Option<f64>,
    state: [f64; 8],
    flames: [Option<Flame>; 2],
}

/// A snapshot of the physical state of the lander and its legs, for tests
/// and diagnostics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyState {
    /// Position of the body origin (m).
    pub position: [f64; 2],
    /// Rotation in (-pi, pi] (the lander's unwrapped angle is in the
    /// observation).
    pub angle: f64,
    /// Linear velocity of the centre of mass (m/s).
    pub linvel: [f64; 2],
    /// Angular velocity (rad/s).
    pub angvel: f64,
}

/// LunarLander's state and dynamics.
#[derive(Clone, Default, Serialize, Deserialize)]
pub struct LunarLander {
    config: LunarLanderConfig,
    episode: Option<Box<Episode>>,
}

impl std::fmt::Debug for LunarLander {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LunarLander")
            .field("config", &self.config)
            .field("state", &self.episode.as_ref().map(|e| e.state))
            .finish()
    }
}

impl LunarLander {
    /// A LunarLander with the given arguments (validated); it has no state
    /// until reset.
    pub fn new(config: LunarLanderConfig) -> Result<Self, EnvError> {
        config.validate()?;
        Ok(Self { config, episode: None })
    }

    /// The arguments.
    pub fn config(&self) -> &LunarLanderConfig {
        &self.config
    }

    /// The observation space (shared with the vector env).
    pub fn space() -> BoxSpace {
        use std::f32::consts::PI;
        let high = [2.5, 2.5, 10.0, 10.0, 2.0 * PI, 10.0, 1.0, 1.0];
        let low = [-2.5, -2.5, -10.0, -10.0, -2.0 * PI, -10.0, 0.0, 0.0];
        BoxSpace::new(low.to_vec(), high.to_vec())
    }

    /// The f64 state (the observation before the cast to f32), if reset.
    pub fn state(&self) -> Option<[f64; 8]> {
        self.episode.as_ref().map(|e| e.state)
    }

    /// The terrain of the current episode, if reset.
    pub fn terrain(&self) -> Option<&Terrain> {
        self.episode.as_ref().map(|e| &e.terrain)
    }

    /// Whether the lander is awake (false once the rest rule fired).
    pub fn awake(&self) -> Option<bool> {
        self.episode.as_ref().map(|e| e.awake)
    }

    /// Physical states of the lander and the two legs (`legs[0]` is gymnasium's
    /// `legs[0]`, created with `i = -1`), if reset.
    pub fn bodies(&self) -> Option<[BodyState; 3]> {
        let e = self.episode.as_ref()?;
        let w = &e.world;
        let get = |h: RigidBodyHandle| {
            w.bodies.get(h).map(|b| {
                let t = b.translation();
                let l = b.linvel();
                BodyState {
                    position: [f64::from(t.x), f64::from(t.y)],
                    angle: f64::from(b.rotation().angle()),
                    linvel: [f64::from(l.x), f64::from(l.y)],
                    angvel: f64::from(b.angvel()),
                }
            })
        };
        Some([get(w.lander)?, get(w.legs[0])?, get(w.legs[1])?])
    }

    /// The mechanical energy (J) of the lander and its two legs, if reset:
    /// their kinetic energy (translation of the centres of mass and
    /// rotation) plus their potential energy in the config's gravity,
    /// heights measured from `y = 0` (the bottom of the screen). A
    /// diagnostic: between two steps it can grow only by the work of the
    /// engines, the leg motors, the initial push and the wind.
    pub fn mechanical_energy(&self) -> Option<f64> {
        let e = self.episode.as_ref()?;
        let w = &e.world;
        let mut total = 0.0;
        for h in [w.lander, w.legs[0], w.legs[1]] {
            let b = w.bodies.get(h)?;
            let com = b.center_of_mass();
            total += f64::from(b.kinetic_energy()) - f64::from(b.mass()) * self.config.gravity * f64::from(com.y);
        }
        Some(total)
    }

    /// How far (m) the deepest vertex of the lander body, `legs[0]` and
    /// `legs[1]` lies below the terrain line (0 when none does), if reset. A
    /// diagnostic: gymnasium's Box2D keeps every vertex above the surface.
    pub fn ground_penetrations(&self) -> Option<[f64; 3]> {
        let e = self.episode.as_ref()?;
        Some(e.world.ground_penetrations(&e.terrain))
    }

    /// For each leg, the distance (m) between its hinge's anchor on the
    /// lander and its anchor on the leg at the current poses, if reset. The
    /// joint should keep it zero; rapier's CCD opens it on a hard impact
    /// (see the module docs).
    pub fn joint_gaps(&self) -> Option<[f64; 2]> {
        let w = &self.episode.as_ref()?.world;
        Some([w.joint_gap(0)?, w.joint_gap(1)?])
    }

    /// Whether the last step was flown as one rigid body (the lander far
    /// from the ground with both legs held at their inner limits; see the
    /// module docs), if reset. A diagnostic.
    pub fn last_step_flown(&self) -> Option<bool> {
        Some(self.episode.as_ref()?.world.in_flight)
    }

    /// Box2D joint angles of the two legs (leg angle minus lander angle minus
    /// the joint's reference angle `0.05 i`), if reset; the limits are
    /// [0.4, 0.9] for `legs[0]` and [-0.9, -0.4] for `legs[1]`.
    pub fn joint_angles(&self) -> Option<[f64; 2]> {
        let w = &self.episode.as_ref()?.world;
        Some([w.joint_angle(0)?, w.joint_angle(1)?])
    }

    /// A new episode: gymnasium's draws (terrain heights, the initial push,
    /// the wind offsets) and the world they give.
    fn build(&self, rng: &mut Pcg64) -> Result<Episode, EnvError> {
        let mut heights = [0.0; CHUNKS + 1];
        for h in &mut heights {
            *h = rng.uniform(0.0, H / 2.0);
        }
        let terrain = Terrain::from_heights(heights);
        let initial_force = [
            rng.uniform(-INITIAL_RANDOM, INITIAL_RANDOM),
            rng.uniform(-INITIAL_RANDOM, INITIAL_RANDOM),
        ];
        let (wind_idx, torque_idx) = if self.config.enable_wind {
            let w = rng.integers(-9999, 9999);
            (w, rng.integers(-9999, 9999))
        } else {
            (0, 0)
        };
        let world = World::new(self.config.gravity, &terrain)?;
        Ok(Episode {
            world,
            terrain,
            initial_force: Some(initial_force),
            wind_idx,
            torque_idx,
            leg_contact: [false; 2],
            leg_touch: [0; 2],
            game_over: false,
            awake: true,
            sleep_steps: 0,
            angle: 0.0,
            raw_angle: 0.0,
            prev_shaping: None,
            state: [0.0; 8],
            flames: [None; 2],
        })
    }
}

#[cfg(test)]
mod tests {
    use super::world::{JOINT_GAP_TOLERANCE, REDO_DEPTH, v};
    use super::*;
    use crate::env::{Action, Env, ResetOptions, TaskEnv};

    #[test]
    fn lunar_mass_properties_match_box2d() {
        let mut env = TaskEnv::new(LunarLander::default());
        env.reset(Some(0), &ResetOptions::default()).unwrap();
        let w = &env.dynamics().episode.as_ref().unwrap().world;
        let b = &w.bodies[w.lander];
        assert!((b.mass() - 4.8167).abs() < 1e-3, "mass {}", b.mass());
        let com = b.local_center_of_mass();
        assert!(com.x.abs() < 1e-5 && (com.y - 0.1013).abs() < 1e-3, "com {com:?}");
        let leg = &w.bodies[w.legs[0]];
        assert!((leg.mass() - 4.0 * (2.0 / 30.0) * (8.0 / 30.0)).abs() < 1e-4);
    }

    /// The penetration diagnostic reads the shapes: each body pushed a known
    /// distance into the terrain reads that depth, the others 0.
    #[test]
    fn ground_penetrations_measure_the_overlap() {
        let mut env = TaskEnv::new(LunarLander::default());
        env.reset(Some(3), &ResetOptions::default()).unwrap();
        assert_eq!(env.dynamics().ground_penetrations(), Some([0.0; 3]));
        // Puts body `h` upright at (x, y), its collider with it.
        fn place(w: &mut World, h: RigidBodyHandle, x: f64, y: f64) {
            let b = &mut w.bodies[h];
            b.set_rotation(Rotation::IDENTITY, false);
            b.set_translation(v(x, y), false);
            let pose = *b.position();
            for c in b.colliders().to_vec() {
                w.colliders[c].set_position(pose);
            }
        }
        for k in 0..3 {
            // Body k upright with its lowest point 0.1 m below the flat
            // ground between the flags (0.99 of the helipad height:
            // gymnasium smooths with 0.33); the others far above.
            let e = env.dynamics_mut().episode.as_mut().unwrap();
            let x = 0.5 * (e.terrain.helipad_x1 + e.terrain.helipad_x2);
            let surface = e.terrain.height_at(x);
            let w = &mut e.world;
            let bodies = [w.lander, w.legs[0], w.legs[1]];
            for (j, &h) in bodies.iter().enumerate() {
                place(w, h, x, 10.0 + j as f64);
            }
            place(w, bodies[k], x, 1.0);
            let c = w.bodies[bodies[k]].colliders()[0];
            let lowest = f64::from(w.colliders[c].compute_aabb().mins.y);
            place(w, bodies[k], x, 1.0 - (lowest - (surface - 0.1)));
            let depths = env.dynamics().ground_penetrations().unwrap();
            for (j, d) in depths.into_iter().enumerate() {
                let want = if j == k { 0.1 } else { 0.0 };
                assert!((d - want).abs() < 1e-5, "body {k}: depths {depths:?}");
            }
        }
    }

    #[test]
    fn joint_gaps_measure_a_leg_moved_off_its_hinge() {
        let mut env = TaskEnv::new(LunarLander::default());
        env.reset(Some(3), &ResetOptions::default()).unwrap();
        let closed = env.dynamics().joint_gaps().unwrap();
        assert!(closed.iter().all(|&g| g < 1e-5), "{closed:?}");
        // Moves leg 1's pose alone, as CCD's motion clamping does.
        let w = &mut env.dynamics_mut().episode.as_mut().unwrap().world;
        let leg = &mut w.bodies[w.legs[1]];
        let t = leg.translation();
        leg.set_translation(t + v(0.03, -0.04), false);
        let gaps = env.dynamics().joint_gaps().unwrap();
        assert!(gaps[0] < 1e-5, "{gaps:?}");
        assert!((gaps[1] - 0.05).abs() < 1e-5, "{gaps:?}");
    }

    /// Where one rapier step ends unphysical (a hinge opened by CCD or a
    /// vertex more than 2 cm deep), `World::simulate_step`'s finer re-run
    /// ends physical; everywhere else it is that one rapier step, bit for
    /// bit. Random play, each step also taken by a copy of the env that runs
    /// a single rapier step.
    #[test]
    fn unphysical_steps_are_rerun_in_finer_steps() {
        let mut env = TaskEnv::new(LunarLander::default());
        let mut rng = Pcg64::from_seed(7);
        let (mut events, mut steps) = (0, 0);
        let gap_and_depth = |d: &LunarLander| {
            let gap = d.joint_gaps().unwrap().into_iter().fold(0.0, f64::max);
            let depth = d.ground_penetrations().unwrap().into_iter().fold(0.0, f64::max);
            (gap, depth)
        };
        for seed in 0.. {
            if events >= 3 {
                break;
            }
            assert!(seed < 400, "only {events} unphysical single steps in {steps} steps");
            env.reset(Some(seed), &ResetOptions::default()).unwrap();
            loop {
                let a = rng.integers(0, 4);
                let mut single = env.clone();
                single.dynamics_mut().episode.as_mut().unwrap().world.single_pass = true;
                let plain = single.step(Action::Discrete(a)).unwrap().obs.to_vec();
                let st = env.step(Action::Discrete(a)).unwrap();
                let (obs, done) = (st.obs.to_vec(), st.terminated || st.truncated);
                steps += 1;
                let (gap, depth) = gap_and_depth(single.dynamics());
                if gap > JOINT_GAP_TOLERANCE || depth > REDO_DEPTH {
                    events += 1;
                    let (gap, depth) = gap_and_depth(env.dynamics());
                    assert!(
                        gap <= JOINT_GAP_TOLERANCE && depth <= REDO_DEPTH,
                        "seed {seed}: {gap} {depth}"
                    );
                } else {
                    assert_eq!(obs, plain, "seed {seed}: a physical step changed");
                }
                if done {
                    break;
                }
            }
        }
    }

    #[test]
    fn lunar_terrain_draws_follow_gymnasium() {
        let mut rng = Pcg64::from_seed(5);
        let mut copy = rng.clone();
        let ll = LunarLander::default();
        let e = ll.build(&mut rng).unwrap();
        let mut h = [0.0; 12];
        for x in &mut h {
            *x = copy.uniform(0.0, H / 2.0);
        }
        assert_eq!(e.terrain, Terrain::from_heights(h));
        let f = [copy.uniform(-1000.0, 1000.0), copy.uniform(-1000.0, 1000.0)];
        assert_eq!(e.initial_force, Some(f));
        assert_eq!(rng.state(), copy.state());
        for i in 3..=7 {
            assert_eq!(Terrain::from_heights(h).smooth_y.len(), CHUNKS);
            let _ = i;
        }
        let t = Terrain::from_heights(h);
        assert_eq!(t.smooth_y[4], 0.33 * (3.0 * (H / 4.0)));
    }
}
