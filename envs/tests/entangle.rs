//! The entangled observation mode: `x' = [A x[:-1], e]` with one fixed
//! orthogonal matrix `A`.

use ibc_envs::spurious::entangle_matrix;
use ibc_envs::vector::BatchAction;
use ibc_envs::{
    Action, CopycatConfig, EntangleConfig, EntangleInjection, Env, EnvSpec, Pcg64, ResetOptions, Seed, Space,
    SpuriousConfig, SpuriousInjection, Task, VectorConfig, make, make_vec,
};

fn entangled(seed: u64) -> SpuriousConfig {
    SpuriousConfig {
        entangle: Some(EntangleConfig { seed }),
        ..SpuriousConfig::default()
    }
}

fn spec(task: Task, e: u32, spurious: SpuriousConfig) -> EnvSpec {
    let mut spec = EnvSpec::new(task).with_env_index(e);
    spec.spurious = spurious;
    spec
}

/// A random valid action of `space`.
fn random_action(space: &Space, rng: &mut Pcg64, buf: &mut Vec<f32>) -> Option<i64> {
    match space {
        Space::Discrete(d) => Some(d.sample(rng)),
        Space::Box(b) => {
            *buf = b.sample(rng);
            None
        }
    }
}

/// The observations of `steps` random steps of `spec` from `reset(seed)`
/// (actions drawn from `action_seed`; the episode restarts when it ends).
fn rollout(spec: &EnvSpec, seed: u64, action_seed: u64, steps: usize) -> Vec<Vec<f32>> {
    let mut env = make(spec).unwrap();
    let space = env.action_space().clone();
    let mut rng = Pcg64::from_seed(action_seed);
    let mut buf = Vec::new();
    let mut out = vec![env.reset(Some(seed), &ResetOptions::default()).unwrap().0.to_vec()];
    for _ in 0..steps {
        let a = random_action(&space, &mut rng, &mut buf);
        let act = a.map_or(Action::Continuous(&buf), Action::Discrete);
        let st = env.step(act).unwrap();
        let done = st.terminated || st.truncated;
        out.push(st.obs.to_vec());
        if done {
            out.push(env.reset(None, &ResetOptions::default()).unwrap().0.to_vec());
        }
    }
    out
}

fn injection(spec: &EnvSpec) -> SpuriousInjection {
    spec.injection().unwrap().unwrap()
}

#[test]
fn the_matrix_is_orthogonal_deterministic_and_seeded() {
    for n in [1, 5, 8, 13] {
        let a = entangle_matrix("CartPole-v1", 0, n);
        assert_eq!(a, entangle_matrix("CartPole-v1", 0, n), "same inputs, same matrix");
        assert_eq!(a.len(), n * n);
        // A A^T = I: invertible, condition number 1.
        for i in 0..n {
            for j in 0..n {
                let dot: f64 = (0..n).map(|k| a[i * n + k] * a[j * n + k]).sum();
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((dot - want).abs() < 1e-12, "n={n} ({i},{j}): {dot}");
            }
        }
        if n > 1 {
            assert_ne!(a, entangle_matrix("CartPole-v1", 1, n), "another seed, another matrix");
            assert_ne!(a, entangle_matrix("Acrobot-v1", 0, n), "another task, another matrix");
            // Dense: no coordinate is passed through unmixed.
            assert!(a.iter().all(|&v| v != 0.0));
        }
    }
    assert!(entangle_matrix("CartPole-v1", 0, 0).is_empty());
}

#[test]
fn the_matrix_is_the_same_in_every_environment() {
    let a = injection(&spec(Task::CartPole, 0, entangled(3))).entangle.unwrap();
    assert_eq!(a.dim, 7, "4 true dims and 3 spurious dims; the indicator is not mixed");
    for e in [1, 2, 3, 17] {
        let b = injection(&spec(Task::CartPole, e, entangled(3))).entangle.unwrap();
        assert_eq!(a, b, "environment {e}");
    }
    let other = injection(&spec(Task::CartPole, 0, entangled(4))).entangle.unwrap();
    assert_ne!(a.matrix, other.matrix);
    // With copycat the previous action is mixed too.
    let cfg = SpuriousConfig {
        copycat: Some(CopycatConfig::default()),
        ..entangled(3)
    };
    assert_eq!(injection(&spec(Task::CartPole, 0, cfg)).entangle.unwrap().dim, 8);
    // Without the indicator everything is mixed.
    let cfg = SpuriousConfig {
        indicator: false,
        ..entangled(3)
    };
    let inj = injection(&spec(Task::CartPole, 0, cfg));
    assert_eq!((inj.entangle.as_ref().unwrap().dim, inj.obs_dim()), (7, 7));
}

