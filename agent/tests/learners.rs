//! The offline learners on real demonstrations of the shipped experts:
//! BC clones CartPole, spurious dims confuse it in the unseen environment,
//! and CCIL's graph selection runs in an environment.
//!
//! Demonstrations come from the shipped CartPole expert, episode i reset
//! with seed 1000 + i (disjoint from the evaluation seeds 0..). Every
//! threshold below says where its number came from.

use ibc_agent::data::Demonstrations;
use ibc_agent::dataset::{Dataset, DemoMode};
use ibc_agent::envs::{CopycatConfig, EnvSpec, SpuriousConfig, Task};
use ibc_agent::experts::shipped;
use ibc_agent::methods::bc::BcConfig;
use ibc_agent::methods::ccil::{CcilConfig, GraphSelection, PolicyExecution};
use ibc_agent::policy::{EVAL_SEED, evaluate_parallel};
use ibc_agent::policy::{Method, PolicyCheckpoint};
use ibc_agent::train::{MethodConfig, demonstrations, train};

const DEMO_SEED: u64 = 1000;

fn cartpole_demos(env_indices: &[u32], trajectories: usize) -> Demonstrations {
    demos_in(&EnvSpec::new(Task::CartPole), env_indices, trajectories)
}

fn demos_in(family: &EnvSpec, env_indices: &[u32], trajectories: usize) -> Demonstrations {
    let mut expert = shipped::load(family.task).unwrap().policy();
    let datasets = demonstrations(
        family,
        env_indices,
        trajectories,
        DEMO_SEED,
        DemoMode::Shared,
        &mut expert,
    )
    .unwrap();
    let refs: Vec<&Dataset> = datasets.iter().collect();
    Demonstrations::from_datasets(&refs, Some(trajectories)).unwrap()
}

fn score(cp: &PolicyCheckpoint, env_index: Option<u32>, episodes: usize) -> f64 {
    let spec = cp.env_spec(env_index).unwrap();
    evaluate_parallel(&spec, &cp.policy(), episodes, EVAL_SEED)
        .unwrap()
        .mean
}

#[test]
fn bc_clones_the_cartpole_expert_from_ten_trajectories() {
    let demos = cartpole_demos(&[], 10);
    assert_eq!(demos.dim(), 4);
    assert_eq!(demos.len(), 5000, "the expert balances all 500 steps of every episode");
    let cp = train(
        &demos,
        &MethodConfig::Bc(BcConfig::default()),
        Some(&EnvSpec::new(Task::CartPole)),
        None,
        "test",
    )
    .unwrap();
    assert_eq!(cp.method, Method::Bc);
    // The bar BC must clear on plain CartPole (`docs/reproduce.md`): >= 475
    // with 10 expert trajectories (measured: 500.0
    // on seeds 0-49 with the default config and seed 0).
    let mean = score(&cp, None, 50);
    assert!(mean >= 475.0, "BC on plain CartPole scored {mean}");
}

#[test]
fn spurious_dims_confuse_bc_in_the_unseen_environment() {
    let demos = cartpole_demos(&[0, 1], 10);
    assert_eq!((demos.dim(), demos.env_indices()), (8, &[0u32, 1][..]));
    let cp = train(
        &demos,
        &MethodConfig::Bc(BcConfig::default()),
        Some(&EnvSpec::new(Task::CartPole).with_env_index(0)),
        None,
        "test",
    )
    .unwrap();
    // Measured with `ibc eval` (seed 0, 100 episodes): 500.00 ± 0 in both
    // training environments, 30.23 ± 14.04 in the unseen environment 3 —
    // the causal confusion this product exists to show.
    for e in [0, 1] {
        let mean = score(&cp, Some(e), 30);
        assert!(mean >= 475.0, "BC in training environment {e}: {mean}");
    }
    let unseen = score(&cp, Some(3), 30);
    assert!(unseen < 100.0, "BC in the unseen environment: {unseen}");
}

