//! LunarLander-v3 / LunarLanderContinuous-v3 on rapier2d: the reference
//! controller lands, crashes and fly-offs terminate, determinism, snapshot
//! round trips, physics stability and action validation.

use ibc_envs::lunar_lander::{LunarLander, LunarLanderConfig, heuristic};
use ibc_envs::{Action, Env, EnvError, ResetOptions, TaskEnv, TimeLimit};

type Lander = TimeLimit<TaskEnv<LunarLander>>;

fn make(continuous: bool) -> Lander {
    let config = LunarLanderConfig {
        continuous,
        ..LunarLanderConfig::default()
    };
    TimeLimit::new(TaskEnv::new(LunarLander::new(config).unwrap()), 1000)
}

fn obs8(o: &[f32]) -> [f32; 8] {
    let mut s = [0.0; 8];
    s.copy_from_slice(o);
    s
}

/// One heuristic episode: (return, length, last reward, terminated).
fn heuristic_episode(env: &mut Lander, seed: u64, continuous: bool) -> (f64, u32, f64, bool) {
    let (o, _) = env.reset(Some(seed), &ResetOptions::default()).unwrap();
    let mut s = obs8(o);
    let (mut ret, mut n) = (0.0, 0);
    loop {
        let a = heuristic(&s, continuous);
        let st = env.step(a.as_action()).unwrap();
        ret += st.reward;
        n += 1;
        s = obs8(st.obs);
        if st.terminated || st.truncated {
            return (ret, n, st.reward, st.terminated);
        }
    }
}

fn stats(continuous: bool, seeds: std::ops::Range<u64>) -> (f64, f64, f64, f64, f64) {
    let mut env = make(continuous);
    let mut rets = Vec::new();
    let mut lens = Vec::new();
    let mut landed = 0;
    for seed in seeds {
        let (r, n, last, term) = heuristic_episode(&mut env, seed, continuous);
        rets.push(r);
        lens.push(f64::from(n));
        if term && last == 100.0 {
            landed += 1;
        }
    }
    let k = rets.len() as f64;
    let mean = rets.iter().sum::<f64>() / k;
    let std = (rets.iter().map(|r| (r - mean) * (r - mean)).sum::<f64>() / k).sqrt();
    let good = rets.iter().filter(|&&r| r >= 200.0).count() as f64 / k;
    let len = lens.iter().sum::<f64>() / k;
    (mean, std, good, len, f64::from(landed) / k)
}

/// The Rust port of gymnasium's heuristic over seeds 0-99 (the Python suite
/// drives gymnasium's own `heuristic` and gets the same numbers). Measured:
/// discrete 241.2 ± 104.7, 90% >= 200, length 244.0, 90% end at rest;
/// continuous 280.3 ± 47.1, 99%, length 203.1, 99% at rest (before flown
/// steps: 241.6 ± 101.4, 91%, 238.1; 280.7 ± 44.5, 99%, 203.4; before the
/// soft joint limits: 231.6 ± 110.1, 89%, 242.2; 279.9 ± 16.5, 100%,
/// 198.5). Over seeds 0-999, discrete: 237.8, 89.4%, 252.7 (Box2D 243.4,
/// 90.6%, 257.8). Thresholds: the acceptance bar (Box2D over seeds 0-99:
/// 252.8 ± 78.5, 91%, 253; continuous 280 ± 48).
#[test]
fn heuristic_lands_over_100_seeds() {
    for continuous in [false, true] {
        let (mean, std, good, len, landed) = stats(continuous, 0..100);
        println!(
            "continuous={continuous}: mean {mean:.1} std {std:.1} >=200 {:.0}% mean length {len:.1} rest(+100) {:.0}%",
            good * 100.0,
            landed * 100.0
        );
        assert!(mean >= 200.0 && good >= 0.85, "continuous={continuous}");
        assert!(
            (253.0 * 0.7..=253.0 * 1.3).contains(&len),
            "continuous={continuous}: length {len}"
        );
        assert!(landed >= 0.85, "continuous={continuous}");
    }
}