#[test]
fn unmixing_recovers_the_plain_injection() {
    for (task, e) in [
        (Task::CartPole, 1),
        (Task::Acrobot, 3),
        (Task::LunarLanderContinuous, 0),
    ] {
        for copycat in [None, Some(CopycatConfig::default())] {
            let raw_cfg = SpuriousConfig {
                copycat: copycat.clone(),
                ..SpuriousConfig::default()
            };
            let ent_cfg = SpuriousConfig {
                entangle: Some(EntangleConfig { seed: 7 }),
                ..raw_cfg.clone()
            };
            let (raw_spec, ent_spec) = (spec(task, e, raw_cfg), spec(task, e, ent_cfg));
            let ent = injection(&ent_spec).entangle.unwrap();
            let raw = rollout(&raw_spec, 11, 5, 300);
            let mixed = rollout(&ent_spec, 11, 5, 300);
            assert_eq!(raw.len(), mixed.len());
            let n = ent.dim;
            let mut back = vec![0.0f32; n];
            for (t, (r, m)) in raw.iter().zip(&mixed).enumerate() {
                assert_eq!(r.len(), m.len());
                ent.unmix(m, &mut back);
                for j in 0..n {
                    assert!(
                        (back[j] - r[j]).abs() <= 1e-5 * (1.0 + r[j].abs()),
                        "{task} e={e} t={t} dim {j}: {} vs {}",
                        back[j],
                        r[j]
                    );
                }
                assert_eq!(m[n], e as f32, "the indicator is not mixed");
                // Mixing the raw observation gives the entangled one exactly.
                let mut again = vec![0.0f32; n];
                ent.mix(r, &mut again);
                assert_eq!(&again[..], &m[..n]);
            }
        }
    }
}

#[test]
fn same_seed_same_observations() {
    let s = spec(Task::Acrobot, 1, entangled(2));
    assert_eq!(rollout(&s, 3, 1, 100), rollout(&s, 3, 1, 100));
    let other = spec(Task::Acrobot, 1, entangled(9));
    assert_ne!(rollout(&s, 3, 1, 100), rollout(&other, 3, 1, 100));
}

#[test]
fn the_vector_env_matches_single_envs_bit_for_bit() {
    let copy = SpuriousConfig {
        copycat: Some(CopycatConfig::default()),
        ..entangled(5)
    };
    for s in [
        spec(Task::Acrobot, 3, entangled(5)),
        spec(Task::CartPole, 1, copy.clone()),
        spec(Task::LunarLanderContinuous, 0, copy),
    ] {
        let n = 3;
        let config = VectorConfig {
            num_envs: n,
            max_episode_steps: s.time_limit(),
            ..VectorConfig::default()
        };
        let mut venv = make_vec(&s, config).unwrap();
        let mut singles: Vec<_> = (0..n).map(|_| make(&s).unwrap()).collect();
        assert_eq!(venv.single_observation_space(), singles[0].observation_space());
        let dim = venv.single_observation_space().dim();
        let mut obs = vec![0.0f32; n * dim];
        venv.reset_into(Some(&Seed::from(40u64)), &ResetOptions::default(), &mut obs)
            .unwrap();
        for (i, env) in singles.iter_mut().enumerate() {
            let (o, _) = env.reset(Some(40 + i as u64), &ResetOptions::default()).unwrap();
            assert_eq!(o, &obs[i * dim..(i + 1) * dim], "{} reset copy {i}", s.task);
        }
        let space = venv.single_action_space().clone();
        let mut rng = Pcg64::from_seed(8);
        let mut alive = vec![true; n];
        for t in 0..200 {
            let mut disc = Vec::new();
            let mut cont = Vec::new();
            let mut buf = Vec::new();
            for _ in 0..n {
                match random_action(&space, &mut rng, &mut buf) {
                    Some(a) => disc.push(a),
                    None => cont.extend_from_slice(&buf),
                }
            }
            let batch = if cont.is_empty() {
                BatchAction::Discrete(&disc)
            } else {
                BatchAction::Continuous(&cont)
            };
            venv.step_into(batch, &mut obs).unwrap();
            for i in 0..n {
                if !alive[i] {
                    continue;
                }
                let act = if cont.is_empty() {
                    Action::Discrete(disc[i])
                } else {
                    let d = cont.len() / n;
                    Action::Continuous(&cont[i * d..(i + 1) * d])
                };
                let st = singles[i].step(act).unwrap();
                assert_eq!(st.obs, &obs[i * dim..(i + 1) * dim], "{} step {t} copy {i}", s.task);
                // The vector env autoresets; compare episodes, not resets.
                alive[i] = !(st.terminated || st.truncated);
            }
        }
    }
}

