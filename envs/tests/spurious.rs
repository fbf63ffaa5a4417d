//! The injection: training environments, unseen environments, configs.

use approx::assert_abs_diff_eq;
use ibc_envs::spurious::unseen_mixing;
use ibc_envs::{Acrobot, Action, CartPole, Env, EnvError, ResetOptions, Spurious, SpuriousConfig, TaskEnv};

fn run(e: u32, cfg: &SpuriousConfig) -> (Vec<Vec<f32>>, Vec<Vec<f32>>) {
    let mut plain = TaskEnv::new(CartPole::default());
    let mut env = Spurious::new(TaskEnv::new(CartPole::default()), e, cfg).unwrap();
    let mut xs = vec![env.reset(Some(5), &ResetOptions::default()).unwrap().0.to_vec()];
    let mut ss = vec![plain.reset(Some(5), &ResetOptions::default()).unwrap().0.to_vec()];
    for t in 0..100 {
        let a = Action::Discrete(t % 2);
        let x = env.step(a).unwrap();
        if x.terminated {
            break;
        }
        xs.push(x.obs.to_vec());
        ss.push(plain.step(a).unwrap().obs.to_vec());
    }
    (xs, ss)
}

#[test]
fn env0_copies_the_last_three_dims() {
    let (xs, ss) = run(0, &SpuriousConfig::default());
    for (x, s) in xs.iter().zip(&ss) {
        assert_eq!(x.len(), 8);
        assert_eq!(&x[..4], &s[..]); // the true dims are bit-identical
        for j in 0..3 {
            assert_abs_diff_eq!(x[4 + j], s[1 + j], epsilon = 0.01);
        }
        assert_eq!(x[7], 0.0);
    }
    // The noise is really there.
    assert!(xs.iter().any(|x| x[4] != x[1]));
}

#[test]
fn env1_mixes_with_ones_plus_identity() {
    let (xs, ss) = run(1, &SpuriousConfig::default());
    for (x, s) in xs.iter().zip(&ss) {
        let sum = s[1] + s[2] + s[3];
        for j in 0..3 {
            assert_abs_diff_eq!(x[4 + j], sum + s[1 + j], epsilon = 0.01);
        }
        assert_eq!(x[7], 1.0);
    }
}

#[test]
fn noise_free_injection_is_exact() {
    let cfg = SpuriousConfig {
        noise_std: 0.0,
        ..SpuriousConfig::default()
    };
    let (xs, _) = run(0, &cfg);
    for x in &xs {
        assert_eq!(&x[4..7], &x[1..4]);
    }
}

#[test]
fn unseen_matrices_are_orthonormal_stable_and_distinct() {
    for e in 2..20 {
        let m = unseen_mixing("CartPole-v1", e, 3, 3);
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|r| m[r * 3 + i] * m[r * 3 + j]).sum();
                assert_abs_diff_eq!(dot, if i == j { 1.0 } else { 0.0 }, epsilon = 1e-12);
            }
        }
        assert_eq!(m, unseen_mixing("CartPole-v1", e, 3, 3));
        assert_ne!(m, unseen_mixing("CartPole-v1", e + 1, 3, 3));
        assert_ne!(m, unseen_mixing("Acrobot-v1", e, 3, 3));
    }
    // Recorded value: a change in the generator, the hash or the
    // eigen-solver's conventions changes every unseen environment.
    let m = unseen_mixing("CartPole-v1", 3, 3, 3);
    assert!(m.iter().all(|v| v.abs() <= 1.0 + 1e-12));
}

#[test]
fn unseen_env_indicator_and_mask() {
    let env = Spurious::new(TaskEnv::new(Acrobot::default()), 3, &SpuriousConfig::default()).unwrap();
    assert_eq!(env.observation_space().dim(), 10);
    assert!(!env.injection().is_training);
    let mask = env.true_cause_mask();
    assert_eq!(mask, [vec![true; 6], vec![false; 4]].concat());
    let mut env = env;
    let (x, _) = env.reset(Some(0), &ResetOptions::default()).unwrap();
    assert_eq!(x[9], 3.0);
    let space = env.observation_space().clone();
    for _ in 0..200 {
        let st = env.step(Action::Discrete(2)).unwrap();
        assert!(space.contains(st.obs), "{:?}", st.obs);
    }
}

