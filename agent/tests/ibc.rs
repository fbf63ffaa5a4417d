//! IBC end to end on demonstrations of the shipped CartPole expert, and
//! its policy file. Every threshold says where its number came from.

use ibc_agent::data::Demonstrations;
use ibc_agent::dataset::{Dataset, DemoMode};
use ibc_agent::envs::{EnvSpec, Task};
use ibc_agent::experts::shipped;
use ibc_agent::methods::bc::BcConfig;
use ibc_agent::methods::ibc::IbcConfig;
use ibc_agent::policy::Policy;
use ibc_agent::policy::{EVAL_SEED, evaluate_parallel};
use ibc_agent::policy::{Method, PolicyCheckpoint, PolicyInput};
use ibc_agent::train::{MethodConfig, demonstrations, train};

/// Demonstrations reset with seeds 1000 + i, disjoint from evaluation's.
const DEMO_SEED: u64 = 1000;

fn cartpole_demos(trajectories: usize) -> Demonstrations {
    let family = EnvSpec::new(Task::CartPole);
    let mut expert = shipped::load(Task::CartPole).unwrap().policy();
    let datasets = demonstrations(&family, &[0, 1], trajectories, DEMO_SEED, DemoMode::Shared, &mut expert).unwrap();
    let refs: Vec<&Dataset> = datasets.iter().collect();
    Demonstrations::from_datasets(&refs, Some(trajectories)).unwrap()
}

/// Each training environment its own expert episodes (the panel
/// protocol's demonstrations), reset with seeds from 1000.
fn distinct_demos(task: Task, trajectories: usize) -> Demonstrations {
    distinct_demos_in(task, &[0, 1], trajectories)
}

/// [`distinct_demos`] in the training environments `envs`.
fn distinct_demos_in(task: Task, envs: &[u32], trajectories: usize) -> Demonstrations {
    let family = EnvSpec::new(task);
    let mut expert = shipped::load(task).unwrap().policy();
    let datasets = demonstrations(&family, envs, trajectories, DEMO_SEED, DemoMode::Distinct, &mut expert).unwrap();
    let refs: Vec<&Dataset> = datasets.iter().collect();
    Demonstrations::from_datasets(&refs, Some(trajectories)).unwrap()
}

/// A CI-sized IBC: fewer updates in every phase than the defaults.
fn small_config() -> IbcConfig {
    let mut c = IbcConfig::default();
    c.phase1.updates = 600;
    c.policy.updates = 3000;
    c.encoder.updates = 1000;
    c
}

fn score(cp: &PolicyCheckpoint, env_index: u32, episodes: usize) -> f64 {
    let spec = cp.env_spec(Some(env_index)).unwrap();
    evaluate_parallel(&spec, &cp.policy(), episodes, EVAL_SEED)
        .unwrap()
        .mean
}

