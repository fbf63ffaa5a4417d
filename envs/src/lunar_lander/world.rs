//! The rapier world of a LunarLander episode: how it is built from the
//! terrain, the physics of one env step (with the finer re-runs of a step
//! that comes out unphysical) and the measurements the rules read (contacts,
//! joint angles, penetration depths). The module docs of
//! [`crate::lunar_lander`] say how this stands in for gymnasium's Box2D.

use rapier2d::prelude::*;
use serde::{Deserialize, Serialize};

use super::{CHUNKS, FPS, H, LANDER_POLY, LEG_AWAY, LEG_DOWN, LEG_H, LEG_SPRING_TORQUE, LEG_W, SCALE, Terrain, W};
use crate::error::EnvError;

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
/// How many steps' travel at its current speed (twice
/// [`World::may_reach_ground`]'s) a vertex must be from the terrain line,
/// beyond [`FLIGHT_MARGIN`], for a step to be flown as one rigid body
/// ([`World::fly`]).
const FLIGHT_SPEED_FACTOR: f64 = 4.0;
/// Clearance (m) a vertex keeps above the terrain line, besides
/// [`FLIGHT_SPEED_FACTOR`]'s travel, for a step to be flown: rapier's
/// soft-CCD prediction distance, so the multibody has taken over before
/// rapier could predict any contact. Measured over 10^6 random-action
/// steps (the stability test's stream) and gymnasium's heuristic over
/// seeds 0-999 (Box2D 243.4, 90.6% >= 200, length 257.8; the multibody
/// alone 243.0, 90.7%, 255.4), in an experimental build of this design
/// that rounds differently: 0.1 m 238.5, 89.6%, 252.6, one leg 0.23 m
/// deep; 0.5 m 238.3, 89.8%, 250.4, no leg deeper than 2.8 cm. This
/// build, 0.5 m: 237.8, 89.4%, 252.7.
const FLIGHT_MARGIN: f64 = SOFT_CCD_PREDICTION as f64;
/// Depth (m) below the terrain line of a vertex that makes a step be re-run.
pub(super) const REDO_DEPTH: f64 = 0.02;
/// Gap (m) between a hinge's two anchors that makes a step be re-run (the
/// multibody keeps it below a micrometre).
pub(super) const JOINT_GAP_TOLERANCE: f64 = 1.0e-4;
/// Distance (rad) from a leg's inner joint limit within which the motor
/// holds the leg instead of driving it (see `World::set_leg_motors`).
const LIMIT_TOLERANCE: f64 = 0.005;
/// Stiffness (N m/rad) of the motor's hold near the inner limit: full torque
/// at [`LIMIT_TOLERANCE`] from it.
const HOLD_STIFFNESS: f32 = (LEG_SPRING_TORQUE / LIMIT_TOLERANCE) as f32;
/// Damping (N m s/rad) of the hold.
const HOLD_DAMPING: f32 = 50.0;

/// Natural frequency (Hz) of the legs' joint limits. Rapier's default
/// (10^6 Hz, damping ratio 1) corrects a limit overrun within one substep
/// by a velocity that stays in the bodies: a leg overrunning its limit by
/// what it turns in a substep comes back about as fast as it came in, so a
/// hard hit on the outer limit bounced the lander up spinning (3 of 200
/// random-action episodes past the observation space's 2 pi, one step
/// gaining 72 J). A soft, heavily damped limit (10 Hz, damping ratio 10:
/// about 3 rad/s of correction per rad of overrun at the 2.5 ms substep)
/// stops the leg without giving that energy back. Measured over 300
/// random-action episodes (BENCHMARKS.md, "LunarLander-v3 fidelity"):
/// 20 Hz/5 and 10 Hz/10 both end every episode inside the observation
/// space; 10/10 also keeps every leg vertex of 10^6 random steps within
/// 2 cm of the surface. Box2D lets the legs pass their limits by up to
/// 1.16 rad; these pass them by at most 0.24 rad.
const LIMIT_FREQUENCY: f32 = 10.0;
/// Damping ratio of the legs' joint limits (see [`LIMIT_FREQUENCY`]).
const LIMIT_DAMPING_RATIO: f32 = 10.0;
/// Box2D's joint angle (rad) of `legs[0]` after gymnasium's reset step
/// (`-` of it for `legs[1]`): the legs are built at joint angle 0, outside
/// their limits, and Box2D's position iterations move them in without
/// giving them speed (0.539-0.545 over seeds 0-49, joint speed 0). The legs
/// start there, since a limit that pushes them in with a velocity (rapier's)
/// would throw them, and the lander with them, in the first step.
const RESET_JOINT_ANGLE: f64 = 0.54;

