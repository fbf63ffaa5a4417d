//! The vector env against single envs, across modes and thread counts.

use ibc_envs::vector::{AutoresetMode, BatchAction, RngMode, VectorConfig, VectorEnv};
use ibc_envs::{
    Acrobot, Action, CartPole, Dynamics, Env, EnvError, Pcg64, ResetOptions, Spurious, SpuriousConfig,
    SpuriousInjection, TaskEnv, TimeLimit,
};

fn actions(n: usize, k: i64, seed: u64) -> Vec<i64> {
    let mut rng = Pcg64::from_seed(seed);
    (0..n).map(|_| rng.integers(0, k)).collect()
}

/// Copy `i` of a PerEnv NextStep vector env follows a single env seeded
/// `seed + i` with gymnasium's autoreset (reset on the step after the end).
fn per_env_matches_single<D: Dynamics + 'static>(d: D, k: i64, inj: Option<u32>) {
    let n = 5;
    let limit = 60;
    let cfg = SpuriousConfig::default();
    let injection = inj.map(|e| SpuriousInjection::new(d.id(), d.observation_space().dim(), e, &cfg).unwrap());
    let config = VectorConfig {
        num_envs: n,
        max_episode_steps: limit,
        ..VectorConfig::default()
    };
    let mut venv = VectorEnv::new(d.clone(), config, injection).unwrap();
    let mut singles: Vec<Box<dyn Env>> = (0..n)
        .map(|_| {
            let e: Box<dyn Env> = Box::new(TimeLimit::new(TaskEnv::new(d.clone()), limit));
            match inj {
                Some(idx) => Box::new(Spurious::new(e, idx, &cfg).unwrap()) as Box<dyn Env>,
                None => e,
            }
        })
        .collect();
    let obs = venv.reset(Some(10), &ResetOptions::default()).unwrap().to_vec();
    let dim = venv.single_observation_space().dim();
    for (i, s) in singles.iter_mut().enumerate() {
        let (o, _) = s.reset(Some(10 + i as u64), &ResetOptions::default()).unwrap();
        assert_eq!(o, &obs[i * dim..(i + 1) * dim]);
    }
    let mut done = vec![false; n];
    let acts = actions(400 * n, k, 3);
    for t in 0..400 {
        let a = &acts[t * n..(t + 1) * n];
        venv.step(BatchAction::Discrete(a)).unwrap();
        for i in 0..n {
            let row = &venv.obs()[i * dim..(i + 1) * dim];
            if done[i] {
                let (o, _) = singles[i].reset(None, &ResetOptions::default()).unwrap();
                assert_eq!(o, row, "reset obs, env {i} step {t}");
                assert_eq!(venv.rewards()[i], 0.0);
                assert!(!venv.terminations()[i] && !venv.truncations()[i]);
                done[i] = false;
            } else {
                let s = singles[i].step(Action::Discrete(a[i])).unwrap();
                assert_eq!(s.obs, row, "env {i} step {t}");
                assert_eq!(s.reward, venv.rewards()[i]);
                assert_eq!(s.terminated, venv.terminations()[i]);
                assert_eq!(s.truncated, venv.truncations()[i]);
                done[i] = s.terminated || s.truncated;
            }
        }
    }
}

#[test]
fn acrobot_per_env_equals_single_envs() {
    per_env_matches_single(Acrobot::default(), 3, None);
}

#[test]
fn cartpole_per_env_equals_single_envs() {
    per_env_matches_single(CartPole::default(), 2, None);
}

#[test]
fn spurious_per_env_equals_single_envs() {
    per_env_matches_single(CartPole::default(), 2, Some(1));
    per_env_matches_single(Acrobot::default(), 3, Some(3));
}

fn trajectory(config: VectorConfig, inj: Option<SpuriousInjection>) -> Vec<f32> {
    let n = config.num_envs;
    let mut venv = VectorEnv::new(CartPole::default(), config, inj).unwrap();
    let mut out = venv.reset(Some(7), &ResetOptions::default()).unwrap().to_vec();
    let acts = actions(150 * n, 2, 11);
    for t in 0..150 {
        venv.step(BatchAction::Discrete(&acts[t * n..(t + 1) * n])).unwrap();
        out.extend_from_slice(venv.obs());
        out.extend(venv.rewards().iter().map(|&r| r as f32));
        out.extend(venv.final_obs());
    }
    out
}

#[test]
fn results_do_not_depend_on_thread_count() {
    for rng_mode in [RngMode::Shared, RngMode::PerEnv] {
        for autoreset_mode in [AutoresetMode::NextStep, AutoresetMode::SameStep] {
            let inj = SpuriousInjection::new("CartPole-v1", 4, 3, &SpuriousConfig::default()).unwrap();
            // 2500 CartPole copies: enough work per call for the threaded
            // path (see PAR_MIN_WORK_NS), with chunks ending mid-batch.
            let base = VectorConfig {
                num_envs: 2500,
                rng_mode,
                autoreset_mode,
                max_episode_steps: 50,
                num_threads: 1,
            };
            let one = trajectory(base, Some(inj.clone()));
            for threads in [0, 2, 3] {
                let other = trajectory(
                    VectorConfig {
                        num_threads: threads,
                        ..base
                    },
                    Some(inj.clone()),
                );
                assert_eq!(one, other, "{rng_mode:?} {autoreset_mode:?} threads {threads}");
            }
            // And run after run.
            assert_eq!(one, trajectory(base, Some(inj)));
        }
    }
}

