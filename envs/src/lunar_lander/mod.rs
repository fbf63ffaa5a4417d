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
//! Known deviation: a few steps stay deep after the finest re-run (11 of
//! 10^6 random-action steps have a leg vertex more than 2 cm below the
//! terrain line: six 2.0-4.8 cm, and five of one leg that came round the
//! terrain's open left end, up to 0.52 m; Box2D keeps every vertex above
//! the surface). [`LunarLander::ground_penetrations`] and
//! [`LunarLander::joint_gaps`] measure it. A second one: a hard impact on
//! one leg can add kinetic energy (79 J to 136 J in one step of a traced
//! episode) and throw the lander up spinning, so in 3 of 200 random-action
//! episodes the angle passes the observation space's ±2 pi bound (Box2D: 0
//! of 200), mostly when a leg hits its outer joint limit hard; see
//! BENCHMARKS.md, "Hard leg impacts can add energy".
//!
//! Version history (gymnasium): v3 resets the wind offsets at every reset,
//! fixes world destruction and widens the observation bounds; v2 counts fuel
//! and added wind; v1 added leg contact to the observation.

mod heuristic;
mod render;

pub use heuristic::{HeuristicAction, heuristic};

use rapier2d::prelude::*;
use serde::{Deserialize, Serialize};

use crate::env::{Action, Dynamics, ResetOptions, Transition};
use crate::error::EnvError;
use crate::render::RgbImage;
use crate::seeding::Pcg64;
use crate::spaces::{BoxSpace, Discrete, Space};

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
/// Box2D's linear slop (m): its solver lets resting contacts sink this far
/// into the shapes' skins.
pub const BOX2D_LINEAR_SLOP: f32 = 0.005;
/// Largest contact distance (m, between the shapes without their skins)
/// that counts as touching. Box2D reports a contact while the distance is
/// under the two skins (`2 * b2_polygonRadius`) and rests contacts one slop
/// below that; rapier rests them at the skins, so the threshold sits one
/// slop above, keeping the same margin between resting and touching.
pub const TOUCH_DISTANCE: f32 = 2.0 * BOX2D_SKIN + BOX2D_LINEAR_SLOP;
/// Box2D's polygon radius (skin) on every shape.
pub const BOX2D_SKIN: f32 = 0.01;
/// Number of rapier solver iterations (substeps) per step; see
/// [`solver_parameters`].
pub const SOLVER_ITERATIONS: usize = 8;
/// Gain of the leg motors' velocity constraint (N m s/rad): large, so the
/// motor holds its speed until it saturates at [`LEG_SPRING_TORQUE`], like
/// Box2D's rigid motor.
const MOTOR_DAMPING: f32 = 1.0e4;
/// How far ahead (m) rapier predicts contacts of the lander and legs when
/// they move fast (soft CCD). Box2D sweeps every dynamic body against the
/// ground; without this, legs sank more than 2 cm into the ground in 1% of
/// random-action steps, with it in 0.07% (BENCHMARKS.md, "Physics
/// stability").
const SOFT_CCD_PREDICTION: f32 = 0.5;
/// Finer rapier steps per env step, tried in turn for a step whose outcome
/// is not physical (see `World::simulate_step`). Measured over 10^6 random steps
/// (BENCHMARKS.md, "Physics stability"): 2,618 steps re-run, 11 of them
/// still with a leg more than 2 cm deep after the finest.
const REDO_PASSES: [usize; 3] = [4, 16, 64];
/// Clearance (m) above the terrain line within which a vertex is near the
/// ground whatever its speed (`World::may_reach_ground`): a resting leg sits
/// at its skins, 0.02 m.
const NEAR_GROUND: f64 = 0.05;
/// Depth (m) below the terrain line of a vertex that makes a step be re-run.
const REDO_DEPTH: f64 = 0.02;
/// Gap (m) between a hinge's two anchors that makes a step be re-run (the
/// multibody keeps it below a micrometre).
const JOINT_GAP_TOLERANCE: f64 = 1.0e-4;
/// Distance (rad) from a leg's inner joint limit within which the motor
/// holds the leg instead of driving it (see `World::set_leg_motors`).
const LIMIT_TOLERANCE: f64 = 0.005;
/// Stiffness (N m/rad) of the motor's hold near the inner limit: full torque
/// at [`LIMIT_TOLERANCE`] from it.
const HOLD_STIFFNESS: f32 = (LEG_SPRING_TORQUE / LIMIT_TOLERANCE) as f32;
/// Damping (N m s/rad) of the hold.
const HOLD_DAMPING: f32 = 50.0;

