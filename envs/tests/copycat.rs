//! The copycat injection (de Haan et al. 2019): observation dims holding the
//! previous action, in single envs, the vector env, snapshots and configs.

use ibc_envs::vector::{AutoresetMode, BatchAction, RngMode, VectorConfig, VectorEnv};
use ibc_envs::{
    Action, CartPole, CopycatConfig, Dynamics, Env, EnvError, EnvSpec, LunarLander, LunarLanderConfig, Pcg64,
    ResetOptions, Space, Spurious, SpuriousConfig, SpuriousInjection, Task, TaskEnv, TimeLimit, make,
};

fn copycat(envs: Option<Vec<u32>>, fill: f64) -> SpuriousConfig {
    SpuriousConfig {
        copycat: Some(CopycatConfig { envs, fill }),
        ..SpuriousConfig::default()
    }
}

fn opts() -> ResetOptions {
    ResetOptions::default()
}

fn discrete_actions(n: usize, k: i64, seed: u64) -> Vec<i64> {
    let mut rng = Pcg64::from_seed(seed);
    (0..n).map(|_| rng.integers(0, k)).collect()
}

/// Continuous actions in [-3, 3]: most of them outside LunarLander's [-1, 1].
fn wide_actions(n: usize, seed: u64) -> Vec<f32> {
    let mut rng = Pcg64::from_seed(seed);
    (0..n).map(|_| rng.uniform(-3.0, 3.0) as f32).collect()
}

fn lander() -> LunarLander {
    LunarLander::new(LunarLanderConfig {
        continuous: true,
        ..LunarLanderConfig::default()
    })
    .unwrap()
}

#[test]
fn cartpole_copies_the_previous_action_step_by_step() {
    let cfg = copycat(None, 0.0);
    let mut env = Spurious::new(TaskEnv::new(CartPole::default()), 1, &cfg).unwrap();
    // Same injection without copycat, and the plain task.
    let mut spur = Spurious::new(TaskEnv::new(CartPole::default()), 1, &SpuriousConfig::default()).unwrap();
    let mut plain = TaskEnv::new(CartPole::default());
    assert_eq!(env.observation_space().dim(), 9);
    assert_eq!(env.injection().copycat_range(), 7..8);
    assert_eq!(
        env.true_cause_mask(),
        [true, true, true, true, false, false, false, false, false]
    );
    let x = env.reset(Some(3), &opts()).unwrap().0.to_vec();
    let y = spur.reset(Some(3), &opts()).unwrap().0.to_vec();
    let s = plain.reset(Some(3), &opts()).unwrap().0.to_vec();
    assert_eq!(&x[..4], &s[..]);
    assert_eq!(&x[..7], &y[..7]);
    assert_eq!(x[7], 0.0, "no previous action after reset");
    assert_eq!(x[8], 1.0);
    assert_eq!(env.prev_action(), &[0.0]);
    let acts = [1i64, 1, 0, 1, 0, 0, 0, 1, 1, 1, 0];
    for &a in &acts {
        let x = env.step(Action::Discrete(a)).unwrap().obs.to_vec();
        let y = spur.step(Action::Discrete(a)).unwrap().obs.to_vec();
        let s = plain.step(Action::Discrete(a)).unwrap().obs.to_vec();
        // The true dims bit-identical to the plain task, the spurious dims
        // (and their noise) to the injection without copycat.
        assert_eq!(&x[..4], &s[..]);
        assert_eq!(&x[..7], &y[..7]);
        assert_eq!(x[7], a as f32);
        assert_eq!(x[8], y[7]);
        assert!(env.observation_space().contains(&x));
    }
    // Reset clears it.
    let x = env.reset(None, &opts()).unwrap().0.to_vec();
    assert_eq!(x[7], 0.0);
}

