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
/// discrete 231.6 ± 110.1, 89% >= 200, length 242.2, 91% end at rest;
/// continuous 279.9 ± 16.5, 100%, length 198.5. Thresholds: the issue's
/// acceptance bar (Box2D: 252.8 ± 78.5, 91%, 253; continuous 280 ± 48).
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
}

/// Random actions over many seeds. Panics on a non-finite observation or
/// reward.
fn random_action_physics(total_steps: u64) -> PhysicsStats {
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
/// Measured here: at most 0.14 rad over 20,000 steps.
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
fn check_physics(stats: &PhysicsStats, max_leg_depth: f64, max_body_depth: f64, max_centre_below: f64, max_gap: f64) {
    println!("{stats:?}");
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
/// below the terrain line): no leg deeper than 0.013 m, the lander body at
/// most 0.016 m, every body centre at least 0.083 m above the terrain line,
/// hinges open by at most 2e-6 m. Bounds: no vertex deeper than the 2 cm at
/// which a step is re-run in finer rapier steps, every centre above, every
/// hinge closed.
#[test]
fn random_actions_stay_physical() {
    check_physics(&random_action_physics(20_000), 0.02, 0.02, 0.0, 1e-4);
}

/// The 10^6 random steps. Measured (release, vertex depths below the
/// terrain line): no NaN, joints at most 0.11 rad past a limit, hinges open
/// by at most 2e-6 m, 11 steps with a leg deeper than 2 cm (the re-runs in
/// finer rapier steps fix all others: six are 2.0-4.8 cm deep, five are
/// one leg that came round the terrain's open left end), the deepest leg
/// vertex once 0.523 m below the terrain line (that leg), the lander body
/// at most 0.020 m, and a leg's centre once 0.270 m below the line. Box2D
/// never lets a vertex below the surface (BENCHMARKS.md, "Physics
/// stability"); the bounds are the measured extremes rounded up, so a
/// regression shows.
#[test]
#[ignore = "10^6 steps: run in release with --ignored --nocapture"]
fn random_actions_stay_physical_one_million_steps() {
    check_physics(&random_action_physics(1_000_000), 0.55, 0.03, 0.3, 1e-4);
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