/// Collision group of the ground.
const GROUND_GROUP: u32 = 0x0001;
/// Collision group of the lander body (Box2D category 0x0010).
const LANDER_GROUP: u32 = 0x0010;
/// Collision group of the legs (Box2D category 0x0020).
const LEG_GROUP: u32 = 0x0020;
/// Where the lander's body starts (m): the top centre of the screen.
const INITIAL_X: f64 = W / 2.0;
/// See [`INITIAL_X`].
const INITIAL_Y: f64 = H;

/// The rapier integration parameters used for every world.
///
/// Box2D runs gymnasium's LunarLander with 180 velocity and 60 position
/// iterations. Rapier's TGS-soft solver converges much faster per iteration
/// because every iteration is a substep. Measured with the heuristic
/// controller over seeds 0-99 (with rigid joint limits): with 4 substeps the
/// landed lander jitters and the rest rule fires in only 60% of episodes; 6
/// to 16 substeps all land and rest in about 90% of episodes. With the soft
/// limits (`LIMIT_FREQUENCY`) 4 substeps of 2 PGS iterations rest in 93%,
/// but let legs sink past the stability tests' bounds (BENCHMARKS.md). 8 (each with one PGS and one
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
pub(super) struct World {
    gravity: f32,
    params: IntegrationParameters,
    islands: IslandManager,
    broad_phase: DefaultBroadPhase,
    narrow_phase: NarrowPhase,
    pub(super) bodies: RigidBodySet,
    pub(super) colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    pub(super) multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
    #[serde(skip)]
    pipeline: Pipeline,
    pub(super) lander: RigidBodyHandle,
    pub(super) legs: [RigidBodyHandle; 2],
    pub(super) lander_collider: ColliderHandle,
    pub(super) leg_colliders: [ColliderHandle; 2],
    /// The ground edges: the bottom line, then the terrain chunks left to
    /// right (bit `i` of a contact mask).
    ground: Vec<ColliderHandle>,
    /// The legs' joints.
    joints: [MultibodyJointHandle; 2],
    /// Whether the last step was flown as one rigid body ([`World::fly`]):
    /// rapier's contacts then date from an earlier step, and none was
    /// near.
    #[serde(default)]
    pub(super) in_flight: bool,
    /// Tests only: one rapier step per env step, never re-run, to compare
    /// with what [`World::simulate_step`] does.
    #[cfg(test)]
    #[serde(skip)]
    pub(super) single_pass: bool,
}

impl World {
    /// The world of one episode, built as gymnasium builds it: the ground
    /// edges along `terrain`, the lander at the top centre, its two legs on
    /// motorised hinges (rapier hands out the handles in this order).
    pub(super) fn new(gravity: f64, terrain: &Terrain) -> Result<Self, EnvError> {
        let mut bodies = RigidBodySet::new();
        let mut colliders = ColliderSet::new();
        let mut multibody_joints = MultibodyJointSet::new();
        let ground = add_ground(&mut bodies, &mut colliders, terrain);
        let (lander, lander_collider) = add_lander(&mut bodies, &mut colliders)?;
        let mut legs = [lander; 2];
        let mut leg_colliders = [lander_collider; 2];
        let mut joints = [MultibodyJointHandle::invalid(); 2];
        for k in 0..2 {
            (legs[k], leg_colliders[k], joints[k]) =
                add_leg(&mut bodies, &mut colliders, &mut multibody_joints, lander, k)?;
        }
        Ok(Self {
            gravity: gravity as f32,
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
            in_flight: false,
            #[cfg(test)]
            single_pass: false,
        })
    }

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
    pub(super) fn simulate_step(&mut self, terrain: &Terrain) {
        self.in_flight = false;
        if self.legs_held() && !self.may_reach_ground_within(terrain, FLIGHT_SPEED_FACTOR, FLIGHT_MARGIN) {
            self.in_flight = self.fly();
            if self.in_flight {
                return;
            }
        }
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
        self.may_reach_ground_within(terrain, 2.0, NEAR_GROUND)
    }