#[test]
fn ibc_runs_end_to_end_on_spurious_cartpole() {
    let demos = cartpole_demos(2);
    let env = EnvSpec::new(Task::CartPole).with_env_index(0);
    let cp = train(
        &demos,
        &MethodConfig::Ibc(Box::new(small_config())),
        Some(&env),
        None,
        "test",
    )
    .unwrap();
    assert_eq!(cp.method, Method::Ibc);
    let r = &cp.report;
    // Phase 1: one latent per observation dim, a log, a kept checkpoint.
    assert_eq!(r["phase1"]["latent_dim"], 8);
    assert!(r["phase1"]["best_update"].as_u64().unwrap() > 0);
    // Phase 2: every pair of the 8 latents, both tests, p-values in [0, 1].
    let pairs = r["parents"]["pairs"].as_array().unwrap();
    assert_eq!(pairs.len(), 28);
    assert_eq!(r["parents"]["tests"], 56);
    for p in pairs {
        for key in ["p_unconditional", "p_conditional"] {
            let v = p[key].as_f64().unwrap();
            assert!((0.0..=1.0).contains(&v), "{key} = {v}");
        }
    }
    let kept: Vec<usize> = serde_json::from_value(r["kept"].clone()).unwrap();
    let PolicyInput::Latent(encoder) = &cp.input else {
        panic!("IBC's input is the latent encoder, got {:?}", cp.input)
    };
    assert_eq!(encoder.parents(), &kept[..]);
    assert_eq!(cp.net.input_dim(), kept.len());
    // Identifiability against the 4 true state dims.
    let mcc = r["identifiability"]["mcc"].as_f64().unwrap();
    assert!((0.0..=1.0).contains(&mcc));
    for t in ["phase1", "phase2", "phase3", "total"] {
        assert!(r["timings"][t].as_f64().unwrap() >= 0.0);
    }

    // The file gives the same policy back.
    let back = PolicyCheckpoint::from_json(&cp.to_json().unwrap()).unwrap();
    assert_eq!(back, cp);
    let (mut a, mut b) = (cp.policy(), back.policy());
    for i in (0..demos.len()).step_by(7) {
        let x = demos.observation(i);
        assert_eq!(a.logits(x).to_vec(), b.logits(x).to_vec());
        assert_eq!(a.act(x), b.act(x));
    }

    // Scores beside BC's on the same demonstrations (recorded, see below).
    let bc = BcConfig {
        updates: 3000,
        ..BcConfig::default()
    };
    let bc = train(&demos, &MethodConfig::Bc(bc), Some(&env), None, "test").unwrap();
    let (ibc_train, ibc_unseen) = (score(&cp, 0, 20), score(&cp, 3, 20));
    let (bc_train, bc_unseen) = (score(&bc, 0, 20), score(&bc, 3, 20));
    eprintln!(
        "IBC: env 0 {ibc_train:.2}, env 3 {ibc_unseen:.2}; BC: env 0 {bc_train:.2}, env 3 {bc_unseen:.2}; \
         kept {kept:?}, MCC {mcc:.3}"
    );
    // Measured here (20 episodes from seed 0, 2 trajectories per env):
    // IBC 500.00 in env 0 and 13.60 in env 3; BC 500.00 and 30.30. Phase 2
    // found no collider (every pair of latents is dependent before and
    // after conditioning), so the policy reads all latents through the
    // regression encoder, which also reads the spurious dims: IBC is as
    // confused as BC in the unseen environment. That is what is asserted.
    assert!(ibc_train >= 450.0, "IBC in training environment 0: {ibc_train}");
    assert!(bc_train >= 450.0, "BC in training environment 0: {bc_train}");
    assert!(
        ibc_unseen < 100.0 && bc_unseen < 100.0,
        "IBC {ibc_unseen}, BC {bc_unseen} in env 3"
    );
}

#[test]
fn a_seed_fixes_the_whole_pipeline() {
    let demos = cartpole_demos(1);
    let mut config = IbcConfig::default();
    config.phase1.updates = 150;
    config.phase1.eval_every = 50;
    config.phase2_rows = Some(600);
    config.policy.updates = 200;
    config.encoder.updates = 100;
    config.set_seed(11);
    let env = EnvSpec::new(Task::CartPole).with_env_index(0);
    let run = || {
        train(
            &demos,
            &MethodConfig::Ibc(Box::new(config.clone())),
            Some(&env),
            None,
            "test",
        )
        .unwrap()
    };
    let (a, b) = (run(), run());
    assert_eq!(a.net, b.net);
    assert_eq!(a.input, b.input);
    for key in ["phase1", "parents", "kept", "identifiability", "encoder"] {
        let strip = |v: &serde_json::Value| {
            let mut v = v.clone();
            if let Some(o) = v.as_object_mut() {
                o.remove("wall_seconds");
            }
            v
        };
        assert_eq!(strip(&a.report[key]), strip(&b.report[key]), "{key}");
    }
    assert_eq!(a.report["phase2_rows"], 600);
}