#[test]
fn shared_mode_draws_start_states_dimension_major() {
    // gymnasium's CartPoleVectorEnv: uniform(low, high, size=(4, n)).
    let n = 3;
    let config = VectorConfig {
        num_envs: n,
        rng_mode: RngMode::Shared,
        ..VectorConfig::default()
    };
    let mut venv = VectorEnv::new(CartPole::default(), config, None).unwrap();
    let obs = venv.reset(Some(42), &ResetOptions::default()).unwrap().to_vec();
    let mut rng = Pcg64::from_seed(42);
    let draws: Vec<f64> = (0..4 * n).map(|_| rng.uniform(-0.05, 0.05)).collect();
    for i in 0..n {
        for d in 0..4 {
            assert_eq!(obs[i * 4 + d], draws[d * n + i] as f32);
        }
    }
}

#[test]
fn same_step_reports_final_obs_and_resets() {
    let config = VectorConfig {
        num_envs: 4,
        autoreset_mode: AutoresetMode::SameStep,
        max_episode_steps: 10,
        ..VectorConfig::default()
    };
    let mut venv = VectorEnv::new(Acrobot::default(), config, None).unwrap();
    venv.reset(Some(0), &ResetOptions::default()).unwrap();
    for t in 1..=10 {
        venv.step(BatchAction::Discrete(&[0, 1, 2, 1])).unwrap();
        let ended = t == 10;
        assert!(venv.truncations().iter().all(|&x| x == ended));
        assert!(venv.final_mask().iter().all(|&x| x == ended));
    }
    // The final rows are the 10th-step observations of single envs, and
    // the returned rows their next resets.
    for (i, a) in [0i64, 1, 2, 1].into_iter().enumerate() {
        let mut single = TaskEnv::new(Acrobot::default());
        single.reset(Some(i as u64), &ResetOptions::default()).unwrap();
        for _ in 0..10 {
            single.step(Action::Discrete(a)).unwrap();
        }
        assert_eq!(single.obs(), &venv.final_obs()[i * 6..(i + 1) * 6]);
        let (o, _) = single.reset(None, &ResetOptions::default()).unwrap();
        assert_eq!(o, &venv.obs()[i * 6..(i + 1) * 6]);
    }
}

#[test]
fn bad_batches_are_rejected_and_leave_state() {
    let config = VectorConfig {
        num_envs: 3,
        ..VectorConfig::default()
    };
    let mut venv = VectorEnv::new(CartPole::default(), config, None).unwrap();
    assert_eq!(
        venv.step(BatchAction::Discrete(&[0, 1, 0])).unwrap_err(),
        EnvError::ResetNeeded
    );
    venv.reset(Some(1), &ResetOptions::default()).unwrap();
    let before = venv.obs().to_vec();
    assert!(matches!(
        venv.step(BatchAction::Discrete(&[0, 1])),
        Err(EnvError::BatchShape { expected: 3, got: 2 })
    ));
    assert!(matches!(
        venv.step(BatchAction::Discrete(&[0, 1, 2])),
        Err(EnvError::InvalidAction { .. })
    ));
    assert!(matches!(
        venv.step(BatchAction::Continuous(&[0.0; 3])),
        Err(EnvError::InvalidAction { .. })
    ));
    assert_eq!(venv.obs(), &before[..]);
    venv.step(BatchAction::Discrete(&[0, 1, 0])).unwrap();
    venv.close();
    assert_eq!(
        venv.step(BatchAction::Discrete(&[0, 1, 0])).unwrap_err(),
        EnvError::Closed
    );
    assert!(
        VectorEnv::new(
            CartPole::default(),
            VectorConfig {
                num_envs: 0,
                ..VectorConfig::default()
            },
            None
        )
        .is_err()
    );
    let acro_shared = VectorConfig {
        rng_mode: RngMode::Shared,
        ..VectorConfig::default()
    };
    assert!(VectorEnv::new(Acrobot::default(), acro_shared, None).is_err());
    // More copies than memory: an error, not an allocation abort.
    for num_envs in [1usize << 40, usize::MAX] {
        let huge = VectorConfig {
            num_envs,
            ..VectorConfig::default()
        };
        let err = VectorEnv::new(CartPole::default(), huge, None).err().expect("refused");
        assert!(
            matches!(&err, EnvError::InvalidConfig(m) if m.contains("memory")),
            "{err}"
        );
    }
}

#[test]
fn snapshot_restores_the_batch() {
    let config = VectorConfig {
        num_envs: 4,
        rng_mode: RngMode::Shared,
        max_episode_steps: 25,
        ..VectorConfig::default()
    };
    let inj = SpuriousInjection::new("CartPole-v1", 4, 1, &SpuriousConfig::default()).unwrap();
    let mut a = VectorEnv::new(CartPole::default(), config, Some(inj.clone())).unwrap();
    a.reset(Some(5), &ResetOptions::default()).unwrap();
    let acts = actions(4 * 200, 2, 9);
    for t in 0..60 {
        a.step(BatchAction::Discrete(&acts[t * 4..(t + 1) * 4])).unwrap();
    }
    let snap = serde_json::to_string(&a.snapshot()).unwrap();
    let mut b = VectorEnv::new(CartPole::default(), config, Some(inj)).unwrap();
    b.restore(&serde_json::from_str(&snap).unwrap()).unwrap();
    for t in 60..200 {
        let x = a
            .step(BatchAction::Discrete(&acts[t * 4..(t + 1) * 4]))
            .unwrap()
            .to_vec();
        let y = b
            .step(BatchAction::Discrete(&acts[t * 4..(t + 1) * 4]))
            .unwrap()
            .to_vec();
        assert_eq!(x, y, "step {t}");
        assert_eq!(a.rewards(), b.rewards());
    }
    let mut c = VectorEnv::new(CartPole::default(), VectorConfig { num_envs: 3, ..config }, None).unwrap();
    assert!(matches!(c.restore(&a.snapshot()), Err(EnvError::InvalidConfig(_))));
}