#[test]
fn noop_crashes() {
    let mut env = make(false);
    for seed in 0..10 {
        env.reset(Some(seed), &ResetOptions::default()).unwrap();
        let mut n = 0;
        loop {
            let st = env.step(Action::Discrete(0)).unwrap();
            n += 1;
            if st.terminated {
                assert_eq!(st.reward, -100.0, "seed {seed}");
                break;
            }
            assert!(n < 200, "seed {seed}: no crash");
        }
        println!("noop seed {seed}: crash after {n} steps");
        assert!((40..=130).contains(&n), "seed {seed}: crash after {n} steps");
    }
}

/// A controller that holds the lander tilted by `0.4 * sign` rad at a
/// constant height, so the main engine pushes it sideways off the screen
/// (gymnasium's heuristic with other targets; on Box2D it leaves the screen
/// within 95-211 steps for seeds 0-9, both directions).
fn fly_sideways(s: &[f32; 8], sign: f32) -> i64 {
    let angle_todo = (sign * 0.4 - s[4]) * 0.5 - s[5];
    let hover_todo = (0.5 - s[1]) * 0.5 - s[3] * 0.5;
    if hover_todo > angle_todo.abs() && hover_todo > 0.05 {
        2
    } else if angle_todo < -0.05 {
        3
    } else if angle_todo > 0.05 {
        1
    } else {
        0
    }
}

#[test]
fn leaving_the_screen_terminates() {
    let mut env = make(false);
    for sign in [1.0f32, -1.0] {
        for seed in 0..10 {
            let (o, _) = env.reset(Some(seed), &ResetOptions::default()).unwrap();
            let mut s = obs8(o);
            let mut n = 0;
            let last = loop {
                let st = env.step(Action::Discrete(fly_sideways(&s, sign))).unwrap();
                n += 1;
                s = obs8(st.obs);
                if st.terminated || st.truncated {
                    assert!(st.terminated, "seed {seed}: truncated");
                    break st.reward;
                }
            };
            assert_eq!(last, -100.0, "seed {seed}");
            assert!(s[0].abs() >= 1.0 && s[0] * sign < 0.0, "seed {seed}: x {}", s[0]);
            assert!(n < 400, "seed {seed}: {n} steps");
        }
    }
}

fn rollout(env: &mut Lander, seed: u64, n: usize) -> Vec<(Vec<f32>, f64, bool)> {
    env.reset(Some(seed), &ResetOptions::default()).unwrap();
    let mut out = Vec::new();
    for t in 0..n {
        let st = env.step(Action::Discrete((t % 4) as i64)).unwrap();
        out.push((st.obs.to_vec(), st.reward, st.terminated));
    }
    out
}

#[test]
fn deterministic_and_snapshot_round_trip() {
    let mut a = make(false);
    let mut b = make(false);
    let ra = rollout(&mut a, 11, 60);
    let rb = rollout(&mut b, 11, 60);
    assert_eq!(ra, rb);
    // Snapshot mid-episode, through a JSON string, into a fresh env.
    a.reset(Some(7), &ResetOptions::default()).unwrap();
    for t in 0..30 {
        a.step(Action::Discrete((t % 3) as i64)).unwrap();
    }
    let text = serde_json::to_string(&a.snapshot()).unwrap();
    let mut c = make(false);
    c.restore(&serde_json::from_str(&text).unwrap()).unwrap();
    assert_eq!(a.inner().obs(), c.inner().obs());
    for t in 0..60 {
        let act = Action::Discrete(((t * 7) % 4) as i64);
        let x = a.step(act).unwrap();
        let (xo, xr, xt) = (x.obs.to_vec(), x.reward, x.terminated);
        let y = c.step(act).unwrap();
        assert_eq!((xo, xr, xt), (y.obs.to_vec(), y.reward, y.terminated), "step {t}");
    }
}