/// ibc-inv: IBC whose phase 2 is the invariance search over the latents.
/// Its report carries the search (every subset of the 8 latents, a
/// p-value each, accuracies for the accepted ones) instead of the collider
/// tests, the policy reads the chosen latents, and the file round-trips;
/// IBC's own configuration is unchanged (no `discovery` in its JSON).
#[test]
fn ibc_inv_searches_the_latents_for_an_invariant_set_and_round_trips() {
    use ibc_agent::methods::ibc::{Discovery, EncoderInputs, IbcInvConfig, PolicyTrainedOn};
    let family = EnvSpec::new(Task::CartPole);
    let demos = distinct_demos(Task::CartPole, 3);
    let mut config = IbcInvConfig::default().with_paper_phase_3();
    let small = small_config();
    config.0.phase1 = small.phase1;
    config.0.policy.updates = 1000;
    config.0.encoder.updates = 500;
    let env = family.with_env_index(0);
    let cp = train(
        &demos,
        &MethodConfig::IbcInv(Box::new(config.clone())),
        Some(&env),
        None,
        "test",
    )
    .unwrap();
    assert_eq!(cp.method, Method::IbcInv);
    let r = &cp.report;
    assert!(r.get("parents").is_none(), "no collider tests");
    let candidates = r["invariance"]["candidates"].as_array().unwrap();
    assert_eq!(candidates.len(), 256, "every subset of 8 latents");
    let level = r["invariance"]["level"].as_f64().unwrap();
    assert!((level - (1.0 - 0.95f64.powf(1.0 / 256.0))).abs() < 1e-12);
    for c in candidates {
        let p = c["p_value"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&p));
        assert_eq!(c["accepted"].as_bool().unwrap(), p >= level);
        assert_eq!(c["accuracy"].is_null(), !c["accepted"].as_bool().unwrap());
    }
    let kept: Vec<usize> = serde_json::from_value(r["kept"].clone()).unwrap();
    let fallback = r["fallback"].as_bool().unwrap();
    if !fallback {
        let chosen = candidates.iter().find(|c| c["dims"] == r["kept"]).unwrap();
        assert!(chosen["accepted"].as_bool().unwrap(), "the chosen set is invariant");
    }
    let PolicyInput::Latent(encoder) = &cp.input else {
        panic!("ibc-inv reads latents, got {:?}", cp.input)
    };
    assert_eq!(encoder.parents(), &kept[..]);
    assert_eq!(cp.config["config"]["discovery"]["rule"], "invariance");
    let back = PolicyCheckpoint::from_json(&cp.to_json().unwrap()).unwrap();
    assert_eq!(back, cp);
    let again: MethodConfig = serde_json::from_value(cp.config.clone()).unwrap();
    assert_eq!(again, MethodConfig::IbcInv(Box::new(config)));

    // The defaults fill in the search; the collider rule is refused.
    let filled = MethodConfig::from_json_fields(Method::IbcInv, serde_json::json!({})).unwrap();
    let MethodConfig::IbcInv(filled) = filled else {
        unreachable!()
    };
    assert!(matches!(filled.0.discovery, Discovery::Invariance(_)));
    assert_eq!(*filled, IbcInvConfig::default());
    // A field left out takes ibc-inv's default, not IBC's: its phase 3
    // reads ICP's dims and trains plain BC on the encoder's outputs.
    let partial =
        MethodConfig::from_json_fields(Method::IbcInv, serde_json::json!({"encoder": {"updates": 7}})).unwrap();
    let MethodConfig::IbcInv(partial) = partial else {
        unreachable!()
    };
    assert_eq!(partial.0.encoder.updates, 7);
    assert!(matches!(partial.0.encoder_inputs, EncoderInputs::Invariance(_)));
    assert_eq!(partial.0.policy_trained_on, PolicyTrainedOn::EncoderOutputs);
    assert_eq!(partial.0.policy.irm, None);
    // So the paper's phase 3 writes its IBC defaults out, and reads back
    // as itself.
    let paper = IbcInvConfig::default().with_paper_phase_3();
    let json = serde_json::to_value(&paper).unwrap();
    assert_eq!(json["encoder_inputs"], serde_json::json!({"rule": "all"}));
    assert_eq!(json["policy_trained_on"], "latents");
    assert!(!json["policy"]["irm"].is_null());
    assert_eq!(serde_json::from_value::<IbcInvConfig>(json).unwrap(), paper);
    assert_eq!(paper.0.policy.irm, IbcConfig::default().policy.irm);
    // docs/ibc.md's `--config` for it.
    let given =
        serde_json::json!({"encoder_inputs": {"rule": "all"}, "policy": {"irm": {}}, "policy_trained_on": "latents"});
    let MethodConfig::IbcInv(given) = MethodConfig::from_json_fields(Method::IbcInv, given).unwrap() else {
        unreachable!()
    };
    assert_eq!(*given, paper);
    let err = MethodConfig::from_json_fields(Method::IbcInv, serde_json::json!({"discovery": {"rule": "colliders"}}))
        .unwrap_err();
    assert!(err.to_string().contains("invariance search"), "{err}");
    let ibc = serde_json::to_value(IbcConfig::default()).unwrap();
    assert!(ibc.get("discovery").is_none());
    // Phase 3's targets: the paper's means are left out of the JSON; the
    // means over the conditioning are written and read back.
    assert!(ibc.get("encoder_target").is_none());
    let over = MethodConfig::from_json_fields(
        Method::Ibc,
        serde_json::json!({"encoder_target": "means_over_conditioning"}),
    )
    .unwrap();
    let json = serde_json::to_value(&over).unwrap();
    assert_eq!(json["config"]["encoder_target"], "means_over_conditioning");
    assert_eq!(serde_json::from_value::<MethodConfig>(json).unwrap(), over);
    let err = MethodConfig::from_json_fields(Method::IbcInv, serde_json::json!({"encoder_target": "latents"}))
        .unwrap_err()
        .to_string();
    assert!(err.contains("means_over_conditioning"), "{err}");
}