#[test]
fn observations_stay_in_the_observation_space() {
    for task in Task::ALL {
        for e in [0, 1, 3] {
            let s = spec(task, e, entangled(1));
            let env = make(&s).unwrap();
            let space = env.observation_space().clone();
            assert!(space.low.iter().zip(&space.high).all(|(l, h)| l <= h));
            for (t, x) in rollout(&s, 21, e.into(), 400).iter().enumerate() {
                assert!(space.contains(x), "{task} e={e} t={t}: {x:?} not in {space}");
            }
        }
    }
}

#[test]
fn the_bounds_are_the_tight_box_of_the_mixing() {
    // A 45-degree rotation of the box [-1, 1] x [0, 2].
    let c = std::f64::consts::FRAC_1_SQRT_2;
    let ent = EntangleInjection {
        seed: 0,
        dim: 2,
        matrix: vec![c, -c, c, c],
    };
    let (mut low, mut high) = (vec![-1.0f32, 0.0, 7.0], vec![1.0f32, 2.0, 9.0]);
    ent.mix_bounds(&mut low, &mut high);
    // Row 0: c*x0 - c*x1 in [-3c, c]; row 1: c*x0 + c*x1 in [-c, 3c].
    let close = |a: f32, b: f64| (f64::from(a) - b).abs() < 1e-6;
    assert!(close(low[0], -3.0 * c) && close(high[0], c), "{low:?} {high:?}");
    assert!(close(low[1], -c) && close(high[1], 3.0 * c), "{low:?} {high:?}");
    assert_eq!((low[2], high[2]), (7.0, 9.0), "dims past `dim` untouched");
    // Outward rounding: the float32 box contains the exact one.
    assert!(f64::from(low[0]) <= -3.0 * c && f64::from(high[1]) >= 3.0 * c);
    // An infinite bound spreads to every row that reads it.
    let (mut low, mut high) = (vec![-1.0f32, f32::NEG_INFINITY], vec![1.0f32, 1.0]);
    ent.mix_bounds(&mut low, &mut high);
    // Row 0: c x0 - c x1 in [-2c, inf]; row 1: c x0 + c x1 in [-inf, 2c].
    assert!(close(low[0], -2.0 * c) && close(high[1], 2.0 * c), "{low:?} {high:?}");
    assert_eq!((high[0], low[1]), (f32::INFINITY, f32::NEG_INFINITY));
    // The env's space: the mixed box of the plain injection's, indicator as is.
    let s = spec(Task::Acrobot, 3, entangled(0));
    let inj = injection(&s);
    let plain = injection(&spec(Task::Acrobot, 3, SpuriousConfig::default()));
    let base = make(&EnvSpec::new(Task::Acrobot)).unwrap().observation_space().clone();
    let raw = plain.observation_space(&base);
    let (mut low, mut high) = (raw.low.clone(), raw.high.clone());
    inj.entangle.as_ref().unwrap().mix_bounds(&mut low, &mut high);
    let space = inj.observation_space(&base);
    assert_eq!((space.low.clone(), space.high.clone()), (low, high));
    assert_eq!((space.low[9], space.high[9]), (raw.low[9], raw.high[9]));
    assert!(
        space.low.iter().chain(&space.high).all(|v| v.is_finite()),
        "Acrobot's box is bounded"
    );
}