    /// Whether a vertex moving on at `factor` times its current speed, in
    /// any direction, would come within `margin` of the terrain line in
    /// this step.
    fn may_reach_ground_within(&self, terrain: &Terrain, factor: f64, margin: f64) -> bool {
        let dt = f64::from(self.params.dt);
        let slope = terrain.steepest_slope();
        let to_distance = 1.0 / (1.0 + slope * slope).sqrt();
        self.parts().into_iter().any(|(body, collider)| {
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
                (y - terrain.height_at(x)) * to_distance < factor * speed * dt + margin
            })
        })
    }

    /// The lander, `legs[0]` and `legs[1]`, each with its collider.
    fn parts(&self) -> [(RigidBodyHandle, ColliderHandle); 3] {
        [
            (self.lander, self.lander_collider),
            (self.legs[0], self.leg_colliders[0]),
            (self.legs[1], self.leg_colliders[1]),
        ]
    }

    /// Whether both legs are held at their inner limits (within
    /// [`LIMIT_TOLERANCE`]), where the motors keep them in flight.
    fn legs_held(&self) -> bool {
        (0..2).all(|k| {
            self.joint_angle(k)
                .is_some_and(|q| (q - inner_limit(k)).abs() <= LIMIT_TOLERANCE)
        })
    }

    /// One step of free flight, the lander and its held legs moving as one
    /// rigid body under gravity and the step's force and torque on the
    /// lander, in [`SOLVER_ITERATIONS`] semi-implicit Euler substeps as
    /// rapier integrates a body; the legs keep their joint angles and lose
    /// their joint speeds. Returns false, having done nothing, if the
    /// multibody is missing.
    ///
    /// Why: with the legs at their limits the three bodies are one rigid
    /// body (Box2D's motors press the legs into the limits with up to
    /// 40 N m, and in flight nothing loads them near that), so rapier's
    /// multibody solver, 60% of a step, is work without effect there; it
    /// also turned the lander 6% slower under a side engine than the rigid
    /// body does (its legs hang on the soft limits and the motors' hold).
    /// Only steps far from the ground are flown (see
    /// [`FLIGHT_SPEED_FACTOR`]), so no contact can arise in one, and the
    /// next rapier step starts from these poses and velocities.
    fn fly(&mut self) -> bool {
        let Some(link) = self.multibody_joints.rigid_body_link(self.lander).copied() else {
            return false;
        };
        let Some(mb) = self.multibody_joints.get_multibody(link.multibody) else {
            return false;
        };
        let gv = mb.generalized_velocity();
        if gv.len() != 5 {
            return false;
        }
        let (v_lander, w_start) = (Vector::new(gv[0], gv[1]), gv[2]);
        let mut mass = [0.0f32; 3];
        let mut com = [Vector::ZERO; 3];
        let mut inertia = [0.0f32; 3];
        for (i, (h, _)) in self.parts().into_iter().enumerate() {
            let Some(b) = self.bodies.get(h) else { return false };
            mass[i] = b.mass();
            com[i] = b.center_of_mass();
            inertia[i] = b.mass_properties().local_mprops.principal_inertia();
        }
        let total: f32 = mass.iter().sum();
        let centre = (com[0] * mass[0] + com[1] * mass[1] + com[2] * mass[2]) / total;
        let inertia: f32 = (0..3)
            .map(|i| inertia[i] + mass[i] * (com[i] - centre).length_squared())
            .sum();
        let Some(lander) = self.bodies.get(self.lander) else {
            return false;
        };
        let (force, torque) = (lander.user_force(), lander.user_torque());
        let pose = *lander.position();
        // The lander's centre of mass and origin relative to the whole
        // body's centre, which turn with it.
        let (arm, origin) = (com[0] - centre, pose.translation - centre);
        let cross = |w: f32, r: Vector| Vector::new(-w * r.y, w * r.x);
        let (mut v, mut w) = (v_lander + cross(w_start, centre - com[0]), w_start);
        let (mut p, mut turned) = (centre, 0.0f32);
        let n = self.params.num_solver_iterations.max(1);
        let h = self.params.dt / n as f32;
        let g = Vector::new(0.0, self.gravity);
        for _ in 0..n {
            let lever = Rotation::new(turned) * arm;
            v += (force / total + g) * h;
            w += (torque + lever.perp_dot(force)) / inertia * h;
            p += v * h;
            turned += w * h;
        }
        let rot = Rotation::new(turned);
        let v_lander = v + cross(w, rot * arm);
        let moved = p + rot * origin - pose.translation;
        if let Some(mb) = self.multibody_joints.get_multibody_mut(link.multibody) {
            // The root's free joint keeps the lander's origin and its
            // unwrapped angle as coordinates, and rapier 0.36 re-derives
            // the rotation from that angle at every substep, so the pose is
            // moved through the coordinates (setting the body's pose would
            // leave the angle behind, and the next rapier step would turn
            // the lander back).
            mb.apply_displacements(&[moved.x, moved.y, turned, 0.0, 0.0]);
            mb.forward_kinematics(&self.bodies, false);
            mb.update_rigid_bodies(&mut self.bodies, true);
            let mut gv = mb.generalized_velocity_mut();
            (gv[0], gv[1], gv[2], gv[3], gv[4]) = (v_lander.x, v_lander.y, w, 0.0, 0.0);
        }
        // Rapier moves colliders with their bodies in its own step; the
        // depth and contact reads between steps use the colliders' poses.
        for (body, collider) in self.parts() {
            let Some(b) = self.bodies.get(body) else { continue };
            let pose = *b.position();
            if let Some(co) = self.colliders.get_mut(collider) {
                let local = co.position_wrt_parent().copied().unwrap_or(Pose::IDENTITY);
                co.set_position(pose * local);
            }
        }
        self.sync_velocities();
        true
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
        self.sync_velocities();
    }

    /// Writes the multibody's end-of-step velocities to the three bodies.
    ///
    /// Rapier derives a multibody link's body velocity from the joint-space
    /// velocities at the start of each substep, not after the last one, so
    /// after a step the bodies report their velocities one substep late (the
    /// initial push showed 7/8 of its effect at reset and the last 1/8 a
    /// step later). The lander is the root (its joint-space velocity is its
    /// centre of mass's); a leg turns at the lander's rate plus its joint
    /// rate about its hinge, which sits at the lander's origin.
    fn sync_velocities(&mut self) {
        let Some(link) = self.multibody_joints.rigid_body_link(self.lander).copied() else {
            return;
        };
        let Some(mb) = self.multibody_joints.get_multibody(link.multibody) else {
            return;
        };
        let gv = mb.generalized_velocity();
        if gv.len() != 5 {
            return;
        }
        let (v_lander, w_lander, q_dots) = (Vector::new(gv[0], gv[1]), gv[2], [gv[3], gv[4]]);
        let Some(lander) = self.bodies.get_mut(self.lander) else {
            return;
        };
        lander.set_linvel(v_lander, false);
        lander.set_angvel(w_lander, false);
        let (c_lander, hinge) = (lander.center_of_mass(), lander.translation());
        for (k, q_dot) in q_dots.into_iter().enumerate() {
            if let Some(leg) = self.bodies.get_mut(self.legs[k]) {
                let c = leg.center_of_mass();
                let cross = |w: f32, r: Vector| Vector::new(-w * r.y, w * r.x);
                leg.set_linvel(
                    v_lander + cross(w_lander, c - c_lander) + cross(q_dot, c - hinge),
                    false,
                );
                leg.set_angvel(w_lander + q_dot, false);
            }
        }
    }

    /// No vertex deeper than [`REDO_DEPTH`] below the terrain line and each
    /// leg on its hinge (within [`JOINT_GAP_TOLERANCE`]).
    fn is_physical(&self, terrain: &Terrain) -> bool {
        let deep = self.ground_penetrations(terrain).into_iter().any(|d| d > REDO_DEPTH);
        let loose = (0..2).any(|k| self.joint_gap(k).is_some_and(|g| g > JOINT_GAP_TOLERANCE));
        !deep && !loose
    }

    /// [`World::vertex_depth`] of the lander body, `legs[0]` and `legs[1]`.
    pub(super) fn ground_penetrations(&self, terrain: &Terrain) -> [f64; 3] {
        [self.lander_collider, self.leg_colliders[0], self.leg_colliders[1]].map(|c| self.vertex_depth(c, terrain))
    }

    /// The distance (m) between the two ends of leg `k`'s hinge: its anchor
    /// on the lander and its anchor on the leg, at the bodies' current
    /// poses. The multibody keeps it zero; a pose moved by anything else
    /// (CCD's motion clamping) opens it.
    pub(super) fn joint_gap(&self, k: usize) -> Option<f64> {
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
    pub(super) fn joint_angle(&self, k: usize) -> Option<f64> {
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
            let inner = inner_limit(k);
            let speed = if k == 0 { -0.3 } else { 0.3 };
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
    pub(super) fn touching(&self, collider: ColliderHandle) -> u16 {
        let mut mask = 0;
        // A flown step started with every vertex far from the ground, and
        // rapier's contacts, like Box2D's, are those at a step's start.
        if self.in_flight {
            return mask;
        }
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

/// The ground: the bottom line and the terrain line, fixed to the moon body.
fn add_ground(bodies: &mut RigidBodySet, colliders: &mut ColliderSet, terrain: &Terrain) -> Vec<ColliderHandle> {
    let ground_groups = groups(GROUND_GROUP, u32::MAX);
    let moon = bodies.insert(RigidBodyBuilder::fixed());
    let mut add_ground = |shape: ColliderBuilder, friction: f32| {
        colliders.insert_with_parent(fixture(shape, 0.0, friction, ground_groups), moon, bodies)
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
    ground
}

/// The lander's body at the top centre and its polygon.
fn add_lander(
    bodies: &mut RigidBodySet,
    colliders: &mut ColliderSet,
) -> Result<(RigidBodyHandle, ColliderHandle), EnvError> {
    let lander = bodies.insert(
        RigidBodyBuilder::dynamic()
            .translation(v(INITIAL_X, INITIAL_Y))
            .can_sleep(false)
            .ccd_enabled(true)
            .soft_ccd_prediction(SOFT_CCD_PREDICTION),
    );
    let poly: Vec<Vector> = LANDER_POLY.iter().map(|&(x, y)| v(x / SCALE, y / SCALE)).collect();
    let lander_shape = ColliderBuilder::convex_polyline(poly)
        .ok_or_else(|| EnvError::InvalidConfig("lander polygon is not convex".into()))?;
    let collider = colliders.insert_with_parent(
        fixture(lander_shape, 5.0, 0.1, groups(LANDER_GROUP, GROUND_GROUP)),
        lander,
        bodies,
    );
    Ok((lander, collider))
}

/// Leg `k` (gymnasium's `i = -1` for `legs[0]`, `+1` for `legs[1]`): its
/// body, its box and its hinge on the lander.
fn add_leg(
    bodies: &mut RigidBodySet,
    colliders: &mut ColliderSet,
    multibody_joints: &mut MultibodyJointSet,
    lander: RigidBodyHandle,
    k: usize,
) -> Result<(RigidBodyHandle, ColliderHandle, MultibodyJointHandle), EnvError> {
    let i = if k == 0 { -1.0f64 } else { 1.0 };
    let leg = bodies.insert(
        RigidBodyBuilder::dynamic()
            .translation(v(INITIAL_X - i * LEG_AWAY / SCALE, INITIAL_Y))
            .rotation((i * 0.05) as f32)
            .can_sleep(false)
            .ccd_enabled(true)
            .soft_ccd_prediction(SOFT_CCD_PREDICTION),
    );
    let leg_shape = ColliderBuilder::cuboid((LEG_W / SCALE) as f32, (LEG_H / SCALE) as f32);
    let collider = colliders.insert_with_parent(
        fixture(leg_shape, 1.0, 0.2, groups(LEG_GROUP, GROUND_GROUP)),
        leg,
        bodies,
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
    hinge.softness = SpringCoefficients::new(LIMIT_FREQUENCY, LIMIT_DAMPING_RATIO);
    let joint = multibody_joints
        .insert(lander, leg, hinge, true)
        .ok_or_else(|| EnvError::InvalidConfig("the leg joint could not be created".into()))?;
    // The leg starts where Box2D's first step puts it (see
    // [`RESET_JOINT_ANGLE`]): the joint's coordinate is the multibody's
    // last, since this leg's link was just appended.
    if let Some((mb, _)) = multibody_joints.get_mut(joint) {
        let mut disp = vec![0.0; mb.ndofs()];
        if let Some(d) = disp.last_mut() {
            *d = (-i * RESET_JOINT_ANGLE) as f32;
        }
        mb.apply_displacements(&disp);
        mb.forward_kinematics(bodies, true);
        mb.update_rigid_bodies(bodies, true);
    }
    Ok((leg, collider, joint))
}

pub(super) fn v(x: f64, y: f64) -> Vector {
    Vector::new(x as f32, y as f32)
}

pub(super) fn groups(member: u32, filter: u32) -> InteractionGroups {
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
pub(super) fn fixture(
    shape: ColliderBuilder,
    density: f32,
    friction: f32,
    groups: InteractionGroups,
) -> ColliderBuilder {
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
pub(super) fn shape_vertices(shape: &dyn Shape, mut f: impl FnMut(Vector) -> bool) -> bool {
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

/// Box2D's joint angle (rad) of leg `k`'s inner limit, where its motor
/// drives and holds it.
fn inner_limit(k: usize) -> f64 {
    if k == 0 { 0.4 } else { -0.4 }
}

/// The reference angle of leg `k`'s joint: its initial angle relative to the
/// lander, `0.05 i` with `i = -1` for `legs[0]` and `+1` for `legs[1]`
/// (pybox2d's `revoluteJointDef` sets `referenceAngle` from the bodies).
pub(super) fn leg_reference_angle(k: usize) -> f64 {
    if k == 0 { -0.05 } else { 0.05 }
}

/// Wraps an angle difference into [-pi, pi].
pub(super) fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let mut a = a % TAU;
    if a > PI {
        a -= TAU;
    } else if a < -PI {
        a += TAU;
    }
    a
}