/// An encoder whose inputs an invariance search chose, against the action
/// (`invariance`: IBC on the paper's two environments) or against the kept
/// latents themselves (`latent_invariance`, `z_PA _||_ e | x_S`: ibc-inv on
/// five, whose PA(A) is a few latents): the report names the inputs and
/// carries the search, the inputs never include the indicator (CartPole's
/// dim 7), and the policy ignores every other dim.
#[test]
fn an_invariant_encoder_reads_only_the_dims_its_search_chose() {
    use ibc_agent::methods::ibc::{EncoderInputs, IbcInvConfig};
    use ibc_agent::methods::icp::InvarianceSearch;
    let family = EnvSpec::new(Task::CartPole);
    let env = family.with_env_index(0);
    for rule in ["invariance", "latent_invariance"] {
        let (demos, mut config) = if rule == "invariance" {
            let mut c = small_config();
            c.encoder_inputs = EncoderInputs::Invariance(InvarianceSearch::default());
            (distinct_demos(Task::CartPole, 2), c)
        } else {
            let mut c = IbcInvConfig::default().with_paper_phase_3().0;
            c.phase1 = small_config().phase1;
            c.encoder_inputs = EncoderInputs::LatentInvariance(InvarianceSearch::default());
            (distinct_demos_in(Task::CartPole, &[0, 1, 22, 23, 24], 2), c)
        };
        config.phase1.updates = 200;
        config.policy.updates = 300;
        config.encoder.updates = 300;
        config.set_seed(5);
        let method = if rule == "invariance" {
            MethodConfig::Ibc(Box::new(config.clone()))
        } else {
            MethodConfig::IbcInv(Box::new(IbcInvConfig(config.clone())))
        };
        let trained = ibc_agent::train::train_with_progress(
            &demos,
            &method,
            Some(&env),
            None,
            "test",
            &ibc_agent::progress::Silent,
        )
        .unwrap();
        let cp = trained.checkpoint;
        let dims: Vec<usize> = serde_json::from_value(cp.report["encoder_dims"].clone())
            .unwrap_or_else(|e| panic!("{rule}: {e}: {}", cp.report["encoder_search"]));
        assert!(!dims.is_empty() && dims.iter().all(|&d| d < 7), "{rule}: {dims:?}");
        // The sweep's headline names them too.
        assert_eq!(trained.report.headline().dims.as_ref(), Some(&dims), "{rule}");
        assert_eq!(cp.config["config"]["encoder_inputs"]["rule"], rule);
        // The search over the 7 dims but the indicator, the chosen set
        // among its accepted candidates.
        let search = &cp.report["encoder_search"];
        let candidates = search["candidates"].as_array().unwrap();
        assert_eq!(candidates.len(), 128, "{rule}");
        let chosen = candidates
            .iter()
            .find(|c| c["dims"] == cp.report["encoder_dims"])
            .unwrap();
        assert!(chosen["accepted"].as_bool().unwrap(), "{rule}: {chosen}");
        let score = chosen["accuracy"].as_f64().unwrap();
        assert!(score > 0.0 && score <= 1.0, "{rule}: held-out score {score}");
        // Only the latent search takes the run's seed.
        let seed = &cp.config["config"]["encoder_inputs"]["fcit"]["seed"];
        assert_eq!(
            seed.as_u64().unwrap(),
            if rule == "invariance" { 0 } else { 5 },
            "{rule}"
        );
        let back = PolicyCheckpoint::from_json(&cp.to_json().unwrap()).unwrap();
        assert_eq!(back, cp);
        let mut policy = cp.policy();
        let mut act = |o: &[f32]| match policy.act(o) {
            ibc_agent::envs::Action::Discrete(a) => a,
            other => panic!("CartPole's actions are discrete, got {other:?}"),
        };
        for i in (0..demos.len()).step_by(97) {
            let obs = demos.observation(i).to_vec();
            let mut moved = obs.clone();
            for d in (0..8).filter(|d| !dims.contains(d)) {
                moved[d] += 2.5;
            }
            assert_eq!(act(&obs), act(&moved), "{rule}, row {i}: only {dims:?} are read");
        }
        let mut both = config;
        both.encoder_dims = Some(vec![0, 1]);
        let err = train(&demos, &MethodConfig::Ibc(Box::new(both)), Some(&env), None, "test").unwrap_err();
        assert!(err.to_string().contains("give one"), "{err}");
    }
}