#[test]
fn ccil_selects_its_graph_in_the_named_environment() {
    let demos = cartpole_demos(&[0, 1], 10);
    let selection = PolicyExecution {
        episodes: 20,
        ..PolicyExecution::default()
    };
    let config = MethodConfig::Ccil(CcilConfig {
        selection: GraphSelection::PolicyExecution(selection),
        ..CcilConfig::default()
    });
    let env = EnvSpec::new(Task::CartPole).with_env_index(0);
    let cp = train(&demos, &config, Some(&env), Some(3), "test").unwrap();
    let sel = &cp.report["selection"];
    assert_eq!(sel["mode"], "policy_execution");
    assert_eq!(sel["env_index"], 3);
    assert_eq!(sel["episodes_used"], 20);
    let graph: Vec<bool> = serde_json::from_value(sel["graph"].clone()).unwrap();
    assert_eq!(graph.len(), 8);
    // Measured (seed 0): the graph keeps the four true dims and at most one
    // of the four nuisance dims, and scores 500 in every environment where
    // BC scores 30 in environment 3.
    assert!(graph[..4].iter().all(|&g| g), "true dims dropped: {graph:?}");
    assert!(graph[4..].iter().filter(|&&g| g).count() <= 1, "{graph:?}");
    let unseen = score(&cp, Some(3), 30);
    assert!(unseen >= 475.0, "CCIL in the unseen environment: {unseen}");
    // Without selection every dim is shown (the reference's input dropout).
    let none = MethodConfig::Ccil(CcilConfig {
        selection: GraphSelection::None,
        bc: BcConfig {
            updates: 200,
            ..BcConfig::default()
        },
        ..CcilConfig::default()
    });
    let cp = train(&demos, &none, Some(&env), Some(3), "test").unwrap();
    assert_eq!(cp.report["selection"]["mode"], "none");
    assert_eq!(cp.report["selection"]["episodes_used"], 0);
}

#[test]
fn a_trained_policy_survives_its_file() {
    let demos = cartpole_demos(&[0, 1], 2);
    let config = MethodConfig::BcIrm(BcConfig {
        updates: 300,
        ..BcConfig::irm()
    });
    let env = EnvSpec::new(Task::CartPole).with_env_index(0);
    let cp = train(&demos, &config, Some(&env), None, "test").unwrap();
    let back = PolicyCheckpoint::from_json(&cp.to_json().unwrap()).unwrap();
    assert_eq!(back, cp);
    let a = evaluate_parallel(&cp.env_spec(Some(3)).unwrap(), &cp.policy(), 5, 0).unwrap();
    let b = evaluate_parallel(&back.env_spec(Some(3)).unwrap(), &back.policy(), 5, 0).unwrap();
    assert_eq!(a, b);
    let stored: MethodConfig = serde_json::from_value(cp.config.clone()).unwrap();
    assert_eq!(stored, config, "the file carries the whole configuration");
}