/// Collision group of the ground.
const GROUND_GROUP: u32 = 0x0001;
/// Collision group of the lander body (Box2D category 0x0010).
const LANDER_GROUP: u32 = 0x0010;
/// Collision group of the legs (Box2D category 0x0020).
const LEG_GROUP: u32 = 0x0020;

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

/// The rapier integration parameters used for every world.
///
/// Box2D runs gymnasium's LunarLander with 180 velocity and 60 position
/// iterations. Rapier's TGS-soft solver converges much faster per iteration
/// because every iteration is a substep. Measured with the heuristic
/// controller over seeds 0-99: with 4 substeps the landed lander jitters and
/// the rest rule fires in only 60% of episodes; 6 to 16 substeps all land
/// and rest in about 90% of episodes. 8 (each with one PGS and one
/// stabilisation pass) leaves a margin above 6 at a fraction of the cost of
/// more. Prediction distance is raised to 0.03 m so contacts within
/// [`TOUCH_DISTANCE`] are reported.
pub fn solver_parameters() -> IntegrationParameters {
    IntegrationParameters {
        dt: (1.0 / FPS) as f32,
        num_solver_iterations: SOLVER_ITERATIONS,
        // Recycled contacts keep stale distances (up to 5 cm), and the
        // contact flags are read from the distances.
        contact_recycling: false,
        normalized_prediction_distance: 0.03,
        ..IntegrationParameters::default()
    }
}

/// Rapier's pipeline holds only per-step workspace: it is rebuilt on clone
/// and deserialisation.
struct Pipeline(PhysicsPipeline);

impl Default for Pipeline {
    fn default() -> Self {
        Self(PhysicsPipeline::new())
    }
}

impl Clone for Pipeline {
    fn clone(&self) -> Self {
        Self::default()
    }
}

/// The rapier world of one episode.
#[derive(Clone, Serialize, Deserialize)]
struct World {
    gravity: f32,
    params: IntegrationParameters,
    islands: IslandManager,
    broad_phase: DefaultBroadPhase,
    narrow_phase: NarrowPhase,
    bodies: RigidBodySet,
    colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
    #[serde(skip)]
    pipeline: Pipeline,
    lander: RigidBodyHandle,
    legs: [RigidBodyHandle; 2],
    lander_collider: ColliderHandle,
    leg_colliders: [ColliderHandle; 2],
    /// The ground edges: the bottom line, then the terrain chunks left to
    /// right (bit `i` of a contact mask).
    ground: Vec<ColliderHandle>,
    /// The legs' joints.
    joints: [MultibodyJointHandle; 2],
    /// Tests only: one rapier step per env step, never re-run, to compare
    /// with what [`World::simulate_step`] does.
    #[cfg(test)]
    #[serde(skip)]
    single_pass: bool,
}

impl World {
    /// The physics of one env step: a rapier step of `1 / FPS` s with the
    /// leg motors set, re-run from the same state in finer rapier steps
    /// (each of [`REDO_PASSES`] in turn) while its outcome is not physical
    /// ([`World::is_physical`]).
    ///
    /// Why: on a hard impact rapier's CCD stops a fast leg at its time of
    /// impact by moving the leg's pose alone, not the joint angle the
    /// multibody keeps; the next step re-poses the leg from that angle, deep
    /// in the ground, with no contact to push it out. Shorter rapier steps
    /// let the contacts, recomputed at every one, stop the leg instead, as
    /// Box2D's sub-stepping at the time of impact does. Steps that were
    /// physical the first time are not touched, so the backup is the only
    /// cost on them.
    fn simulate_step(&mut self, terrain: &Terrain) {
        #[cfg(test)]
        if self.single_pass {
            self.run(1);
            return;
        }
        if !self.may_reach_ground(terrain) {
            self.run(1);
            return;
        }
        let backup = self.clone();
        self.run(1);
        for passes in REDO_PASSES {
            if self.is_physical(terrain) {
                return;
            }
            *self = backup.clone();
            self.run(passes);
        }
    }