#[test]
fn the_true_cause_mask_is_all_false_when_entangled() {
    let s = spec(Task::CartPole, 1, entangled(0));
    let env = make(&s).unwrap();
    assert_eq!(env.true_cause_mask(), vec![false; 8]);
    let venv = make_vec(&s, VectorConfig::default()).unwrap();
    assert_eq!(venv.true_cause_mask(), vec![false; 8]);
    assert!(injection(&s).entangle_matrix().is_some());
    assert!(
        injection(&spec(Task::CartPole, 1, SpuriousConfig::default()))
            .entangle_matrix()
            .is_none()
    );
}

/// `SpuriousConfig::default()` as it serialized before `entangle` existed.
const DEFAULT_CONFIG_JSON: &str = r#"{"source_dims":null,"num_spurious":3,"train_mixing":[[1.0,0.0,0.0,0.0,1.0,0.0,0.0,0.0,1.0],[2.0,1.0,1.0,1.0,2.0,1.0,1.0,1.0,2.0]],"noise_std":0.001,"indicator":true,"copycat":null}"#;

#[test]
fn serialization_without_entangle_is_unchanged() {
    assert_eq!(
        serde_json::to_string(&SpuriousConfig::default()).unwrap(),
        DEFAULT_CONFIG_JSON
    );
    let spec_json = serde_json::to_string(&EnvSpec::new(Task::CartPole).with_env_index(1)).unwrap();
    assert!(spec_json.contains(DEFAULT_CONFIG_JSON) && !spec_json.contains("entangle"));
    let inj = injection(&spec(Task::CartPole, 1, SpuriousConfig::default()));
    assert!(!serde_json::to_string(&inj).unwrap().contains("entangle"));
    // Old JSON reads as not entangled; new JSON round-trips.
    let old: SpuriousConfig = serde_json::from_str(DEFAULT_CONFIG_JSON).unwrap();
    assert_eq!(old, SpuriousConfig::default());
    let cfg = entangled(3);
    let js = serde_json::to_string(&cfg).unwrap();
    assert!(js.ends_with(r#""copycat":null,"entangle":{"seed":3}}"#), "{js}");
    assert_eq!(serde_json::from_str::<SpuriousConfig>(&js).unwrap(), cfg);
    let dflt: SpuriousConfig = serde_json::from_str(r#"{"entangle": {}}"#).unwrap();
    assert_eq!(dflt.entangle, Some(EntangleConfig { seed: 0 }));
    assert!(serde_json::from_str::<SpuriousConfig>(r#"{"entangle": {"sed": 1}}"#).is_err());
    assert!(serde_json::from_str::<SpuriousConfig>(r#"{"entangle": {"seed": -1}}"#).is_err());
    let inj = injection(&spec(Task::CartPole, 1, cfg));
    let back: SpuriousInjection = serde_json::from_str(&serde_json::to_string(&inj).unwrap()).unwrap();
    assert_eq!(back, inj);
}

#[test]
fn snapshots_restore_entangled_envs() {
    let s = spec(Task::CartPole, 0, entangled(4));
    let mut env = make(&s).unwrap();
    env.reset(Some(1), &ResetOptions::default()).unwrap();
    env.step(Action::Discrete(1)).unwrap();
    let snap = env.snapshot();
    let want: Vec<Vec<f32>> = (0..5)
        .map(|t| env.step(Action::Discrete(t % 2)).unwrap().obs.to_vec())
        .collect();
    let mut other = make(&s).unwrap();
    other.restore(&snap).unwrap();
    let got: Vec<Vec<f32>> = (0..5)
        .map(|t| other.step(Action::Discrete(t % 2)).unwrap().obs.to_vec())
        .collect();
    assert_eq!(got, want);
}

/// Copycat-only observations (no spurious dims) have nothing to entangle:
/// the configuration is refused with a message that says why, while
/// copycat beside spurious dims entangles as any other injection.
#[test]
fn entangle_with_copycat_only_is_refused() {
    let copycat_only = SpuriousConfig {
        num_spurious: 0,
        copycat: Some(CopycatConfig::default()),
        ..entangled(0)
    };
    let err = make(&spec(Task::CartPole, 1, copycat_only))
        .err()
        .expect("refused")
        .to_string();
    assert!(err.contains("entangle needs spurious dims"), "{err}");
    let with_spurious = SpuriousConfig {
        copycat: Some(CopycatConfig::default()),
        ..entangled(0)
    };
    assert!(make(&spec(Task::CartPole, 1, with_spurious)).is_ok());
}