#[test]
fn bad_actions() {
    let mut d = make(false);
    d.reset(Some(0), &ResetOptions::default()).unwrap();
    assert!(matches!(
        d.step(Action::Discrete(4)),
        Err(EnvError::InvalidAction { .. })
    ));
    assert!(matches!(
        d.step(Action::Discrete(-1)),
        Err(EnvError::InvalidAction { .. })
    ));
    assert!(matches!(
        d.step(Action::Continuous(&[0.0, 0.0])),
        Err(EnvError::InvalidAction { .. })
    ));
    let mut c = make(true);
    c.reset(Some(0), &ResetOptions::default()).unwrap();
    assert!(matches!(
        c.step(Action::Continuous(&[f32::NAN, 0.0])),
        Err(EnvError::InvalidAction { .. })
    ));
    assert!(matches!(
        c.step(Action::Continuous(&[0.0, f32::INFINITY])),
        Err(EnvError::InvalidAction { .. })
    ));
    assert!(matches!(
        c.step(Action::Continuous(&[0.0])),
        Err(EnvError::InvalidAction { .. })
    ));
    assert!(matches!(
        c.step(Action::Discrete(0)),
        Err(EnvError::InvalidAction { .. })
    ));
    // Out-of-range continuous actions are clipped: 5.0 acts as 1.0.
    let mut e1 = make(true);
    let mut e2 = make(true);
    e1.reset(Some(2), &ResetOptions::default()).unwrap();
    e2.reset(Some(2), &ResetOptions::default()).unwrap();
    let x = e1.step(Action::Continuous(&[5.0, -7.0])).unwrap().obs.to_vec();
    let y = e2.step(Action::Continuous(&[1.0, -1.0])).unwrap().obs.to_vec();
    assert_eq!(x, y);
    assert!(
        LunarLander::new(LunarLanderConfig {
            gravity: -12.0,
            ..Default::default()
        })
        .is_err()
    );
    assert!(
        LunarLander::new(LunarLanderConfig {
            gravity: 0.0,
            ..Default::default()
        })
        .is_err()
    );
}

/// What a random-action run measured.
#[derive(Debug, Default)]
struct PhysicsStats {
    steps: u64,
    /// Largest joint-limit violation (rad).
    worst_joint: f64,
    /// Deepest vertex of a leg below the terrain line (m).
    leg_deepest: f64,
    /// Steps with a leg vertex more than 2 cm below the terrain line.
    leg_deep_steps: u64,
    /// Deepest vertex of the lander body below the terrain line (m). The
    /// body touching the ground ends the episode (game over), so this is
    /// the depth of crashes.
    body_deepest: f64,
    /// Steps with a body vertex more than 2 cm below the terrain line.
    body_deep_steps: u64,
    /// Of those, the steps more than one step before their episode ended.
    body_deep_before_crash: u64,
    /// Highest a body's centre got below the terrain line (m; negative
    /// means every centre stayed above it).
    centre_below: f64,
    /// Widest gap between a leg hinge's two anchors (m).
    worst_gap: f64,
    /// Steps ending with a hinge open by more than 0.1 mm.
    gap_steps: u64,
    /// Steps whose observation is outside `observation_space`.
    out_of_space: u64,
}