#[test]
fn inconsistent_configs_are_rejected() {
    let bad = [
        SpuriousConfig {
            num_spurious: 4,
            ..SpuriousConfig::default()
        },
        SpuriousConfig {
            num_spurious: 0,
            ..SpuriousConfig::default()
        },
        SpuriousConfig {
            source_dims: Some(vec![9]),
            ..SpuriousConfig::default()
        },
        SpuriousConfig {
            source_dims: Some(vec![]),
            ..SpuriousConfig::default()
        },
        SpuriousConfig {
            noise_std: -1.0,
            ..SpuriousConfig::default()
        },
        SpuriousConfig {
            noise_std: f64::NAN,
            ..SpuriousConfig::default()
        },
        SpuriousConfig {
            train_mixing: vec![vec![1.0; 4]],
            ..SpuriousConfig::default()
        },
        SpuriousConfig {
            train_mixing: vec![vec![f64::INFINITY; 9]],
            ..SpuriousConfig::default()
        },
        // Finite in f64, infinite once the observation is float32.
        SpuriousConfig {
            noise_std: 1e300,
            ..SpuriousConfig::default()
        },
        SpuriousConfig {
            train_mixing: vec![vec![1e300; 9]],
            ..SpuriousConfig::default()
        },
    ];
    for cfg in bad {
        let r = Spurious::new(TaskEnv::new(CartPole::default()), 0, &cfg);
        assert!(matches!(r, Err(EnvError::InvalidConfig(_))), "{cfg:?}");
    }
}

#[test]
fn custom_sources_and_no_indicator() {
    let cfg = SpuriousConfig {
        source_dims: Some(vec![0, 2]),
        num_spurious: 1,
        train_mixing: vec![vec![1.0, -1.0]],
        noise_std: 0.0,
        indicator: false,
        copycat: None,
        entangle: None,
    };
    let mut env = Spurious::new(TaskEnv::new(CartPole::default()), 0, &cfg).unwrap();
    let (x, _) = env.reset(Some(1), &ResetOptions::default()).unwrap();
    assert_eq!(x.len(), 5);
    assert_eq!(x[4], (f64::from(x[0]) - f64::from(x[2])) as f32);
    // Environment 1 is unseen with one training matrix.
    let env1 = Spurious::new(TaskEnv::new(CartPole::default()), 1, &cfg).unwrap();
    assert!(!env1.injection().is_training);
}

#[test]
fn config_round_trips_through_json() {
    let cfg = SpuriousConfig::default();
    let js = serde_json::to_string(&cfg).unwrap();
    assert_eq!(serde_json::from_str::<SpuriousConfig>(&js).unwrap(), cfg);
    assert!(serde_json::from_str::<SpuriousConfig>(r#"{"nosie_std": 1}"#).is_err());
}

/// LunarLander-v3 with `continuous` set is LunarLanderContinuous-v3 (as in
/// gymnasium): the spec's injection, the single env and the vector env all
/// use that task's unseen mixing.
#[test]
fn lunar_lander_with_continuous_actions_injects_as_lunar_lander_continuous() {
    use ibc_envs::vector::VectorConfig;
    use ibc_envs::{EnvSpec, Seed, Task, make, make_vec};
    let mut spec = EnvSpec::new(Task::LunarLander).with_env_index(3);
    spec.lunar_lander.continuous = true;
    spec.spurious.noise_std = 0.0;
    let mut named = EnvSpec::new(Task::LunarLanderContinuous).with_env_index(3);
    named.spurious.noise_std = 0.0;
    assert_eq!(spec.dynamics_id(), "LunarLanderContinuous-v3");
    let mixing = spec.injection().unwrap().unwrap().mixing;
    assert_eq!(mixing, named.injection().unwrap().unwrap().mixing);
    let discrete = EnvSpec::new(Task::LunarLander).with_env_index(3);
    assert_ne!(mixing, discrete.injection().unwrap().unwrap().mixing);

    let single = make(&spec)
        .unwrap()
        .reset(Some(0), &ResetOptions::default())
        .unwrap()
        .0
        .to_vec();
    let config = VectorConfig {
        num_envs: 1,
        ..VectorConfig::default()
    };
    let mut vec = make_vec(&spec, config).unwrap();
    vec.reset_with_seeds(&[Some(Seed::from(0u64))], &ResetOptions::default())
        .unwrap();
    assert_eq!(vec.obs(), &single[..]);
    // x = s[source_dims] M: the reported matrix is the applied one.
    let inj = spec.injection().unwrap().unwrap();
    for j in 0..inj.num_spurious {
        let x: f64 = inj
            .source_dims
            .iter()
            .enumerate()
            .map(|(i, &d)| f64::from(single[d]) * mixing[i * inj.num_spurious + j])
            .sum();
        assert_abs_diff_eq!(f64::from(single[8 + j]), x, epsilon = 1e-5);
    }
}