/// de Haan et al.'s copycat case: x = [s, previous action, e]. With the
/// full CartPole state the previous action alone does not confuse BC
/// (measured: 500 in every environment, also when environment 3 reads 0 or
/// 3 in its place), so the test uses the shift where it does: the dim
/// copies the previous action in the training environments and reads -3 in
/// environment 3 (a broken "brake light").
#[test]
fn ccil_drops_the_previous_action_when_it_misleads() {
    let mut family = EnvSpec::new(Task::CartPole);
    family.spurious = SpuriousConfig {
        num_spurious: 0,
        copycat: Some(CopycatConfig {
            envs: Some(vec![0, 1]),
            fill: -3.0,
        }),
        ..SpuriousConfig::default()
    };
    let demos = demos_in(&family, &[0, 1], 10);
    assert_eq!(demos.dim(), 6, "4 true dims, the previous action, the indicator");
    let train_env = family.clone().with_env_index(0);
    let bc = train(
        &demos,
        &MethodConfig::default_for(Method::Bc),
        Some(&train_env),
        None,
        "test",
    )
    .unwrap();
    let ccil = train(
        &demos,
        &MethodConfig::default_for(Method::Ccil),
        Some(&train_env),
        Some(3),
        "test",
    )
    .unwrap();
    let graph: Vec<bool> = serde_json::from_value(ccil.report["selection"]["graph"].clone()).unwrap();
    // Measured with `ibc train --spurious` (demonstrations from seed 0)
    // over training seeds 0-3: the selection (20 episodes in environment 3)
    // dropped dim 4 for seeds 0, 1 and 2 and kept it for seed 3; BC scored
    // 452.9, 326.5, 116.7 and 213.8 in environment 3 and 500 in training.
    // Here (demonstrations from seed 1000, training seed 0) the selection
    // drops it too, and keeps the true dims.
    assert!(!graph[4], "the previous-action dim was kept: {graph:?}");
    assert!(graph[..4].iter().all(|&g| g), "true dims dropped: {graph:?}");
    let ccil_unseen = score(&ccil, Some(3), 30);
    assert!(ccil_unseen >= 475.0, "CCIL in environment 3: {ccil_unseen}");
    // BC's drop depends on the demonstrations: with these it scores 500 on
    // seeds 0-29 of environment 3 (with those of seed 0, 452.9 on 0-49), so
    // the test asserts only that CCIL does not do worse.
    let bc_unseen = score(&bc, Some(3), 30);
    assert!(
        ccil_unseen >= bc_unseen,
        "CCIL {ccil_unseen} < BC {bc_unseen} in environment 3"
    );
}

/// A NaN observation in a dataset is an error naming the dataset, episode
/// and step, before any training (minari stores NaN faithfully).
#[test]
fn non_finite_observations_are_refused_with_their_place() {
    use ibc_agent::dataset::Episode;
    let mut expert = shipped::load(Task::CartPole).unwrap().policy();
    let family = EnvSpec::new(Task::CartPole);
    let datasets = demonstrations(&family, &[0, 1], 2, DEMO_SEED, DemoMode::Shared, &mut expert).unwrap();
    let ds = &datasets[1];
    let eps: Vec<Episode> = ds
        .episodes()
        .iter()
        .enumerate()
        .map(|(i, ep)| {
            let mut obs = ep.observations().to_vec();
            if i == 1 {
                obs[7 * ep.obs_dim() + 2] = f32::NAN;
            }
            Episode::new(
                ep.id(),
                ep.seed(),
                ep.obs_dim(),
                obs,
                ep.actions().clone(),
                ep.rewards().to_vec(),
                ep.terminations().to_vec(),
                ep.truncations().to_vec(),
            )
            .unwrap()
        })
        .collect();
    let bad = Dataset::new(ds.metadata().clone(), eps).unwrap();
    let err = Demonstrations::from_datasets(&[&datasets[0], &bad], Some(2))
        .unwrap_err()
        .to_string();
    let id = ds.id();
    assert!(
        err.contains(&format!("{id}: episode 1, step 7: observation dim 2 is NaN")),
        "{err}"
    );
    // One trajectory does not read episode 1: no error.
    Demonstrations::from_datasets(&[&datasets[0], &bad], Some(1)).unwrap();
}

/// Stops after `after` updates of any stage, counting them.
struct StopAfter {
    after: u64,
    done: std::sync::atomic::AtomicU64,
}

impl ibc_agent::progress::Progress for StopAfter {
    fn begin(&self, _stage: &str, _total: u64) {}
    fn advance(&self, n: u64) {
        self.done.fetch_add(n, std::sync::atomic::Ordering::Relaxed);
    }
    fn interrupted(&self) -> bool {
        self.done.load(std::sync::atomic::Ordering::Relaxed) >= self.after
    }
}