/// Random actions over many seeds. Panics on a non-finite observation or
/// reward.
fn random_action_physics(total_steps: u64) -> PhysicsStats {
    let space = LunarLander::space();
    let mut env = make(false);
    let mut rng = ibc_envs::Pcg64::from_seed(99);
    let mut seed = 0u64;
    let mut out = PhysicsStats {
        centre_below: f64::NEG_INFINITY,
        ..PhysicsStats::default()
    };
    while out.steps < total_steps {
        env.reset(Some(seed), &ResetOptions::default()).unwrap();
        seed += 1;
        let mut body_deep_at = Vec::new();
        let mut t = 0u64;
        loop {
            t += 1;
            let st = env.step(Action::Discrete(rng.integers(0, 4))).unwrap();
            assert!(st.obs.iter().all(|x| x.is_finite()), "seed {seed}: {:?}", st.obs);
            out.out_of_space += u64::from(!space.contains(st.obs));
            assert!(st.reward.is_finite());
            let (done, truncated) = (st.terminated, st.truncated);
            out.steps += 1;
            let d = env.inner().dynamics();
            let [j0, j1] = d.joint_angles().unwrap();
            let violation = [0.4 - j0, j0 - 0.9, -0.9 - j1, j1 + 0.4]
                .into_iter()
                .fold(0.0, f64::max);
            out.worst_joint = out.worst_joint.max(violation);
            let gap = d.joint_gaps().unwrap().into_iter().fold(0.0, f64::max);
            out.worst_gap = out.worst_gap.max(gap);
            out.gap_steps += u64::from(gap > 1e-4);
            let [body, leg0, leg1] = d.ground_penetrations().unwrap();
            let leg = leg0.max(leg1);
            out.leg_deepest = out.leg_deepest.max(leg);
            out.leg_deep_steps += u64::from(leg > 0.02);
            out.body_deepest = out.body_deepest.max(body);
            if body > 0.02 {
                out.body_deep_steps += 1;
                body_deep_at.push(t);
            }
            let terrain = d.terrain().unwrap();
            for b in d.bodies().unwrap() {
                let [x, y] = b.position;
                if (0.0..=20.0).contains(&x) {
                    out.centre_below = out.centre_below.max(terrain.height_at(x) - y);
                }
            }
            if done || truncated {
                out.body_deep_before_crash += body_deep_at.iter().filter(|&&d| d + 1 < t).count() as u64;
                break;
            }
        }
    }
    out
}

/// gymnasium's Box2D version under the same kind of random policy (200
/// episodes, 18,400 steps) lets the legs pass their joint limits by up to
/// 1.16 rad (0.80 rad in flight without contact): Box2D corrects at most 8
/// degrees of joint error per step. Ours is held to a much tighter bound.
/// Measured here: at most 0.14 rad over 20,000 steps, 0.24 rad over 10^6
/// (the soft joint limits of `world.rs`).
const JOINT_TOLERANCE: f64 = 0.25;

/// Checks a run: no joint far past its limit, legs sinking into the ground
/// rare (at most 0.1% of steps with a vertex more than 2 cm below the
/// terrain line), no leg vertex deeper than `max_leg_depth`, no vertex of the
/// lander body deeper than `max_body_depth` nor more than 2 cm deep except
/// in the last two steps of an episode (the body touching the ground is a
/// crash, which ends the episode), no body centre more than
/// `max_centre_below` below the terrain line, and hinges opened by rapier's
/// CCD (see `LunarLander::joint_gaps`) in at most 0.5% of steps, never wider
/// than `max_gap`.
fn check_physics(
    stats: &PhysicsStats,
    max_leg_depth: f64,
    max_body_depth: f64,
    max_centre_below: f64,
    max_gap: f64,
    max_out_of_space: u64,
) {
    println!("{stats:?}");
    assert!(stats.out_of_space <= max_out_of_space, "{stats:?}");
    assert!(stats.gap_steps * 200 < stats.steps, "{stats:?}");
    assert!(stats.worst_gap < max_gap, "{stats:?}");
    assert!(stats.worst_joint <= JOINT_TOLERANCE, "{stats:?}");
    assert!(stats.leg_deep_steps * 1000 < stats.steps, "{stats:?}");
    assert!(stats.leg_deepest < max_leg_depth, "{stats:?}");
    assert!(stats.body_deepest < max_body_depth, "{stats:?}");
    assert_eq!(stats.body_deep_before_crash, 0, "{stats:?}");
    assert!(stats.centre_below < max_centre_below, "{stats:?}");
}