/// A policy trained on the encoder's outputs learns the input it deploys:
/// its training accuracy is the accuracy of the whole policy file, `pi(g(x))`,
/// on the training rows. The paper's policy, trained on the NF-iVAE's means
/// (computed from `x` and `u = (a, e)`), reports an accuracy on inputs the
/// policy file never computes.
#[test]
fn a_policy_trained_on_encoder_outputs_learns_what_it_deploys() {
    use ibc_agent::methods::ibc::PolicyTrainedOn;
    let demos = cartpole_demos(1);
    let env = EnvSpec::new(Task::CartPole).with_env_index(0);
    let mut config = small_config();
    config.phase1.updates = 200;
    config.policy.updates = 400;
    config.policy.irm = None;
    config.encoder.updates = 300;
    // The paper's choice is left out of the JSON (job hashes unchanged).
    let paper = serde_json::to_value(&config).unwrap();
    assert!(paper.get("policy_trained_on").is_none(), "{paper}");
    config.policy_trained_on = PolicyTrainedOn::EncoderOutputs;
    let json = serde_json::to_value(&config).unwrap();
    assert_eq!(json["policy_trained_on"], "encoder_outputs");
    assert_eq!(serde_json::from_value::<IbcConfig>(json).unwrap(), config);

    let cp = train(&demos, &MethodConfig::Ibc(Box::new(config)), Some(&env), None, "test").unwrap();
    assert_eq!(cp.config["config"]["policy_trained_on"], "encoder_outputs");
    let mut policy = cp.policy();
    let hits = (0..demos.len())
        .filter(|&i| policy.act(demos.observation(i)) == ibc_agent::envs::Action::Discrete(demos.actions()[i]))
        .count();
    let deployed = hits as f64 / demos.len() as f64;
    let reported = cp.report["policy"]["train_accuracy"].as_f64().unwrap();
    // The same inputs through two forward passes (burn's tensors in
    // training, the policy file's dense layers here): a row whose two
    // logits tie to float rounding may go either way, so one row is
    // allowed. Measured: equal (0.791 both); the paper's policy on these
    // demonstrations reports 0.803 and deploys at 0.795, 8 rows apart.
    let rows_apart = (deployed - reported).abs() * demos.len() as f64;
    assert!(
        rows_apart <= 1.0 + 1e-9,
        "deployed {deployed} against the fit's {reported} on {} rows",
        demos.len()
    );
}