#[test]
fn lunar_lander_continuous_copies_the_clipped_action() {
    let spec = {
        let mut s = EnvSpec::new(Task::LunarLanderContinuous).with_env_index(3);
        s.spurious = copycat(None, 0.25);
        s
    };
    let mut env = make(&spec).unwrap();
    let mut plain = make(&EnvSpec::new(Task::LunarLanderContinuous)).unwrap();
    // 8 true dims, 3 spurious, 2 action dims, the indicator.
    assert_eq!(env.observation_space().dim(), 14);
    assert_eq!(&env.observation_space().low[11..13], &[-1.0, -1.0]);
    assert_eq!(&env.observation_space().high[11..13], &[1.0, 1.0]);
    let x = env.reset(Some(11), &opts()).unwrap().0.to_vec();
    let s = plain.reset(Some(11), &opts()).unwrap().0.to_vec();
    assert_eq!(&x[..8], &s[..]);
    assert_eq!(&x[11..13], &[0.25, 0.25]);
    assert_eq!(x[13], 3.0);
    let acts = wide_actions(2 * 40, 5);
    let mut clipped = 0;
    for a in acts.chunks(2) {
        let st = env.step(Action::Continuous(a)).unwrap();
        let (x, done) = (st.obs.to_vec(), st.terminated || st.truncated);
        let s = plain.step(Action::Continuous(a)).unwrap().obs.to_vec();
        assert_eq!(&x[..8], &s[..]);
        for j in 0..2 {
            assert_eq!(x[11 + j], a[j].clamp(-1.0, 1.0));
            clipped += usize::from(a[j].abs() > 1.0);
        }
        assert!(env.observation_space().contains(&x), "{x:?}");
        if done {
            break;
        }
    }
    assert!(clipped > 10, "the test needs out-of-range actions");
}

#[test]
fn listed_envs_copy_the_others_read_fill() {
    let cfg = copycat(Some(vec![0, 4]), -1.0);
    for (e, copies) in [(0u32, true), (1, false), (2, false), (4, true)] {
        let mut env = Spurious::new(TimeLimit::new(TaskEnv::new(CartPole::default()), 500), e, &cfg).unwrap();
        assert_eq!(env.injection().copycat.as_ref().unwrap().copies, copies);
        // Bounds: Discrete(2) widened to the fill.
        assert_eq!(env.observation_space().low[7], -1.0);
        assert_eq!(env.observation_space().high[7], 1.0);
        assert_eq!(env.reset(Some(0), &opts()).unwrap().0[7], -1.0);
        for &a in &[1i64, 0, 1, 1] {
            let x = env.step(Action::Discrete(a)).unwrap().obs[7];
            assert_eq!(x, if copies { a as f32 } else { -1.0 }, "env {e}");
        }
    }
}

#[test]
fn no_spurious_dims_with_copycat_is_s_then_action_then_indicator() {
    let cfg = SpuriousConfig {
        num_spurious: 0,
        ..copycat(None, 0.0)
    };
    let mut env = Spurious::new(TaskEnv::new(CartPole::default()), 1, &cfg).unwrap();
    assert!(env.injection().is_training);
    assert_eq!(env.observation_space().dim(), 6);
    let mut plain = TaskEnv::new(CartPole::default());
    let x = env.reset(Some(8), &opts()).unwrap().0.to_vec();
    assert_eq!(&x[..4], plain.reset(Some(8), &opts()).unwrap().0);
    assert_eq!(&x[4..], &[0.0, 1.0]);
    let x = env.step(Action::Discrete(1)).unwrap().obs.to_vec();
    assert_eq!(&x[..4], plain.step(Action::Discrete(1)).unwrap().obs);
    assert_eq!(&x[4..], &[1.0, 1.0]);
    // An unseen environment has no matrix to draw.
    let unseen = Spurious::new(TaskEnv::new(CartPole::default()), 7, &cfg).unwrap();
    assert!(unseen.injection().mixing.is_empty());
    assert_eq!(unseen.observation_space().dim(), 6);
}

#[test]
fn snapshot_round_trip_mid_episode() {
    let cfg = copycat(None, 0.5);
    let build = || Spurious::new(TimeLimit::new(TaskEnv::new(lander()), 1000), 0, &cfg).unwrap();
    let mut a = build();
    a.reset(Some(2), &opts()).unwrap();
    let acts = wide_actions(2 * 30, 9);
    for act in acts[..20].chunks(2) {
        a.step(Action::Continuous(act)).unwrap();
    }
    let prev = a.prev_action().to_vec();
    assert_eq!(prev, vec![acts[18].clamp(-1.0, 1.0), acts[19].clamp(-1.0, 1.0)]);
    let snap = serde_json::to_string(&a.snapshot()).unwrap();
    let mut b = build();
    b.restore(&serde_json::from_str(&snap).unwrap()).unwrap();
    assert_eq!(b.prev_action(), &prev[..]);
    assert_eq!(b.snapshot(), a.snapshot());
    for act in acts[20..].chunks(2) {
        let x = a.step(Action::Continuous(act)).unwrap().obs.to_vec();
        let y = b.step(Action::Continuous(act)).unwrap().obs.to_vec();
        assert_eq!(x, y);
    }
    // A snapshot with the wrong number of previous-action dims is refused.
    let mut bad: serde_json::Value = serde_json::from_str(&snap).unwrap();
    bad["prev"] = serde_json::json!([0.0]);
    assert!(matches!(b.restore(&bad), Err(EnvError::InvalidConfig(_))));
}