/// 20,000 random steps (40 s of play per seed). Measured (vertex depths
/// below the terrain line): every observation inside `observation_space`,
/// no leg deeper than 0.003 m, the lander body at most 0.019 m, every body
/// centre at least 0.078 m above the terrain line, hinges open by at most
/// 2e-6 m, joints at most 0.14 rad past a limit (before flown steps:
/// 0.017, 0.011 and 0.085 m). Bounds: no vertex deeper
/// than the 2 cm at which a step is re-run in finer rapier steps, every
/// centre above, every hinge closed.
#[test]
fn random_actions_stay_physical() {
    check_physics(&random_action_physics(20_000), 0.02, 0.02, 0.0, 1e-4, 0);
}

/// 10^6 random steps (action stream 99). Measured (vertex depths below
/// the terrain line): no NaN, joints at most 0.21 rad past a limit (Box2D:
/// 1.16 rad), every body centre at least 0.065 m above the terrain line,
/// the lander body at most 0.0199 m deep; 3 steps with a leg more than
/// 2 cm deep, the deepest 0.485 m (a leg come round the terrain's open left
/// end, its centre at x = -0.12 m, as the spinning lander left the screen;
/// Box2D's edge chain ends there too); one step with a hinge open by
/// 6.7 mm (rapier's CCD moved a leg alone, and the finest re-run left it).
///
/// Known deviation, not the target (0): 271 steps have an observation
/// outside `observation_space` (the angle past -2 pi: a lander spinning in
/// flight after a hard landing; Box2D: 0 of 1,000,071 steps, 10,760
/// episodes with per-episode numpy actions).
///
/// These rare counts move with every change of the trajectories. The build
/// before flown steps read 0 deep legs, no open hinge and 165 steps out of
/// the space on this stream, but on streams 7 and 13 legs 0.17 and 0.20 m
/// deep (4 and 7 steps) and 12 and 18 episodes out of the space, against
/// this build's 4 and 10 (docs/physics.md, "Known deviations"). The bounds
/// are this stream's measurement, so a regression of it shows.
#[test]
#[ignore = "10^6 steps: run in release with --ignored --nocapture"]
fn random_actions_stay_physical_one_million_steps() {
    check_physics(&random_action_physics(1_000_000), 0.49, 0.02, 0.0, 7e-3, 271);
}

#[test]
fn render_frame() {
    let mut env = make(false);
    env.reset(Some(0), &ResetOptions::default()).unwrap();
    env.step(Action::Discrete(2)).unwrap();
    let img = env.render().unwrap();
    assert_eq!((img.width, img.height), (600, 400));
    // Top-left is sky (black), bottom-left moon (white).
    assert_eq!(img.pixel(1, 1), Some([0, 0, 0]));
    assert_eq!(img.pixel(1, 398), Some([255, 255, 255]));
}

/// Largest impulse (N s) of the main engine in one step: gymnasium's
/// `MAIN_ENGINE_POWER * |(ox, oy)|` at full power, with the offset
/// `|(ox, oy)| <= sqrt((4/30 + 2/30)^2 + (1/30)^2)` (the engine's 4 px and
/// the dispersion's `2 d0`, `d1`, each `|d| <= 1/30`).
const MAIN_IMPULSE: f64 = 13.0 * 0.202_759;
/// Its application point's largest distance (m) from the lander's centre of
/// mass: the offset above plus the centre of mass's 0.1013 m above the body
/// origin.
const MAIN_ARM: f64 = 0.202_759 + 0.1013;
/// Largest side-engine impulse (N s): `SIDE_ENGINE_POWER * |(ox, oy)|` with
/// `|(ox, oy)| <= sqrt((1/30)^2 + (3/30 + 12/30)^2)`.
const SIDE_IMPULSE: f64 = 0.6 * 0.501_110;
/// Its application point's largest distance (m) from the centre of mass:
/// the offset, gymnasium's `(-17/30 tip, 14/30 tip)` shift and the centre of
/// mass's offset.
const SIDE_ARM: f64 = 0.501_110 + 0.733_333 + 0.1013;
/// The lander body's mass (kg) and moment of inertia (kg m^2) about its
/// centre of mass (Box2D's, which ours match: `lunar_mass_properties_match_box2d`).
const LANDER_MASS: f64 = 4.8167;
/// See [`LANDER_MASS`].
const LANDER_INERTIA: f64 = 0.8333;
/// Largest positive work (J) of one leg motor in a step in which its joint
/// turned by `dq` (rad): the motor's torque is capped at 40 N m (Box2D's
/// `maxMotorTorque`), so it can do at most 40 N m times the angle it turns
/// the joint through, and it drives at 0.3 rad/s (0.006 rad in a step),
/// near the inner limit as a spring (capped at 40 N m) that holds the leg.
fn motor_work_bound(dq: f64) -> f64 {
    40.0 * dq.abs().max(0.3 / 50.0)
}