/// Oracle parents: phase 2 keeps exactly the latents the identifiability
/// assignment pairs with the 4 true state dims, and tests nothing; on an
/// entangled observation, where no dim is the true state, they are refused
/// before any training.
#[test]
fn oracle_parents_are_the_latents_paired_with_the_true_state() {
    use ibc_agent::envs::EntangleConfig;
    use ibc_agent::methods::ibc::Discovery;
    let demos = cartpole_demos(2);
    let mut config = small_config();
    config.phase1.updates = 200;
    config.policy.updates = 200;
    config.encoder.updates = 200;
    config.discovery = Discovery::Oracle;
    let env = EnvSpec::new(Task::CartPole).with_env_index(0);
    let cp = train(
        &demos,
        &MethodConfig::Ibc(Box::new(config.clone())),
        Some(&env),
        None,
        "test",
    )
    .unwrap();
    let r = &cp.report;
    let mut assigned: Vec<usize> = serde_json::from_value(r["identifiability"]["assignment"].clone()).unwrap();
    assigned.sort_unstable();
    let kept: Vec<usize> = serde_json::from_value(r["kept"].clone()).unwrap();
    assert_eq!(kept, assigned);
    assert_eq!(kept.len(), 4, "one latent per true state dim");
    assert_eq!(r["parent_scores"]["precision"], 1.0);
    assert_eq!(r["parent_scores"]["recall"], 1.0);
    assert_eq!(r["phase2_rows"], 0);
    assert!(r.get("parents").is_none() && r.get("invariance").is_none());
    assert_eq!(cp.config["config"]["discovery"]["rule"], "oracle");
    let again: MethodConfig = serde_json::from_value(cp.config.clone()).unwrap();
    assert_eq!(again, MethodConfig::Ibc(Box::new(config.clone())));

    // On an entangled observation the true state is un-mixed first: the
    // oracle is the assignment against it.
    let mut entangled = EnvSpec::new(Task::CartPole);
    entangled.spurious.entangle = Some(EntangleConfig { seed: 3 });
    let mut expert = shipped::load(Task::CartPole).unwrap().policy();
    let datasets = demonstrations(&entangled, &[0, 1], 2, DEMO_SEED, DemoMode::Shared, &mut expert).unwrap();
    let refs: Vec<&Dataset> = datasets.iter().collect();
    let mixed = Demonstrations::from_datasets(&refs, Some(2)).unwrap();
    let method = MethodConfig::Ibc(Box::new(config));
    let cp = train(&mixed, &method, Some(&entangled.with_env_index(0)), None, "test").unwrap();
    let r = &cp.report;
    let mut assigned: Vec<usize> = serde_json::from_value(r["identifiability"]["assignment"].clone()).unwrap();
    assigned.sort_unstable();
    assert_eq!(
        serde_json::from_value::<Vec<usize>>(r["kept"].clone()).unwrap(),
        assigned
    );
    assert_eq!(assigned.len(), 4);
    // Without the environments' family the true state is unknown.
    let err = train(&demos, &method, None, None, "test").unwrap_err();
    assert!(err.to_string().contains("need the true state"), "{err}");
}