    /// Whether a vertex of the lander or a leg could reach the terrain line
    /// in this step: one that moving on at twice its current speed, in any
    /// direction, would come within [`NEAR_GROUND`] of it. Only such a step
    /// can end deep in the ground or with a leg clamped by CCD, so only such
    /// a step needs a backup (a clone of the world, the one allocation of a
    /// step). The height above the line is turned into a lower bound on the
    /// distance to it with the terrain's steepest slope, since a leg can hit
    /// a steep chunk from the side.
    fn may_reach_ground(&self, terrain: &Terrain) -> bool {
        let dt = f64::from(self.params.dt);
        let slope = terrain.steepest_slope();
        let to_distance = 1.0 / (1.0 + slope * slope).sqrt();
        [
            (self.lander, self.lander_collider),
            (self.legs[0], self.leg_colliders[0]),
            (self.legs[1], self.leg_colliders[1]),
        ]
        .into_iter()
        .any(|(body, collider)| {
            let (Some(rb), Some(co)) = (self.bodies.get(body), self.colliders.get(collider)) else {
                return false;
            };
            let (com, linvel, angvel) = (rb.center_of_mass(), rb.linvel(), f64::from(rb.angvel()));
            let pose = co.position();
            shape_vertices(co.shape(), |p| {
                let q = pose * p;
                let (x, y) = (f64::from(q.x), f64::from(q.y));
                let r = q - com;
                let speed = f64::from((linvel + v(-angvel * f64::from(r.y), angvel * f64::from(r.x))).length());
                (y - terrain.height_at(x)) * to_distance < 2.0 * speed * dt + NEAR_GROUND
            })
        })
    }

    /// `passes` rapier steps of `1 / (FPS passes)` s, the leg motors set
    /// before each.
    fn run(&mut self, passes: usize) {
        let dt = self.params.dt;
        self.params.dt = dt / passes as f32;
        for _ in 0..passes {
            self.set_leg_motors();
            self.step();
        }
        self.params.dt = dt;
    }

    /// No vertex deeper than [`REDO_DEPTH`] below the terrain line and each
    /// leg on its hinge (within [`JOINT_GAP_TOLERANCE`]).
    fn is_physical(&self, terrain: &Terrain) -> bool {
        let deep = self.ground_penetrations(terrain).into_iter().any(|d| d > REDO_DEPTH);
        let loose = (0..2).any(|k| self.joint_gap(k).is_some_and(|g| g > JOINT_GAP_TOLERANCE));
        !deep && !loose
    }

    /// [`World::vertex_depth`] of the lander body, `legs[0]` and `legs[1]`.
    fn ground_penetrations(&self, terrain: &Terrain) -> [f64; 3] {
        [self.lander_collider, self.leg_colliders[0], self.leg_colliders[1]].map(|c| self.vertex_depth(c, terrain))
    }

    /// The distance (m) between the two ends of leg `k`'s hinge: its anchor
    /// on the lander and its anchor on the leg, at the bodies' current
    /// poses. The multibody keeps it zero; a pose moved by anything else
    /// (CCD's motion clamping) opens it.
    fn joint_gap(&self, k: usize) -> Option<f64> {
        let (mb, link) = self.multibody_joints.get(self.joints[k])?;
        let data = &mb.link(link)?.joint.data;
        let lander = self.bodies.get(self.lander)?;
        let leg = self.bodies.get(self.legs[k])?;
        let a1 = *lander.position() * data.local_anchor1();
        let a2 = *leg.position() * data.local_anchor2();
        Some(f64::from((a1 - a2).length()))
    }