/// A vector env and `n` single envs (copy `i` seeded `seed + i`) stepped
/// with the same actions, PerEnv mode, both autoreset modes.
fn vector_matches_single<D: Dynamics + 'static>(
    d: D,
    cfg: &SpuriousConfig,
    e: u32,
    mode: AutoresetMode,
    steps: usize,
    action: &dyn Fn(usize, usize) -> Vec<f32>,
) {
    let (n, limit) = (4, 30);
    let space = d.action_space();
    let inj = SpuriousInjection::with_action_space(d.id(), d.observation_space().dim(), &space, e, cfg).unwrap();
    let config = VectorConfig {
        num_envs: n,
        max_episode_steps: limit,
        autoreset_mode: mode,
        ..VectorConfig::default()
    };
    let mut venv = VectorEnv::new(d.clone(), config, Some(inj)).unwrap();
    let mut singles: Vec<_> = (0..n)
        .map(|_| Spurious::new(TimeLimit::new(TaskEnv::new(d.clone()), limit), e, cfg).unwrap())
        .collect();
    let dim = venv.single_observation_space().dim();
    assert_eq!(dim, singles[0].observation_space().dim());
    venv.reset(Some(20), &opts()).unwrap();
    for (i, s) in singles.iter_mut().enumerate() {
        assert_eq!(
            s.reset(Some(20 + i as u64), &opts()).unwrap().0,
            &venv.obs()[i * dim..(i + 1) * dim]
        );
    }
    let mut done = vec![false; n];
    let mut ends = 0;
    for t in 0..steps {
        let rows: Vec<Vec<f32>> = (0..n).map(|i| action(t, i)).collect();
        let disc: Vec<i64> = rows.iter().map(|r| r[0] as i64).collect();
        let flat: Vec<f32> = rows.concat();
        let batch = match space {
            Space::Discrete(_) => BatchAction::Discrete(&disc),
            Space::Box(_) => BatchAction::Continuous(&flat),
        };
        venv.step(batch).unwrap();
        for i in 0..n {
            let act = match space {
                Space::Discrete(_) => Action::Discrete(disc[i]),
                Space::Box(_) => Action::Continuous(&rows[i]),
            };
            let row = &venv.obs()[i * dim..(i + 1) * dim];
            if done[i] {
                assert_eq!(
                    singles[i].reset(None, &opts()).unwrap().0,
                    row,
                    "reset, env {i} step {t}"
                );
                done[i] = false;
                continue;
            }
            let st = singles[i].step(act).unwrap();
            let ended = st.terminated || st.truncated;
            assert_eq!(
                (st.reward, st.terminated, st.truncated),
                (venv.rewards()[i], venv.terminations()[i], venv.truncations()[i])
            );
            if ended && mode == AutoresetMode::SameStep {
                assert!(venv.final_mask()[i]);
                assert_eq!(
                    st.obs,
                    &venv.final_obs()[i * dim..(i + 1) * dim],
                    "final, env {i} step {t}"
                );
                assert_eq!(
                    singles[i].reset(None, &opts()).unwrap().0,
                    row,
                    "same-step reset, env {i} step {t}"
                );
            } else {
                assert_eq!(st.obs, row, "env {i} step {t}");
                done[i] = ended;
            }
            ends += usize::from(ended);
        }
    }
    assert!(ends > 0, "the test needs episode ends");
}

#[test]
fn vector_env_equals_single_envs_discrete() {
    let pick = |t: usize, i: usize| vec![((t * 7 + i * 3) % 5 % 2) as f32];
    for mode in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
        vector_matches_single(CartPole::default(), &copycat(None, 0.0), 1, mode, 120, &pick);
        vector_matches_single(CartPole::default(), &copycat(Some(vec![0]), -2.0), 3, mode, 60, &pick);
    }
}

#[test]
fn vector_env_equals_single_envs_continuous() {
    let acts = wide_actions(2 * 4 * 80, 17);
    let pick = |t: usize, i: usize| acts[(t * 4 + i) * 2..(t * 4 + i) * 2 + 2].to_vec();
    for mode in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
        vector_matches_single(lander(), &copycat(None, 0.0), 2, mode, 70, &pick);
    }
}