/// A sink that asks to stop ends every learner at its next update, with
/// no policy: BC at once, IBC in its first phase, CCIL during its
/// selection episodes (after all of its policy's updates).
#[test]
fn every_learner_stops_when_its_progress_sink_asks() {
    let demos = cartpole_demos(&[0, 1], 1);
    let env = EnvSpec::new(Task::CartPole).with_env_index(0);
    let mut ccil = CcilConfig::default();
    ccil.bc.updates = 50;
    for (config, after, expected) in [
        (MethodConfig::default_for(Method::Bc), 7, 7),
        (MethodConfig::default_for(Method::BcIrm), 3, 3),
        (MethodConfig::default_for(Method::Ibc), 5, 5),
        (MethodConfig::Ccil(ccil), 52, 52),
    ] {
        let sink = StopAfter {
            after,
            done: Default::default(),
        };
        let result = ibc_agent::methods::train_with_progress(&demos, &config, Some(&env), Some(3), "tests", &sink);
        assert!(
            matches!(result, Err(ibc_agent::methods::LearnError::Interrupted)),
            "{}: {result:?}",
            config.method()
        );
        assert_eq!(sink.done.into_inner(), expected, "{}", config.method());
    }
}

/// CartPole demonstrations in environments 0 and 1, each its own episodes
/// (the panel protocol's mode).
fn distinct_cartpole_demos(trajectories: usize) -> Demonstrations {
    let family = EnvSpec::new(Task::CartPole);
    let mut expert = shipped::load(Task::CartPole).unwrap().policy();
    let datasets = demonstrations(
        &family,
        &[0, 1],
        trajectories,
        DEMO_SEED,
        DemoMode::Distinct,
        &mut expert,
    )
    .unwrap();
    let refs: Vec<&Dataset> = datasets.iter().collect();
    Demonstrations::from_datasets(&refs, Some(trajectories)).unwrap()
}

/// ICP on CartPole with distinct demonstrations: the true state's dims are
/// an invariant set, the chosen dims hold the pole's angle and angular
/// velocity (dims 2 and 3, which the expert's action depends on most), and
/// the policy file round-trips with the dims it reads.
#[test]
fn icp_keeps_an_invariant_set_with_the_poles_dims_and_its_file_round_trips() {
    let family = EnvSpec::new(Task::CartPole);
    let demos = distinct_cartpole_demos(5);
    let mut config = MethodConfig::default_for(Method::Icp);
    config.set_updates(300);
    let cp = train(&demos, &config, Some(&family.clone().with_env_index(0)), None, "tests").unwrap();
    let report: ibc_agent::methods::icp::IcpReport = serde_json::from_value(cp.report.clone()).unwrap();
    // Candidates: the 7 dims but the indicator (dim 7), all 128 subsets.
    assert_eq!(report.candidate_dims, (0..7).collect::<Vec<usize>>());
    assert_eq!(report.candidates.len(), 128);
    let truth = report.candidates.iter().find(|c| c.dims == [0, 1, 2, 3]).unwrap();
    assert!(truth.accepted, "{truth:?}");
    assert!(
        !report.fallback && report.dims.contains(&2) && report.dims.contains(&3),
        "{:?}",
        report.dims
    );
    let ibc_agent::policy::PolicyInput::Select { dims } = &cp.input else {
        panic!("ICP reads selected dims, got {:?}", cp.input);
    };
    assert_eq!(dims, &report.dims);
    let back = PolicyCheckpoint::from_json(&cp.to_json().unwrap()).unwrap();
    assert_eq!(back, cp);
}