    fn step(&mut self) {
        self.pipeline.0.step(
            Vector::new(0.0, self.gravity),
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
    }

    /// How far (m) the deepest vertex of `collider`'s shape lies below the
    /// terrain line at the bodies' current poses (0 when every vertex is on
    /// or above it; vertices beyond the terrain's ends are not counted).
    /// Computed from the shapes, not read from the narrow phase, whose
    /// manifolds date from the start of the last step.
    fn vertex_depth(&self, collider: ColliderHandle, terrain: &Terrain) -> f64 {
        let Some(co) = self.colliders.get(collider) else {
            return 0.0;
        };
        let pose = co.position();
        let mut depth = 0.0f64;
        shape_vertices(co.shape(), |p| {
            let q = pose * p;
            let (x, y) = (f64::from(q.x), f64::from(q.y));
            if (0.0..=W).contains(&x) {
                depth = depth.max(terrain.height_at(x) - y);
            }
            false
        });
        depth
    }

    /// Box2D's joint angle of leg `k` (see [`LunarLander::joint_angles`]).
    fn joint_angle(&self, k: usize) -> Option<f64> {
        let lander = self.bodies.get(self.lander)?;
        let leg = self.bodies.get(self.legs[k])?;
        let relative = f64::from(leg.rotation().angle()) - f64::from(lander.rotation().angle());
        Some(wrap(relative) - leg_reference_angle(k))
    }

    /// Sets the leg motors for the coming step. Box2D's motor drives each
    /// leg towards its inner limit at 0.3 rad/s and, at the limit, presses
    /// into it with up to 40 N m, so the leg yields only to a load above
    /// 40 N m. Pressing a rigid motor into rapier's limit (which acts only
    /// once the joint is past it) makes the leg chatter, and a velocity
    /// motor holding still lets it creep; so near the limit the motor is a
    /// stiff, damped spring to the limit, still capped at 40 N m.
    fn set_leg_motors(&mut self) {
        for k in 0..2 {
            let Some(q) = self.joint_angle(k) else { continue };
            let (inner, speed) = if k == 0 { (0.4, -0.3) } else { (-0.4, 0.3) };
            let near = (q - inner).abs() <= LIMIT_TOLERANCE || (q - inner) * speed > 0.0;
            if let Some((mb, link)) = self.multibody_joints.get_mut(self.joints[k])
                && let Some(link) = mb.link_mut(link)
            {
                let data = &mut link.joint.data;
                if near {
                    data.set_motor(JointAxis::AngX, inner as f32, 0.0, HOLD_STIFFNESS, HOLD_DAMPING);
                } else {
                    data.set_motor(JointAxis::AngX, 0.0, speed as f32, 0.0, MOTOR_DAMPING);
                }
            }
        }
    }

    /// The ground edges `collider` touches, as a bit mask over
    /// [`World::ground`].
    fn touching(&self, collider: ColliderHandle) -> u16 {
        let mut mask = 0;
        for pair in self.narrow_phase.contact_pairs_with(collider) {
            let Some(r) = pair.rigid() else { continue };
            let (other, first) = if pair.collider1 == collider {
                (pair.collider2, false)
            } else {
                (pair.collider1, true)
            };
            let Some(i) = self.ground.iter().position(|&g| g == other) else {
                continue;
            };
            for m in &r.manifolds {
                if m.points.iter().any(|p| p.dist <= TOUCH_DISTANCE) {
                    let sub = if first { m.subshape1 } else { m.subshape2 };
                    mask |= 1 << (i + sub as usize);
                }
            }
        }
        mask
    }
}

/// The terrain of an episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Terrain {
    /// x of the chunk boundaries (m).
    pub chunk_x: [f64; CHUNKS],
    /// Smoothed heights at the chunk boundaries (m).
    pub smooth_y: [f64; CHUNKS],
    /// Left flag (m).
    pub helipad_x1: f64,
    /// Right flag (m).
    pub helipad_x2: f64,
    /// Helipad height (m).
    pub helipad_y: f64,
}

impl Terrain {
    /// gymnasium's terrain from its 12 height draws.
    pub fn from_heights(mut height: [f64; CHUNKS + 1]) -> Self {
        let mut chunk_x = [0.0; CHUNKS];
        for (i, x) in chunk_x.iter_mut().enumerate() {
            *x = W / (CHUNKS - 1) as f64 * i as f64;
        }
        let helipad_y = H / 4.0;
        for h in &mut height[CHUNKS / 2 - 2..=CHUNKS / 2 + 2] {
            *h = helipad_y;
        }
        let mut smooth_y = [0.0; CHUNKS];
        for (i, y) in smooth_y.iter_mut().enumerate() {
            // Python's height[-1] is height[CHUNKS].
            let prev = if i == 0 { height[CHUNKS] } else { height[i - 1] };
            *y = 0.33 * (prev + height[i] + height[i + 1]);
        }
        Self {
            chunk_x,
            smooth_y,
            helipad_x1: chunk_x[CHUNKS / 2 - 1],
            helipad_x2: chunk_x[CHUNKS / 2 + 1],
            helipad_y,
        }
    }