/// The true state of an entangled observation is its un-entangled twin's
/// first dims: the same episodes, un-mixed by the transpose of the one
/// orthogonal matrix (to float rounding).
#[test]
fn the_true_state_of_an_entangled_observation_is_unmixed() {
    use ibc_agent::envs::{EntangleConfig, EntangleInjection};
    use ibc_agent::methods::ibc::TrueState;
    let plain_family = EnvSpec::new(Task::CartPole);
    let mut family = plain_family.clone();
    family.spurious.entangle = Some(EntangleConfig { seed: 9 });
    let demos_of = |family: &EnvSpec| {
        let mut expert = shipped::load(Task::CartPole).unwrap().policy();
        let datasets = demonstrations(family, &[0, 1], 2, DEMO_SEED, DemoMode::Shared, &mut expert).unwrap();
        let refs: Vec<&Dataset> = datasets.iter().collect();
        Demonstrations::from_datasets(&refs, Some(2)).unwrap()
    };
    let (plain, mixed) = (demos_of(&plain_family), demos_of(&family));
    assert_eq!(plain.len(), mixed.len());
    let n = mixed.dim() - 1;
    let truth = TrueState {
        dims: 4,
        entangle: Some(EntangleInjection::new(Task::CartPole.id(), 9, n)),
    };
    let unmixed = truth.of(&mixed).unwrap();
    let direct = TrueState {
        dims: 4,
        entangle: None,
    }
    .of(&plain)
    .unwrap();
    assert_eq!(unmixed.len(), plain.len() * 4);
    let worst = unmixed
        .iter()
        .zip(&direct)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-5, "largest difference {worst}");
    // The mixed dims themselves are not the state.
    let raw = TrueState {
        dims: 4,
        entangle: None,
    }
    .of(&mixed)
    .unwrap();
    assert!(raw.iter().zip(&direct).any(|(a, b)| (a - b).abs() > 0.1));
    // A matrix that does not fit the observation gives no truth.
    let bad = TrueState {
        dims: 4,
        entangle: Some(EntangleInjection {
            seed: 9,
            dim: 2 * n,
            matrix: vec![1.0; 4],
        }),
    };
    assert!(bad.of(&mixed).is_none());
}