/// What a batch observes over 120 steps, with and without copycat.
fn batch_trajectory(config: VectorConfig, cfg: &SpuriousConfig) -> (Vec<f32>, usize) {
    let n = config.num_envs;
    let inj =
        SpuriousInjection::with_action_space("CartPole-v1", 4, &CartPole::default().action_space(), 3, cfg).unwrap();
    let dim = inj.obs_dim();
    let mut venv = VectorEnv::new(CartPole::default(), config, Some(inj)).unwrap();
    let mut out = venv.reset(Some(7), &opts()).unwrap().to_vec();
    let acts = discrete_actions(120 * n, 2, 11);
    for t in 0..120 {
        venv.step(BatchAction::Discrete(&acts[t * n..(t + 1) * n])).unwrap();
        out.extend_from_slice(venv.obs());
        out.extend(venv.rewards().iter().map(|&r| r as f32));
        out.extend(venv.final_obs());
    }
    (out, dim)
}

#[test]
fn vector_results_do_not_depend_on_thread_count_and_match_without_copycat() {
    let cfg = copycat(None, -1.0);
    for rng_mode in [RngMode::Shared, RngMode::PerEnv] {
        for autoreset_mode in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
            // Enough CartPole copies for the threaded path.
            let base = VectorConfig {
                num_envs: 2500,
                rng_mode,
                autoreset_mode,
                max_episode_steps: 40,
                num_threads: 1,
            };
            let (one, dim) = batch_trajectory(base, &cfg);
            let (two, _) = batch_trajectory(VectorConfig { num_threads: 2, ..base }, &cfg);
            assert!(one == two, "{rng_mode:?} {autoreset_mode:?}: 1 vs 2 threads differ");
            // Apart from the copy dim, the same as the injection without it
            // (Shared mode included, where no single env compares).
            let (plain, pdim) = batch_trajectory(base, &SpuriousConfig::default());
            assert_eq!(dim, pdim + 1);
            let strip = |v: &[f32]| -> Vec<f32> {
                // Rows of obs and final obs lose column 7; rewards stay.
                let n = base.num_envs;
                let mut out = Vec::new();
                let mut rest = v;
                let take_rows = |rest: &mut &[f32], out: &mut Vec<f32>| {
                    for r in rest[..n * dim].chunks(dim) {
                        out.extend_from_slice(&r[..7]);
                        out.extend_from_slice(&r[8..]);
                    }
                    *rest = &rest[n * dim..];
                };
                take_rows(&mut rest, &mut out);
                while !rest.is_empty() {
                    take_rows(&mut rest, &mut out);
                    out.extend_from_slice(&rest[..n]);
                    rest = &rest[n..];
                    take_rows(&mut rest, &mut out);
                }
                out
            };
            assert!(
                strip(&one) == plain,
                "{rng_mode:?} {autoreset_mode:?}: copycat changed other dims"
            );
        }
    }
}

#[test]
fn shared_mode_copy_dims_follow_actions_and_resets() {
    let config = VectorConfig {
        num_envs: 6,
        rng_mode: RngMode::Shared,
        max_episode_steps: 15,
        ..VectorConfig::default()
    };
    let cfg = copycat(None, -1.0);
    let inj =
        SpuriousInjection::with_action_space("CartPole-v1", 4, &CartPole::default().action_space(), 0, &cfg).unwrap();
    let mut venv = VectorEnv::new(CartPole::default(), config, Some(inj)).unwrap();
    venv.reset(Some(1), &opts()).unwrap();
    let dim = 9;
    assert!(venv.obs().chunks(dim).all(|r| r[7] == -1.0));
    let acts = discrete_actions(6 * 40, 2, 4);
    let mut done = [false; 6];
    let mut resets = 0;
    for t in 0..40 {
        let a = &acts[t * 6..(t + 1) * 6];
        venv.step(BatchAction::Discrete(a)).unwrap();
        for i in 0..6 {
            let want = if done[i] { -1.0 } else { a[i] as f32 };
            resets += usize::from(done[i]);
            assert_eq!(venv.obs()[i * dim + 7], want, "env {i} step {t}");
            done[i] = !done[i] && (venv.terminations()[i] || venv.truncations()[i]);
        }
    }
    assert!(resets > 0);
    // Snapshot mid-episode and continue.
    let snap = serde_json::to_string(&venv.snapshot()).unwrap();
    let inj2 =
        SpuriousInjection::with_action_space("CartPole-v1", 4, &CartPole::default().action_space(), 0, &cfg).unwrap();
    let mut other = VectorEnv::new(CartPole::default(), config, Some(inj2)).unwrap();
    other.restore(&serde_json::from_str(&snap).unwrap()).unwrap();
    assert_eq!(other.snapshot(), venv.snapshot());
    for t in 0..40 {
        let a = &acts[t * 6..(t + 1) * 6];
        let x = venv.step(BatchAction::Discrete(a)).unwrap().to_vec();
        assert_eq!(x, other.step(BatchAction::Discrete(a)).unwrap());
    }
}