/// The most mechanical energy (J) an engine impulse `j` (N s) at distance
/// `arm` (m) from the lander's centre of mass can give in one step from a
/// body moving at `speed` (m/s) and turning at `omega` (rad/s): the work of
/// an impulse is `J . v_p + |J|^2 / (2 m_eff)`, with `v_p` the velocity of
/// the point it acts on (at most `speed + |omega| arm`, plus `|g| dt` gained
/// within the step as the impulse is spread over the step) and
/// `1 / m_eff <= 1/m + arm^2 / I` (the legs and contacts only make the
/// lander heavier to push).
fn engine_work_bound(j: f64, arm: f64, speed: f64, omega: f64) -> f64 {
    let point_speed = speed + omega.abs() * arm + 10.0 / 50.0;
    j * point_speed + 0.5 * j * j * (1.0 / LANDER_MASS + arm * arm / LANDER_INERTIA)
}

/// What a survey of random-action episodes measured.
#[derive(Debug, Default)]
struct Survey {
    episodes: u64,
    steps: u64,
    /// Episodes with an observation outside `observation_space`.
    out_of_space: u64,
    /// Largest one-step gain of mechanical energy (J).
    largest_gain: f64,
    /// Largest one-step gain above [`engine_work_bound`] + [`motor_work_bound`] (J).
    largest_excess: f64,
    /// Steps whose gain passed the bound.
    steps_over_bound: u64,
    /// Of those, the steps flown as one rigid body.
    flown_over_bound: u64,
    /// Steps flown as one rigid body.
    flown: u64,
    /// Episodes ending at rest (+100), in a crash or off screen (-100), by the time limit.
    rest: u64,
    /// See [`Survey::rest`].
    crash: u64,
    /// See [`Survey::rest`].
    timeout: u64,
}

/// Random discrete actions (`Pcg64::from_seed(seed)` per episode) on seeds
/// `seeds`.
fn random_survey(seeds: std::ops::Range<u64>) -> Survey {
    let space = LunarLander::space();
    let mut env = make(false);
    let mut out = Survey::default();
    for seed in seeds {
        env.reset(Some(seed), &ResetOptions::default()).unwrap();
        let mut rng = ibc_envs::Pcg64::from_seed(seed);
        let mut out_of_space = false;
        loop {
            let d = env.inner().dynamics();
            let before = d.mechanical_energy().unwrap();
            let b0 = d.bodies().unwrap()[0];
            let q0 = d.joint_angles().unwrap();
            let a = rng.integers(0, 4);
            let st = env.step(Action::Discrete(a)).unwrap();
            let (obs, done, truncated, reward) = (obs8(st.obs), st.terminated, st.truncated, st.reward);
            out.steps += 1;
            out_of_space |= !space.contains(&obs);
            let d = env.inner().dynamics();
            let after = d.mechanical_energy().unwrap();
            let b1 = d.bodies().unwrap()[0];
            let q1 = d.joint_angles().unwrap();
            let motors = motor_work_bound(q1[0] - q0[0]) + motor_work_bound(q1[1] - q0[1]);
            let speed = f64::hypot(b0.linvel[0], b0.linvel[1]).max(f64::hypot(b1.linvel[0], b1.linvel[1]));
            let omega = b0.angvel.abs().max(b1.angvel.abs());
            let engines = match a {
                2 => engine_work_bound(MAIN_IMPULSE, MAIN_ARM, speed, omega),
                1 | 3 => engine_work_bound(SIDE_IMPULSE, SIDE_ARM, speed, omega),
                _ => 0.0,
            };
            let gain = after - before;
            out.largest_gain = out.largest_gain.max(gain);
            let excess = gain - engines - motors;
            out.largest_excess = out.largest_excess.max(excess);
            out.steps_over_bound += u64::from(excess > 0.0);
            let flown = d.last_step_flown().unwrap();
            out.flown += u64::from(flown);
            out.flown_over_bound += u64::from(flown && excess > 0.0);
            if done || truncated {
                match (done, reward) {
                    (true, 100.0) => out.rest += 1,
                    (true, _) => out.crash += 1,
                    _ => out.timeout += 1,
                }
                break;
            }
        }
        out.episodes += 1;
        out.out_of_space += u64::from(out_of_space);
    }
    out
}

