//! Property tests: random configurations and actions never panic, never
//! produce NaN, and snapshots restore exactly.

use ibc_envs::registry::{EnvSpec, Task};
use ibc_envs::{Action, Env, ResetOptions, SpuriousConfig, make};
use proptest::prelude::*;

fn spec_strategy() -> impl Strategy<Value = EnvSpec> {
    (
        prop_oneof![Just(Task::CartPole), Just(Task::Acrobot)],
        proptest::option::of(0u32..50),
        1usize..=3,
        0.0f64..0.1,
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(|(task, env_index, k, noise, indicator, sb)| {
            let mut spec = EnvSpec::new(task);
            spec.env_index = env_index;
            spec.cartpole.sutton_barto_reward = sb;
            let d = 3;
            spec.spurious = SpuriousConfig {
                num_spurious: k,
                train_mixing: vec![(0..d * k).map(|i| (i % 3) as f64 - 1.0).collect()],
                noise_std: noise,
                indicator,
                ..SpuriousConfig::default()
            };
            spec
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, .. ProptestConfig::default() })]

    #[test]
    fn random_configs_and_actions_stay_finite(
        spec in spec_strategy(),
        seed in any::<u64>(),
        actions in proptest::collection::vec(-1i64..4, 1..400),
    ) {
        let mut env = make(&spec).unwrap();
        let n = match env.action_space() { ibc_envs::Space::Discrete(d) => d.n, _ => 0 };
        let (obs, _) = env.reset(Some(seed), &ResetOptions::default()).unwrap();
        prop_assert!(obs.iter().all(|v| v.is_finite()));
        for a in actions {
            match env.step(Action::Discrete(a)) {
                Ok(s) => {
                    prop_assert!((0..n).contains(&a));
                    prop_assert!(s.obs.iter().all(|v| v.is_finite()));
                    prop_assert!(s.reward.is_finite());
                    if s.terminated || s.truncated {
                        env.reset(None, &ResetOptions::default()).unwrap();
                    }
                }
                Err(_) => prop_assert!(!(0..n).contains(&a)),
            }
        }
    }

    #[test]
    fn snapshot_restores_the_trajectory(spec in spec_strategy(), seed in any::<u64>(), split in 0usize..50) {
        let mut a = make(&spec).unwrap();
        a.reset(Some(seed), &ResetOptions::default()).unwrap();
        for t in 0..split {
            if a.step(Action::Discrete((t % 2) as i64)).unwrap().terminated { break; }
        }
        let snap = a.snapshot();
        let mut b = make(&spec).unwrap();
        b.restore(&snap).unwrap();
        for t in 0..50 {
            let x = a.step(Action::Discrete((t % 2) as i64)).unwrap();
            let (xo, xr, xt) = (x.obs.to_vec(), x.reward, x.terminated);
            let y = b.step(Action::Discrete((t % 2) as i64)).unwrap();
            prop_assert_eq!(&xo[..], y.obs);
            prop_assert_eq!((xr, xt), (y.reward, y.terminated));
        }
    }
}