    /// Terrain height at `x` (linear between chunk boundaries), for tests and
    /// diagnostics.
    pub fn height_at(&self, x: f64) -> f64 {
        let last = CHUNKS - 1;
        if x <= self.chunk_x[0] {
            return self.smooth_y[0];
        }
        for i in 0..last {
            let (x0, x1) = (self.chunk_x[i], self.chunk_x[i + 1]);
            if x <= x1 {
                let t = (x - x0) / (x1 - x0);
                return self.smooth_y[i] + t * (self.smooth_y[i + 1] - self.smooth_y[i]);
            }
        }
        self.smooth_y[last]
    }

    /// The steepest |slope| of the terrain line: a point `c` above the line
    /// is at least `c / sqrt(1 + slope^2)` from it.
    pub fn steepest_slope(&self) -> f64 {
        (0..CHUNKS - 1)
            .map(|i| ((self.smooth_y[i + 1] - self.smooth_y[i]) / (self.chunk_x[i + 1] - self.chunk_x[i])).abs())
            .fold(0.0, f64::max)
    }
}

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

fn v(x: f64, y: f64) -> Vector {
    Vector::new(x as f32, y as f32)
}

fn groups(member: u32, filter: u32) -> InteractionGroups {
    InteractionGroups::new(
        Group::from_bits_truncate(member),
        Group::from_bits_truncate(filter),
        InteractionTestMode::And,
    )
}

/// A Box2D fixture: the shape with Box2D's polygon skin, `density`,
/// `friction`, restitution 0, Box2D's mixing rules (geometric-mean
/// friction, maximum restitution) and its collision groups. Density 0 keeps
/// rapier's default (static ground).
fn fixture(shape: ColliderBuilder, density: f32, friction: f32, groups: InteractionGroups) -> ColliderBuilder {
    let shape = if density > 0.0 { shape.density(density) } else { shape };
    shape
        .contact_skin(BOX2D_SKIN)
        .friction(friction)
        .restitution(0.0)
        .friction_combine_rule(CoefficientCombineRule::GeometricMean)
        .restitution_combine_rule(CoefficientCombineRule::Max)
        .collision_groups(groups)
}

/// Calls `f` on each vertex (in the shape's frame) of a cuboid or convex
/// polygon until it returns true; returns whether it did.
fn shape_vertices(shape: &dyn Shape, mut f: impl FnMut(Vector) -> bool) -> bool {
    if let Some(c) = shape.as_cuboid() {
        let h = c.half_extents;
        [v(-1.0, -1.0) * h, v(1.0, -1.0) * h, v(1.0, 1.0) * h, v(-1.0, 1.0) * h]
            .into_iter()
            .any(f)
    } else if let Some(p) = shape.as_convex_polygon() {
        p.points().iter().any(|&q| f(q))
    } else {
        false
    }
}

/// The reference angle of leg `k`'s joint: its initial angle relative to the
/// lander, `0.05 i` with `i = -1` for `legs[0]` and `+1` for `legs[1]`
/// (pybox2d's `revoluteJointDef` sets `referenceAngle` from the bodies).
fn leg_reference_angle(k: usize) -> f64 {
    if k == 0 { -0.05 } else { 0.05 }
}