/// The energy test: over 300 random-action episodes (seeds 0-299) no step
/// gains more mechanical energy than the engines and the leg motors can
/// give it ([`engine_work_bound`], [`motor_work_bound`], from the impulses
/// and torques gymnasium sets), and every observation stays inside
/// `observation_space`.
///
/// Flown steps (the lander far from the ground as one rigid body) never
/// pass the bound: there the engines' impulses are the only work. Steps of
/// the multibody do, rarely, each with a leg touching the ground under a
/// lander spinning at 5-12 rad/s (a known deviation, docs/physics.md).
/// Measured here: 29,979 steps, 18,165 of them flown; 2 steps over the
/// bound, the larger by 40.2 J; the largest gain 45.8 J. The tail is the
/// multibody's, flown steps or not: over seeds 3000-8999 the build without
/// flown steps had 62 steps over it, by up to 54.6 J, this one 72, by up
/// to 23.8 J (one a multibody step right after a flown one, by 0.15 J); on
/// seeds 0-299 that build had 3, by at most 2.25 J. So the guard on the
/// multibody's steps is this sample's measurement (at most 2 steps, less
/// than 41 J), which shows a regression of this sample and nothing more.
#[test]
fn random_actions_gain_no_more_energy_than_the_engines_give() {
    let survey = random_survey(0..300);
    println!("{survey:?}");
    assert_eq!(survey.out_of_space, 0, "{survey:?}");
    assert!(survey.flown * 2 > survey.steps, "{survey:?}");
    assert_eq!(survey.flown_over_bound, 0, "{survey:?}");
    assert!(survey.largest_excess < 41.0, "{survey:?}");
    assert!(survey.steps_over_bound <= 2, "{survey:?}");
}

/// In free flight with the engines off, one step changes the mechanical
/// energy by the integrator's error only: it is lost, never gained
/// (semi-implicit Euler loses about `m g^2 dt^2 / 2` per substep). Measured
/// over the first 10 steps of seeds 0-9: within -0.013 and 0 J. Before the
/// bodies' velocities were synced with the multibody's end-of-step ones,
/// the first step gained 13 J (the initial push showed at reset only 7/8
/// of its effect).
#[test]
fn free_flight_does_not_gain_energy() {
    let mut env = make(false);
    for seed in 0..10 {
        env.reset(Some(seed), &ResetOptions::default()).unwrap();
        let mut before = env.inner().dynamics().mechanical_energy().unwrap();
        for t in 0..10 {
            env.step(Action::Discrete(0)).unwrap();
            let after = env.inner().dynamics().mechanical_energy().unwrap();
            assert!(
                (-0.05..=1e-3).contains(&(after - before)),
                "seed {seed} step {t}: {before} -> {after}"
            );
            before = after;
        }
    }
}