/// Score regression of ICP against BC on the same demonstrations (CartPole,
/// N = 5, distinct demonstrations, 2,000 updates each), scored in unseen
/// environments 2..=9 (5 episodes each, seeds 0..5): the panel mean and
/// the worst environment of each. The thresholds come from the run
/// measured when ICP landed (printed by this test), with room below it.
#[test]
fn icp_score_regression_on_a_small_cartpole_panel() {
    let family = EnvSpec::new(Task::CartPole);
    let demos = distinct_cartpole_demos(5);
    let env = family.with_env_index(0);
    let panel = |method: Method| -> (f64, f64, Vec<f64>) {
        let mut config = MethodConfig::default_for(method);
        config.set_updates(2_000);
        let cp = train(&demos, &config, Some(&env), None, "tests").unwrap();
        let means: Vec<f64> = (2..=9).map(|e| score(&cp, Some(e), 5)).collect();
        let mean = means.iter().sum::<f64>() / means.len() as f64;
        let worst = means.iter().copied().fold(f64::INFINITY, f64::min);
        (mean, worst, means)
    };
    let (bc_mean, bc_worst, bc_envs) = panel(Method::Bc);
    let (icp_mean, icp_worst, icp_envs) = panel(Method::Icp);
    println!("bc: mean {bc_mean:.2}, worst {bc_worst:.2}, {bc_envs:?}");
    println!("icp: mean {icp_mean:.2}, worst {icp_worst:.2}, {icp_envs:?}");
    // Measured: ICP 500.00 in all eight environments; BC 211.50 (38.6, 42.6,
    // 87.8, 500, 500, 13.6, 9.4, 500), worst 9.40.
    assert!(icp_mean >= 450.0 && icp_worst >= 400.0, "icp: {icp_envs:?}");
    assert!(bc_worst < 100.0, "bc: {bc_envs:?}");
    assert!(icp_mean > bc_mean + 150.0, "icp {icp_mean} against bc {bc_mean}");
}

/// V-REx and DomainBed's schedule through the one entry point: the
/// configuration and the training-domain validation land in the policy
/// file, which round-trips; a penalty of the other method is refused
/// before any work.
#[test]
fn vrex_and_the_domainbed_schedule_train_select_and_round_trip() {
    use ibc_agent::methods::bc::{GridSelection, IrmConfig, PenaltyKind};
    let demos = distinct_cartpole_demos(2);
    let env = EnvSpec::new(Task::CartPole).with_env_index(0);
    let mut config = MethodConfig::default_for(Method::Vrex);
    config.set_updates(120);
    *config.irm_mut().unwrap() = IrmConfig {
        anneal_updates: 40,
        selection: Some(Box::new(GridSelection {
            penalty_weights: vec![1.0, 1e2],
            anneal_updates: vec![40, 80],
            holdout: 0.2,
        })),
        ..IrmConfig::domainbed(PenaltyKind::Vrex)
    };
    let cp = train(&demos, &config, Some(&env), None, "tests").unwrap();
    assert_eq!(cp.method, Method::Vrex);
    assert_eq!(cp.config["config"]["irm"]["kind"], "vrex");
    assert_eq!(cp.config["config"]["irm"]["schedule"], "domainbed");
    let grid = &cp.report["selection"];
    assert_eq!(grid["points"].as_array().unwrap().len(), 4);
    let chosen = &grid["points"][grid["chosen"].as_u64().unwrap() as usize];
    let accs = chosen["held_out_accuracy"].as_array().unwrap();
    assert_eq!(accs.len(), 2, "one held-out accuracy per training environment");
    assert!(accs.iter().all(|a| (0.0..=1.0).contains(&a.as_f64().unwrap())));
    let back = PolicyCheckpoint::from_json(&cp.to_json().unwrap()).unwrap();
    assert_eq!(back, cp);
    // The stored configuration trains the same network again.
    let again: MethodConfig = serde_json::from_value(cp.config.clone()).unwrap();
    assert_eq!(again, config);

    let mut wrong = MethodConfig::default_for(Method::BcIrm);
    wrong.irm_mut().unwrap().kind = PenaltyKind::Vrex;
    let err = train(&demos, &wrong, Some(&env), None, "tests").unwrap_err();
    assert!(err.to_string().contains("--method vrex"), "{err}");
    let err = MethodConfig::from_json_fields(Method::Vrex, serde_json::json!({"irm": {"kind": "irmv1"}})).unwrap_err();
    assert!(err.to_string().contains("V-REx"), "{err}");
}