/// Wraps an angle difference into [-pi, pi].
fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let mut a = a % TAU;
    if a > PI {
        a -= TAU;
    } else if a < -PI {
        a += TAU;
    }
    a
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

    /// Box2D joint angles of the two legs (leg angle minus lander angle minus
    /// the joint's reference angle `0.05 i`), if reset; the limits are
    /// [0.4, 0.9] for `legs[0]` and [-0.9, -0.4] for `legs[1]`.
    pub fn joint_angles(&self) -> Option<[f64; 2]> {
        let w = &self.episode.as_ref()?.world;
        Some([w.joint_angle(0)?, w.joint_angle(1)?])
    }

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

    fn build(&self, rng: &mut Pcg64) -> Result<Episode, EnvError> {
        let mut heights = [0.0; CHUNKS + 1];
        for h in &mut heights {
            *h = rng.uniform(0.0, H / 2.0);
        }
        let terrain = Terrain::from_heights(heights);

        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let mut multibody_joints = MultibodyJointSet::new();

        let ground_groups = groups(GROUND_GROUP, u32::MAX);
        let moon = bodies.insert(RigidBodyBuilder::fixed());
        let mut add_ground = |shape: ColliderBuilder, friction: f32| {
            colliders.insert_with_parent(fixture(shape, 0.0, friction, ground_groups), moon, &mut bodies)
        };
        let mut ground = Vec::with_capacity(2);
        ground.push(add_ground(ColliderBuilder::segment(v(0.0, 0.0), v(W, 0.0)), 0.2));
        // One polyline for the terrain so rapier treats the chunk joints as
        // internal edges; Box2D's separate edge fixtures are its segments
        // (bit `1 + segment` of a contact mask).
        let points: Vec<Vector> = (0..CHUNKS)
            .map(|i| v(terrain.chunk_x[i], terrain.smooth_y[i]))
            .collect();
        ground.push(add_ground(ColliderBuilder::polyline(points, None), 0.1));

        let initial_x = W / 2.0;
        let initial_y = H;
        let lander = bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(v(initial_x, initial_y))
                .can_sleep(false)
                .ccd_enabled(true)
                .soft_ccd_prediction(SOFT_CCD_PREDICTION),
        );
        let poly: Vec<Vector> = LANDER_POLY.iter().map(|&(x, y)| v(x / SCALE, y / SCALE)).collect();
        let lander_shape = ColliderBuilder::convex_polyline(poly)
            .ok_or_else(|| EnvError::InvalidConfig("lander polygon is not convex".into()))?;
        let lander_collider = colliders.insert_with_parent(
            fixture(lander_shape, 5.0, 0.1, groups(LANDER_GROUP, GROUND_GROUP)),
            lander,
            &mut bodies,
        );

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

        let mut legs = [lander; 2];
        let mut leg_colliders = [lander_collider; 2];
        let mut joints = [MultibodyJointHandle::invalid(); 2];
        for (k, i) in [-1.0f64, 1.0].into_iter().enumerate() {
            let leg = bodies.insert(
                RigidBodyBuilder::dynamic()
                    .translation(v(initial_x - i * LEG_AWAY / SCALE, initial_y))
                    .rotation((i * 0.05) as f32)
                    .can_sleep(false)
                    .ccd_enabled(true)
                    .soft_ccd_prediction(SOFT_CCD_PREDICTION),
            );
            let leg_shape = ColliderBuilder::cuboid((LEG_W / SCALE) as f32, (LEG_H / SCALE) as f32);
            leg_colliders[k] = colliders.insert_with_parent(
                fixture(leg_shape, 1.0, 0.2, groups(LEG_GROUP, GROUND_GROUP)),
                leg,
                &mut bodies,
            );
            // Box2D's revolute joint: pybox2d sets its reference angle to
            // the leg's initial angle relative to the lander (0.05 i) and
            // measures the limits from there; the motor drives the joint at
            // 0.3 i rad/s with at most 40 N m. Impulse joints cannot give
            // rapier's solver that torque (each iteration sees only the leg's
            // own small inertia, not its inertia about the joint, so the
            // motor delivers a few N m and the legs fold under the lander);
            // a multibody joint solves the motor in joint space with the
            // articulated inertia, as Box2D's 180 velocity iterations do.
            let limits = if k == 0 { [0.9 - 0.5, 0.9] } else { [-0.9, -0.9 + 0.5] };
            let mut hinge: GenericJoint = RevoluteJointBuilder::new()
                .local_anchor1(Vector::ZERO)
                .local_anchor2(v(i * LEG_AWAY / SCALE, LEG_DOWN / SCALE))
                .contacts_enabled(false)
                .limits(limits)
                .motor_model(MotorModel::ForceBased)
                .motor_velocity((0.3 * i) as f32, MOTOR_DAMPING)
                .motor_max_force(LEG_SPRING_TORQUE as f32)
                .into();
            hinge.local_frame1 = Pose::rotation(leg_reference_angle(k) as f32);
            joints[k] = multibody_joints
                .insert(lander, leg, hinge, true)
                .ok_or_else(|| EnvError::InvalidConfig("the leg joint could not be created".into()))?;
            legs[k] = leg;
        }

        let world = World {
            gravity: self.config.gravity as f32,
            params: solver_parameters(),
            islands: IslandManager::new(),
            broad_phase: DefaultBroadPhase::default(),
            narrow_phase: NarrowPhase::new(),
            bodies,
            colliders,
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints,
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
            pipeline: Pipeline::default(),
            lander,
            legs,
            lander_collider,
            leg_colliders,
            ground,
            joints,
            #[cfg(test)]
            single_pass: false,
        };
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{Env, TaskEnv};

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