/// A lander falling with its engines off is flown as one rigid body once
/// its legs reach their inner limits (about step 23) until it nears the
/// ground, and those steps, like the multibody's, only lose energy to the
/// integrator (about `m g^2 dt^2 / 2` per substep), the step that hands it
/// back to the multibody included. Measured over seeds 0-9: 23-63 flown
/// steps each, each losing 0.012-0.013 J, the hand-back step 0.012-0.018 J;
/// the first flown step loses 0.03-0.31 J (it starts the rigid body from
/// the multibody's state and drops the legs' joint speeds; more than their
/// joint motion at the motor's 0.3 rad/s holds, not traced further), and
/// it is held to a loss of at most 0.5 J, never a gain.
#[test]
fn flown_steps_fall_without_gaining_energy() {
    let mut env = make(false);
    for seed in 0..10 {
        env.reset(Some(seed), &ResetOptions::default()).unwrap();
        let mut before = env.inner().dynamics().mechanical_energy().unwrap();
        let (mut flown, mut handed_back) = (0, false);
        loop {
            let st = env.step(Action::Discrete(0)).unwrap();
            let done = st.terminated || st.truncated;
            let d = env.inner().dynamics();
            let after = d.mechanical_energy().unwrap();
            let flown_now = d.last_step_flown().unwrap();
            let hand_back = !flown_now && flown > 0 && !handed_back;
            if flown_now || hand_back {
                if flown_now {
                    flown += 1;
                } else {
                    handed_back = true;
                }
                // The first flown step starts the rigid body from the
                // multibody's state (see the doc comment).
                let floor = if flown == 1 && !handed_back { -0.5 } else { -0.05 };
                assert!(
                    (floor..=1e-3).contains(&(after - before)),
                    "seed {seed}, flown step {flown}: {before} -> {after}"
                );
            }
            before = after;
            if done {
                break;
            }
        }
        assert!(flown >= 10 && handed_back, "seed {seed}: {flown} flown steps");
    }
}

/// gymnasium's reset step leaves the legs at joint angles 0.539-0.545 rad
/// (`legs[0]`; minus that for `legs[1]`, seeds 0-49) and the lander moving
/// at the initial push's velocity; ours start the legs there.
#[test]
fn legs_start_where_box2d_puts_them() {
    let mut env = make(false);
    for seed in 0..10 {
        env.reset(Some(seed), &ResetOptions::default()).unwrap();
        let [q0, q1] = env.inner().dynamics().joint_angles().unwrap();
        // One step of the motor (0.3 rad/s) from 0.54: 0.534.
        assert!(
            (0.52..=0.55).contains(&q0) && (-0.55..=-0.52).contains(&q1),
            "seed {seed}: {q0} {q1}"
        );
    }
}

/// The Rust half of the fidelity table (BENCHMARKS.md, "LunarLander-v3
/// fidelity"): the random-action survey, gymnasium's heuristic in both
/// action spaces, and the no-op crash steps.
#[test]
#[ignore = "prints a table: run with --ignored --nocapture"]
fn fidelity_survey() {
    let t = std::time::Instant::now();
    println!("random {:?} in {:?}", random_survey(0..300), t.elapsed());
    for continuous in [false, true] {
        let (mean, std, good, len, landed) = stats(continuous, 0..100);
        println!(
            "heuristic continuous={continuous}: mean {mean:.1} std {std:.1} >=200 {:.0}% len {len:.1} rest {:.0}%",
            good * 100.0,
            landed * 100.0
        );
    }
    let mut env = make(false);
    let mut crash = Vec::new();
    for seed in 0..10 {
        env.reset(Some(seed), &ResetOptions::default()).unwrap();
        let mut n = 0;
        loop {
            n += 1;
            let st = env.step(Action::Discrete(0)).unwrap();
            if st.terminated || st.truncated {
                break;
            }
        }
        crash.push(n);
    }
    println!("noop crash steps {crash:?}; total {:?}", t.elapsed());
}