/// Score regression of ibc-inv against BC on the same demonstrations
/// (Acrobot, N = 5, distinct demonstrations, CI-sized phases), scored in
/// unseen environments 2..=9 (5 episodes each): ibc-inv with the paper's
/// phase 3 (the plan's `ibc-inv+paper-phase-3`), the same with the phase-3
/// encoder on the observation dims of ICP's invariance search
/// (`encoder_inputs`, the plan's `ibc-inv+invariant-encoder`), and ibc-inv
/// as it ships (that encoder, phase 3's policy plain BC on its outputs).
/// Thresholds from the run measured when the test landed (printed by it),
/// with room below.
#[test]
fn ibc_inv_score_regression_on_a_small_acrobot_panel() {
    use ibc_agent::methods::ibc::{EncoderInputs, IbcInvConfig};
    use ibc_agent::methods::icp::InvarianceSearch;
    let family = EnvSpec::new(Task::Acrobot);
    let demos = distinct_demos(Task::Acrobot, 5);
    let env = family.with_env_index(0);
    type Scores = (f64, f64, Vec<f64>, Vec<f64>, serde_json::Value);
    let panel = |config: MethodConfig| -> Scores {
        let cp = train(&demos, &config, Some(&env), None, "test").unwrap();
        let means: Vec<f64> = [0, 1].into_iter().chain(2..=9).map(|e| score(&cp, e, 5)).collect();
        let (training, means) = means.split_at(2);
        let mean = means.iter().sum::<f64>() / means.len() as f64;
        let worst = means.iter().copied().fold(f64::INFINITY, f64::min);
        (mean, worst, means.to_vec(), training.to_vec(), cp.report)
    };
    // The CI-sized phases on each configuration (the anneal of the
    // paper's BC+IRMv1 stays at IBC's 5,000 updates, past these 2,000).
    let small = |mut c: IbcInvConfig| {
        c.0.phase1 = small_config().phase1;
        c.0.policy.updates = 2000;
        c.0.encoder.updates = 1000;
        c
    };
    let inv = small(IbcInvConfig::default());
    let paper = small(IbcInvConfig::default().with_paper_phase_3());
    let mut paper_encoder = paper.clone();
    paper_encoder.0.encoder_inputs = EncoderInputs::Invariance(InvarianceSearch::default());
    let bc = BcConfig {
        updates: 2000,
        ..BcConfig::default()
    };
    let (bc_mean, bc_worst, bc_envs, bc_training, _) = panel(MethodConfig::Bc(bc));
    let (paper_mean, paper_worst, paper_envs, paper_training, paper_report) =
        panel(MethodConfig::IbcInv(Box::new(paper)));
    let (enc_mean, enc_worst, enc_envs, enc_training, enc_report) =
        panel(MethodConfig::IbcInv(Box::new(paper_encoder)));
    println!("bc: mean {bc_mean:.2}, worst {bc_worst:.2}, {bc_envs:?}");
    println!(
        "ibc-inv, paper's phase 3: mean {paper_mean:.2}, worst {paper_worst:.2}, {paper_envs:?}, kept {}",
        paper_report["kept"]
    );
    println!(
        "ibc-inv, paper's phase 3, invariant encoder: mean {enc_mean:.2}, worst {enc_worst:.2}, {enc_envs:?}, kept {}, encoder reads {}",
        enc_report["kept"], enc_report["encoder_dims"]
    );
    let (inv_mean, inv_worst, inv_envs, inv_training, inv_report) = panel(MethodConfig::IbcInv(Box::new(inv)));
    println!(
        "ibc-inv: mean {inv_mean:.2}, worst {inv_worst:.2}, {inv_envs:?}, \
         training {inv_training:?}, encoder reads {}, accuracy {}",
        inv_report["encoder_dims"], inv_report["policy"]["train_accuracy"]
    );
    let dims: Vec<usize> = serde_json::from_value(enc_report["encoder_dims"].clone()).unwrap();
    assert!(
        dims.iter().all(|&d| d < 9),
        "the indicator (dim 9) is never read: {dims:?}"
    );
    assert_eq!(
        inv_report["encoder_dims"], enc_report["encoder_dims"],
        "one search, one answer"
    );
    // Measured (training envs 0 and 1; panel 2..=9):
    // - BC: -76.8, -78.0; panel mean -161.22, worst -311.20.
    // - ibc-inv with the paper's phase 3: -76.8, -78.8; -500.00 in every
    //   panel env. It keeps latents 1, 2, 3, but its phase-3 encoder reads
    //   every observation dim, so new mixings of the spurious dims move
    //   the latents it acts on.
    // - The same with the invariant encoder: -85.6, -84.2; panel mean
    //   -206.02, worst -500.00; the search gave it dims 1, 5 and the
    //   spurious 7.
    // - ibc-inv (that encoder, phase 3's policy plain BC on its outputs):
    //   -73.8, -80.0; panel mean -97.25, worst -188.80 (training accuracy
    //   0.898), the same encoder dims 1, 5, 7: the policy learns the
    //   input it is deployed on, and no penalty flattens it.
    // What is asserted: every learner solves its training environments;
    // the paper's phase 3 stays at the floor of the panel while BC does
    // not; the invariant encoder lifts it off the floor, and ibc-inv's own
    // policy (plain BC on the encoder's outputs) lifts it further, past
    // BC's.
    for (name, training) in [
        ("bc", &bc_training),
        ("paper's phase 3", &paper_training),
        ("invariant encoder", &enc_training),
        ("ibc-inv", &inv_training),
    ] {
        assert!(
            training.iter().all(|&r| r >= -120.0),
            "{name} in its training envs: {training:?}"
        );
    }
    assert!(bc_mean >= -250.0, "bc: {bc_envs:?}");
    assert!(paper_mean <= -450.0, "paper's phase 3: {paper_envs:?}");
    assert!(
        enc_mean >= -300.0 && enc_mean > paper_mean + 150.0,
        "invariant encoder: {enc_envs:?}"
    );
    assert!(
        inv_mean >= -150.0 && inv_mean > enc_mean + 50.0 && inv_mean > bc_mean,
        "ibc-inv: {inv_envs:?}"
    );
}