#[test]
fn vector_env_refuses_an_injection_for_another_action_space() {
    let cfg = copycat(None, 0.0);
    let inj = SpuriousInjection::with_action_space("CartPole-v1", 8, &lander().action_space(), 0, &cfg).unwrap();
    let err = VectorEnv::new(
        LunarLander::new(LunarLanderConfig::default()).unwrap(),
        VectorConfig::default(),
        Some(inj),
    )
    .err()
    .unwrap();
    assert!(
        matches!(err, EnvError::InvalidConfig(ref m) if m.contains("copies actions")),
        "{err}"
    );
}

fn invalid(cfg: &SpuriousConfig) -> String {
    match Spurious::new(TaskEnv::new(CartPole::default()), 0, cfg) {
        Err(EnvError::InvalidConfig(m)) => m,
        Err(e) => panic!("expected InvalidConfig, got {e}"),
        Ok(_) => panic!("expected InvalidConfig for {cfg:?}"),
    }
}

#[test]
fn invalid_configs_are_clear_errors() {
    let zero = SpuriousConfig {
        num_spurious: 0,
        ..SpuriousConfig::default()
    };
    assert!(invalid(&zero).contains("only with copycat"));
    for fill in [f64::NAN, f64::INFINITY, -f64::INFINITY, 1e39] {
        assert!(invalid(&copycat(None, fill)).contains("fill"), "fill {fill}");
    }
    // Copycat needs the action space.
    let m = match SpuriousInjection::new("CartPole-v1", 4, 0, &copycat(None, 0.0)) {
        Err(EnvError::InvalidConfig(m)) => m,
        other => panic!("{other:?}"),
    };
    assert!(m.contains("with_action_space"));
    // The other rules still hold with copycat.
    let too_many = SpuriousConfig {
        num_spurious: 4,
        ..copycat(None, 0.0)
    };
    assert!(invalid(&too_many).contains("exceeds"));
    // Unknown JSON fields are refused, missing ones default.
    assert!(serde_json::from_str::<SpuriousConfig>(r#"{"copycat": {"fil": 1}}"#).is_err());
    let c: SpuriousConfig = serde_json::from_str(r#"{"copycat": {}}"#).unwrap();
    assert_eq!(c.copycat, Some(CopycatConfig::default()));
    let old: SpuriousConfig = serde_json::from_str(r#"{"noise_std": 0.01}"#).unwrap();
    assert_eq!(old.copycat, None);
    // An injection serialized before copycat existed still reads.
    let inj = SpuriousInjection::new("CartPole-v1", 4, 1, &SpuriousConfig::default()).unwrap();
    let mut js = serde_json::to_value(&inj).unwrap();
    js.as_object_mut().unwrap().remove("copycat");
    assert_eq!(serde_json::from_value::<SpuriousInjection>(js).unwrap(), inj);
}

#[test]
fn spec_builds_the_same_injection_for_make_and_make_vec() {
    let mut spec = EnvSpec::new(Task::Acrobot).with_env_index(0);
    spec.spurious = copycat(Some(vec![0]), 2.0);
    let env = make(&spec).unwrap();
    let venv = ibc_envs::make_vec(&spec, VectorConfig::default()).unwrap();
    assert_eq!(env.observation_space(), venv.single_observation_space());
    // Discrete(3): [0, 2], widened to the fill 2 (no change).
    assert_eq!(
        (env.observation_space().low[9], env.observation_space().high[9]),
        (0.0, 2.0)
    );
    assert_eq!(env.true_cause_mask(), venv.true_cause_mask());
    assert_eq!(spec.injection().unwrap().unwrap().copycat_dim(), 1);
}
