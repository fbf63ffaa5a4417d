//! A cell of a plan opened to an outside method (`experiments::benchmark`):
//! its demonstrations are the sweep's, and scoring a policy through the
//! batched interface gives the sweep's own numbers for that policy.

use std::path::PathBuf;

use ibc_agent::data::{Dataset, Demonstrations};
use ibc_agent::envs::{Action, EnvError, Task};
use ibc_agent::experiments::benchmark::{Cell, CellOptions};
use ibc_agent::experiments::{
    EnvRole, JobPolicy, MAX_SEED, Profile, Protocol, ReproduceError, SweepOptions, distinct_demo_seed, run_sweep,
};
use ibc_agent::methods::train;
use ibc_agent::policy::Policy;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ibc-benchmark-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The error type of an outside policy: the environment's, the cell's, or
/// its own.
#[derive(Debug)]
#[allow(dead_code)] // The payloads show in failure messages.
enum OutsideError {
    Env(EnvError),
    Cell(ReproduceError),
    Policy(String),
}

impl From<EnvError> for OutsideError {
    fn from(e: EnvError) -> Self {
        OutsideError::Env(e)
    }
}

impl From<ReproduceError> for OutsideError {
    fn from(e: ReproduceError) -> Self {
        OutsideError::Cell(e)
    }
}

#[test]
fn a_panel_cell_trains_on_the_sweeps_distinct_demonstrations() {
    let cell = Cell::new(CellOptions::new(Task::CartPole, Protocol::Panel, Profile::Quick, 3, 2)).unwrap();
    assert_eq!(cell.job.env.train_envs, [0, 1]);
    assert_eq!(cell.job.env.unseen_envs, (2..=21).collect::<Vec<u32>>());
    // The quick profile's panel evaluation: 10 episodes per environment.
    assert_eq!(cell.job.eval_episodes, 10);
    let datasets = cell.demonstrations().unwrap();
    assert_eq!(datasets.len(), 2);
    for (position, ds) in datasets.iter().enumerate() {
        let seeds: Vec<Option<u64>> = ds.episodes().iter().map(|e| e.seed()).collect();
        let first = distinct_demo_seed(2, position);
        assert_eq!(seeds, [Some(first), Some(first + 1), Some(first + 2)]);
    }
    let targets = cell.targets();
    assert_eq!(targets.len(), 22);
    assert_eq!(targets[..2], [(0, EnvRole::Training), (1, EnvRole::Training)]);
    assert!(targets[2..].iter().all(|(_, role)| *role == EnvRole::Unseen));
}

/// BC trained on a paper cell's demonstrations with the cell job's own
/// configuration is the sweep's run: scored through the batched interface
/// (as a Python callable is) and natively, it gets exactly the sweep's
/// returns in every environment.
#[test]
fn scoring_through_the_batched_interface_gives_the_sweeps_numbers() {
    let cell = Cell::new(CellOptions::new(Task::CartPole, Protocol::Paper, Profile::Quick, 2, 1)).unwrap();
    let JobPolicy::Learner { config, .. } = &cell.job.policy else {
        panic!("the cell's job is a learner's");
    };
    let datasets = cell.demonstrations().unwrap();
    let refs: Vec<&Dataset> = datasets.iter().collect();
    let demos = Demonstrations::from_datasets(&refs, Some(2)).unwrap();
    let checkpoint = train(
        &demos,
        config,
        Some(&cell.env_spec()),
        cell.job.env.selection_env,
        "tests",
    )
    .unwrap();

    let out = temp_dir("sweep");
    let sweep = SweepOptions {
        out: out.clone(),
        threads: Some(2),
        command: "tests/benchmark.rs".into(),
    };
    let jobs = [
        cell.reference_jobs[0].clone(),
        cell.reference_jobs[1].clone(),
        cell.job.clone(),
    ];
    let report = run_sweep(&jobs, &sweep).unwrap();
    let record = report.records.iter().find(|r| r.job == cell.job).unwrap();

    let mut policy = checkpoint.policy();
    let batched = cell
        .score::<OutsideError, _>(|obs, rows, actions| {
            let dim = obs.len() / rows;
            for (a, row) in actions.iter_mut().zip(obs.chunks_exact(dim)) {
                *a = match policy.act(row) {
                    Action::Discrete(a) => a,
                    Action::Continuous(_) => return Err(OutsideError::Policy("continuous".into())),
                };
            }
            Ok(())
        })
        .unwrap();
    let native = cell.score_learned(&checkpoint.policy()).unwrap();
    assert_eq!(batched, native);
    assert_eq!(batched.envs.len(), record.outcome.scores.len());
    for (ours, sweeps) in batched.envs.iter().zip(&record.outcome.scores) {
        assert_eq!(Some(ours.env_index), sweeps.env_index);
        assert_eq!(ours.role, sweeps.role);
        assert_eq!(ours.returns, sweeps.returns);
    }
    // The paper's protocol has one unseen environment: the "panel" is env 3.
    assert_eq!(batched.unseen_envs, [3]);
    assert_eq!(batched.panel.worst.env_index, 3);
    let env3 = &batched.envs[2];
    assert_eq!(batched.panel.mean, env3.mean);
    // The normalization is the sweep's references.
    let refs = ibc_agent::experiments::aggregate::references(&report.records, Task::CartPole).unwrap();
    assert_eq!(
        (batched.references.expert, batched.references.random),
        (refs.expert, refs.random)
    );
    assert_eq!(env3.normalized, refs.normalize(env3.mean));
    let _ = std::fs::remove_dir_all(out);
}

#[test]
fn an_outside_policys_error_stops_the_scoring_and_comes_back() {
    let cell = Cell::new(CellOptions::new(Task::Acrobot, Protocol::Paper, Profile::Quick, 1, 0)).unwrap();
    let mut calls = 0;
    let err = cell
        .score::<OutsideError, _>(|_, _, _| {
            calls += 1;
            Err(OutsideError::Policy("boom".into()))
        })
        .unwrap_err();
    assert!(matches!(err, OutsideError::Policy(ref m) if m == "boom"), "{err:?}");
    assert_eq!(calls, 1);
    let err = cell
        .score::<OutsideError, _>(|_, _, actions| {
            actions.fill(7);
            Ok(())
        })
        .unwrap_err();
    assert!(
        matches!(err, OutsideError::Env(EnvError::InvalidAction { .. })),
        "{err:?}"
    );
}

#[test]
fn cells_the_plans_do_not_have_are_refused() {
    let bad = |options: CellOptions| Cell::new(options).unwrap_err().to_string();
    let mut panel_on_paper = CellOptions::new(Task::CartPole, Protocol::Paper, Profile::Quick, 5, 0);
    panel_on_paper.panel = Some(vec![4, 5]);
    assert!(bad(panel_on_paper).contains("panel"));
    let continuous = CellOptions::new(Task::LunarLanderContinuous, Protocol::Paper, Profile::Quick, 5, 0);
    assert!(bad(continuous).contains("shipped expert"));
    let seed = CellOptions::new(Task::CartPole, Protocol::Panel, Profile::Full, 5, MAX_SEED + 1);
    assert!(bad(seed).contains("seed"));
    let no_data = CellOptions::new(Task::CartPole, Protocol::Panel, Profile::Full, 0, 0);
    assert!(bad(no_data).contains("N must be"));
    let mut k = CellOptions::new(Task::Acrobot, Protocol::Panel, Profile::Quick, 5, 0);
    k.train_envs = Some(17);
    assert!(bad(k).contains("training environments"));
}
