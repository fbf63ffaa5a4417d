//! The panel protocol of `ibc reproduce`: its plan (panel, training
//! environments, distinct demonstrations, the study over the number of
//! training environments) and its checks, the paper protocol's plan left as
//! it was, a CI-sized panel sweep (every run scored in every panel
//! environment, CCIL selecting in each, the same per-environment scores
//! whatever the thread count), and the summary and figures it writes.

use std::collections::BTreeSet;
use std::path::PathBuf;

use ibc_agent::data::DemoMode;
use ibc_agent::envs::Task;
use ibc_agent::envs::spurious::{EntangleConfig, entangle_matrix};
use ibc_agent::experiments::aggregate::{self, PanelStat};
use ibc_agent::experiments::hash::{canonical_json, fnv1a64};
use ibc_agent::experiments::report::write_outputs;
use ibc_agent::experiments::{
    DEFAULT_PANEL, ENTANGLED_STUDY, EnvRole, EnvScore, EnvSettings, IBC_PHASES, IBC_PHASES_STUDY,
    INVARIANT_ENCODER_SERIES, Job, JobOutcome, JobPolicy, JobRecord, LATENT_ENCODER_SERIES,
    LUNAR_LANDER_PHASES_TRAJECTORIES, MAX_TRAIN_ENVS, PAPER_PHASE_3_SERIES, PlanError, PlanOptions, Profile, Protocol,
    SweepOptions, TRAIN_ENVS_STUDY, Timings, distinct_demo_seed, extra_train_envs, job_demonstrations, method_config,
    plan, run_sweep,
};
use ibc_agent::methods::MethodConfig;
use ibc_agent::methods::ibc::{Discovery, EncoderInputs, IbcConfig, PolicyTrainedOn};
use ibc_agent::policy::{Method, SOLVED_SHARE_AT};

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ibc-panel-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The paper protocol's plans, digested without the three fingerprints
/// (`expert`, `dynamics`, `learner`: the shipped expert files, the
/// simulated worlds and the learners' arithmetic, which change
/// legitimately with a retrained expert, a physics change or a faster
/// learner): every job's canonical JSON in plan order, FNV-1a 64.
fn paper_plan_digest(profile: Profile) -> String {
    let jobs = plan(&PlanOptions::new(profile)).unwrap();
    let mut text = String::new();
    for job in &jobs {
        let mut value = job.to_value().unwrap();
        let object = value.as_object_mut().unwrap();
        object.remove("expert");
        object.remove("dynamics");
        object.remove("learner");
        text.push_str(&canonical_json(&value));
        text.push('\n');
    }
    format!("{:016x} {}", fnv1a64(text.as_bytes()), jobs.len())
}

#[test]
fn the_paper_protocol_plan_is_unchanged() {
    // Recorded when the panel protocol was added, whose build plans the
    // paper's jobs as before: every one of the 1,346 job hashes of its full
    // plan is a hash of docs/reproduce-full/results.csv, written by the
    // build before it. The digest covers the jobs, their order and every
    // field but the fingerprints.
    assert_eq!(paper_plan_digest(Profile::Full), "7d002590132f21a1 1346");
    assert_eq!(paper_plan_digest(Profile::Quick), "f3adf6e71da07b4f 110");
    // The paper's jobs carry none of the panel protocol's fields.
    for job in plan(&PlanOptions::new(Profile::Quick)).unwrap() {
        let text = job.to_value().unwrap().to_string();
        assert!(
            !text.contains("demos") && !text.contains("select_in_eval_env"),
            "{text}"
        );
    }
}

#[test]
fn the_panel_plan_scores_every_learner_on_the_whole_panel() {
    let paper = plan(&PlanOptions::new(Profile::Quick)).unwrap();
    let panel = plan(&PlanOptions::with_protocol(Profile::Quick, Protocol::Panel)).unwrap();
    let settings = Profile::Quick.settings();
    let default_panel: Vec<u32> = DEFAULT_PANEL.collect();
    assert_eq!(default_panel.len(), 20);
    for job in &panel {
        match (&job.policy, &job.study) {
            // References and the oracle act on the plain task: the paper's jobs.
            (JobPolicy::Expert | JobPolicy::Random, _) | (JobPolicy::Learner { plain: true, .. }, _) => {
                assert!(paper.contains(job), "{}", job.describe());
            }
            (JobPolicy::Learner { .. }, None) => {
                assert_eq!(job.env, EnvSettings::panel(job.task, vec![0, 1], default_panel.clone()));
                assert_eq!(job.env.demos, DemoMode::Distinct);
                assert!(job.env.select_in_eval_env && job.env.selection_env.is_none());
                assert_eq!(job.eval_episodes, settings.panel_episodes);
                assert!(job.validate().is_ok());
            }
            (JobPolicy::Learner { .. }, Some(study)) if study.name == IBC_PHASES_STUDY => {
                assert_eq!(job.env, EnvSettings::panel(job.task, vec![0, 1], default_panel.clone()));
                // LunarLander at an N of the main series where BC on the
                // plain task is near the expert.
                let n = match job.task {
                    Task::LunarLander => LUNAR_LANDER_PHASES_TRAJECTORIES,
                    _ => settings.ablation_trajectories,
                };
                assert_eq!(job.trajectories, n);
                let (_, label) = IBC_PHASES.iter().find(|(v, _)| *v == study.value).unwrap();
                assert_eq!(job.label, *label);
                let JobPolicy::Learner {
                    config: MethodConfig::Ibc(c),
                    ..
                } = &job.policy
                else {
                    panic!("the phases study runs IBC, got {}", job.describe())
                };
                // Each variant replaces exactly one phase's output.
                let replaced = [
                    c.discovery == Discovery::Oracle,
                    c.policy.irm.is_none(),
                    c.encoder_dims == Some((0..job.task.obs_dim()).collect()),
                ];
                let expected: Vec<bool> = (1..=3).map(|v| v as f64 == study.value).collect();
                assert_eq!(replaced.to_vec(), expected, "{}", job.describe());
            }
            (JobPolicy::Learner { .. }, Some(study)) => {
                assert!(study.name == TRAIN_ENVS_STUDY || study.name == ENTANGLED_STUDY);
                assert!(matches!(job.task, Task::CartPole | Task::Acrobot));
                let k = study.value as usize;
                assert_eq!(job.env.train_envs, extra_train_envs(&default_panel, k).unwrap());
                assert_eq!(job.env.train_envs.len(), k);
                assert!(job.env.train_envs.iter().all(|e| !default_panel.contains(e)));
                assert_eq!(
                    job.label,
                    format!("{}/{}-{k}", job.label.split('/').next().unwrap(), study.name)
                );
                // Entangled exactly in its study, with the job's seed as
                // the matrix's; otherwise the environments of the study over K.
                let entangle = job.env.family.spurious.entangle;
                if study.name == ENTANGLED_STUDY {
                    assert_eq!(entangle, Some(EntangleConfig { seed: job.seed }));
                    let mut plain = job.env.clone();
                    plain.family.spurious.entangle = None;
                    assert_eq!(
                        plain,
                        EnvSettings::panel(job.task, job.env.train_envs.clone(), default_panel.clone())
                    );
                } else {
                    assert_eq!(entangle, None);
                }
            }
        }
    }
    // The main series: every method, N and seed of the profile.
    for (task, ns) in &settings.trajectories {
        for label in ["bc", "bc-irm", "ccil", "ibc"] {
            let runs = panel
                .iter()
                .filter(|j| j.task == *task && j.label == label && j.study.is_none())
                .count();
            assert_eq!(runs, ns.len() * settings.seeds.len(), "{task:?} {label}");
        }
    }
    // The studies: BC and IBC, every count, every seed, CartPole and
    // Acrobot; IBC's four phase variants, every seed, every task.
    let count = |name: &str| {
        panel
            .iter()
            .filter(|j| j.study.as_ref().is_some_and(|s| s.name == name))
            .count()
    };
    assert_eq!(
        count(TRAIN_ENVS_STUDY),
        2 * 2 * settings.train_env_counts.len() * settings.seeds.len()
    );
    assert_eq!(count(IBC_PHASES_STUDY), 3 * IBC_PHASES.len() * settings.seeds.len());
    // The entangled study: the study over K's series (BC, IBC) and the other
    // learners of the main series (BC+IRMv1, CCIL), on the same cells.
    assert_eq!(count(ENTANGLED_STUDY), 2 * count(TRAIN_ENVS_STUDY));
    for label in ["bc", "bc-irm", "ccil", "ibc"] {
        let entangled = panel
            .iter()
            .filter(|j| j.label.starts_with(&format!("{label}/entangled-")))
            .count();
        assert_eq!(
            entangled,
            2 * settings.train_env_counts.len() * settings.seeds.len(),
            "{label}"
        );
    }
    assert_eq!(
        panel.iter().filter(|j| j.study.is_some()).count(),
        count(TRAIN_ENVS_STUDY) + count(ENTANGLED_STUDY) + count(IBC_PHASES_STUDY)
    );
    // Outside the entangled study, no job is entangled.
    assert!(panel.iter().all(|j| {
        j.env.family.spurious.entangle.is_none() || j.study.as_ref().is_some_and(|s| s.name == ENTANGLED_STUDY)
    }));
    // Every job once.
    let hashes: BTreeSet<String> = panel.iter().map(|j| j.hash().unwrap()).collect();
    assert_eq!(hashes.len(), panel.len());
    // The study's point at the main series' K is the main run (one run hash).
    let main = panel
        .iter()
        .find(|j| j.task == Task::CartPole && j.label == "bc" && j.trajectories == 5 && j.seed == 0)
        .unwrap();
    let k2 = panel
        .iter()
        .find(|j| j.label == "bc/train-envs-2" && j.task == Task::CartPole && j.seed == 0);
    assert_eq!(k2.unwrap().run_hash().unwrap(), main.run_hash().unwrap());
    // The phases study's IBC is the main series' IBC at that N.
    for (task, n) in [
        (Task::Acrobot, 5),
        (Task::LunarLander, LUNAR_LANDER_PHASES_TRAJECTORIES),
    ] {
        let ibc = |label: &str| {
            panel
                .iter()
                .find(|j| j.task == task && j.label == label && j.trajectories == n && j.seed == 1)
                .unwrap()
                .run_hash()
                .unwrap()
        };
        assert_eq!(ibc("ibc/phases-ibc"), ibc("ibc"));
        assert_ne!(ibc("ibc/oracle-parents"), ibc("ibc"));
    }
}

#[test]
fn extra_training_environments_stay_out_of_the_panel() {
    let panel: Vec<u32> = DEFAULT_PANEL.collect();
    assert_eq!(extra_train_envs(&panel, 2).unwrap(), [0, 1]);
    assert_eq!(extra_train_envs(&panel, 5).unwrap(), [0, 1, 22, 23, 24]);
    assert_eq!(extra_train_envs(&[2, 4], 4).unwrap(), [0, 1, 3, 5]);
    for k in [0, 1, MAX_TRAIN_ENVS + 1] {
        assert_eq!(extra_train_envs(&panel, k), Err(PlanError::TrainEnvs(k)));
    }
}

#[test]
fn bad_panel_options_are_refused_before_any_work() {
    let with = |f: &dyn Fn(&mut PlanOptions)| {
        let mut options = PlanOptions::with_protocol(Profile::Quick, Protocol::Panel);
        f(&mut options);
        plan(&options)
    };
    assert_eq!(with(&|o| o.panel = Some(vec![])), Err(PlanError::EmptyPanel));
    assert_eq!(
        with(&|o| o.panel = Some(vec![2, 1, 3])),
        Err(PlanError::PanelEnvBelowTwo(1))
    );
    assert_eq!(
        with(&|o| o.panel = Some(vec![2, 3, 2])),
        Err(PlanError::DuplicatePanelEnv(2))
    );
    assert_eq!(with(&|o| o.train_envs = Some(1)), Err(PlanError::TrainEnvs(1)));
    assert_eq!(with(&|o| o.train_envs = Some(0)), Err(PlanError::TrainEnvs(0)));
    assert!(with(&|o| o.train_envs = Some(3)).is_ok());
    let mut paper = PlanOptions::new(Profile::Quick);
    paper.panel = Some(vec![2, 3]);
    assert!(matches!(plan(&paper), Err(PlanError::NotPanel(_))));
    paper.panel = None;
    paper.train_envs = Some(3);
    assert!(matches!(plan(&paper), Err(PlanError::NotPanel(_))));
    // A hand-made job whose training and unseen environments overlap.
    let mut job = plan(&PlanOptions::with_protocol(Profile::Quick, Protocol::Panel))
        .unwrap()
        .into_iter()
        .find(|j| j.label == "bc")
        .unwrap();
    job.env.unseen_envs.push(1);
    let err = job.validate().unwrap_err().to_string();
    assert!(err.contains("both a training and an unseen environment"), "{err}");
}

#[test]
fn distinct_demonstration_seeds_never_overlap() {
    // Each (seed, position) has its own block of 1,000 seeds above the
    // shared demonstrations (100,000 + 1,000 s < 1,000,000) and the
    // selection seeds (1,000,000 and up).
    let mut starts = BTreeSet::new();
    for seed in [0, 1, 2, 899] {
        for position in 0..MAX_TRAIN_ENVS {
            let s = distinct_demo_seed(seed, position);
            assert!(s >= 10_000_000 && s + 1_000 <= 25_000_000);
            assert!(starts.insert(s));
        }
    }
    let sorted: Vec<u64> = starts.into_iter().collect();
    assert!(sorted.windows(2).all(|w| w[1] - w[0] >= 1_000));
}

fn score(env_index: u32, role: EnvRole, mean: f64) -> EnvScore {
    EnvScore {
        env_index: Some(env_index),
        role,
        mean,
        std: 0.0,
        returns: vec![mean],
        graph: None,
    }
}

fn record(job: Job, scores: Vec<EnvScore>) -> JobRecord {
    JobRecord {
        hash: job.hash().unwrap(),
        job,
        outcome: JobOutcome {
            scores,
            train: serde_json::Value::Null,
            timings: Timings {
                train_seconds: 0.0,
                eval_seconds: 0.0,
            },
            same_run_as: None,
        },
    }
}

#[test]
fn panel_aggregates_match_hand_computed_values() {
    // Expert 500, random 20: normalized 0.9 is a return of 452.
    let reference = |policy, mean: f64| {
        let job = Job::reference(Task::CartPole, policy, 1);
        let mut r = record(job, vec![]);
        r.outcome.scores = vec![EnvScore {
            env_index: None,
            ..score(0, EnvRole::Plain, mean)
        }];
        r
    };
    let panel = vec![2, 3, 4, 5];
    let run = |seed, means: [f64; 4]| {
        let env = EnvSettings::panel(Task::CartPole, vec![0, 1], panel.clone());
        let job = Job::learner_in(env, "bc", method_config(Method::Bc, Some(1)), false, 5, seed, 1);
        let mut scores = vec![score(0, EnvRole::Training, 500.0), score(1, EnvRole::Training, 500.0)];
        scores.extend(panel.iter().zip(means).map(|(&e, m)| score(e, EnvRole::Unseen, m)));
        record(job, scores)
    };
    let records = vec![
        reference(JobPolicy::Expert, 500.0),
        reference(JobPolicy::Random, 20.0),
        run(0, [500.0, 100.0, 452.0, 300.0]),
        run(1, [451.0, 200.0, 500.0, 500.0]),
    ];
    let refs = aggregate::references(&records, Task::CartPole).unwrap();
    let one = |r: &JobRecord, stat| aggregate::panel_stat(r, stat, Some(&refs)).unwrap();
    // Seed 0: mean 338, worst 100 (env 3), 2 of 4 at >= 452.
    assert_eq!(one(&records[2], PanelStat::Mean), 338.0);
    assert_eq!(one(&records[2], PanelStat::Worst), 100.0);
    assert_eq!(one(&records[2], PanelStat::SolvedShare), 0.5);
    assert_eq!(one(&records[2], PanelStat::Env(3)), 100.0);
    assert_eq!(aggregate::panel_stat(&records[2], PanelStat::Env(9), Some(&refs)), None);
    // Seed 1: 451 is just below 0.9 (0.8979...): 2 of 4.
    assert_eq!(one(&records[3], PanelStat::SolvedShare), 0.5);
    assert_eq!(one(&records[3], PanelStat::Mean), 412.75);
    const { assert!(SOLVED_SHARE_AT == 0.9) };
    // Over seeds: mean ± std (ddof 0).
    let key = aggregate::SeriesKey {
        task: Task::CartPole,
        label: "bc",
        role: EnvRole::Unseen,
        study: None,
    };
    let worst = aggregate::panel_series(&records, &key, PanelStat::Worst, Some(&refs));
    assert_eq!(
        (worst[0].x, worst[0].mean, worst[0].std, worst[0].runs),
        (5.0, 150.0, 50.0, 2)
    );
    let mean = aggregate::series(&records, &key);
    assert_eq!(mean[0].mean, (338.0 + 412.75) / 2.0);
    assert_eq!(
        aggregate::per_env_means(&records, Task::CartPole, "bc", 5),
        [(2, 475.5), (3, 150.0), (4, 476.0), (5, 400.0)]
    );
    assert!(aggregate::is_panel(&records, Task::CartPole));
}

/// A CI-sized panel sweep: BC and CCIL on CartPole, N = 2, a panel of
/// three environments; the same scores with 1 and 2 threads and the same
/// per-environment scores as the paper protocol's job scored in one of
/// them alone; CCIL's graph selected in every scored environment.
#[test]
fn a_panel_sweep_scores_each_environment_as_alone_and_writes_its_summary() {
    let mut options = PlanOptions::with_protocol(Profile::Quick, Protocol::Panel);
    options.tasks = vec![Task::CartPole];
    options.methods = vec![Method::Bc, Method::Ccil];
    options.oracle = false;
    options.ablations = false;
    options.seeds = Some(vec![0]);
    options.trajectories = Some(vec![2]);
    options.updates = Some(200);
    options.eval_episodes = Some(3);
    options.panel = Some(vec![3, 4, 7]);
    let jobs = plan(&options).unwrap();
    assert_eq!(jobs.len(), 4);
    let run = |threads, name| {
        let out = temp_dir(name);
        let sweep = SweepOptions {
            out: out.clone(),
            threads: Some(threads),
            command: "tests/panel.rs".into(),
        };
        (run_sweep(&jobs, &sweep).unwrap(), out)
    };
    let (one, out) = run(1, "t1");
    let (two, out2) = run(2, "t2");
    let returns = |r: &JobRecord| -> Vec<(Option<u32>, Vec<f64>)> {
        r.outcome
            .scores
            .iter()
            .map(|s| (s.env_index, s.returns.clone()))
            .collect()
    };
    for (a, b) in one.records.iter().zip(&two.records) {
        assert_eq!(returns(a), returns(b), "{}", a.job.describe());
    }
    for r in one
        .records
        .iter()
        .filter(|r| r.job.label != "expert" && r.job.label != "random")
    {
        let roles: Vec<(Option<u32>, EnvRole)> = r.outcome.scores.iter().map(|s| (s.env_index, s.role)).collect();
        assert_eq!(
            roles,
            [
                (Some(0), EnvRole::Training),
                (Some(1), EnvRole::Training),
                (Some(3), EnvRole::Unseen),
                (Some(4), EnvRole::Unseen),
                (Some(7), EnvRole::Unseen)
            ]
        );
        let ccil = r.job.label == "ccil";
        assert!(r.outcome.scores.iter().all(|s| s.graph.is_some() == ccil));
        if ccil {
            // The training run selected in the first scored environment.
            let trained: Vec<bool> = serde_json::from_value(r.outcome.train["selection_graph"].clone()).unwrap();
            assert_eq!(r.outcome.scores[0].graph.as_ref(), Some(&trained));
        }
    }
    // BC scored in the panel's env 3 = the same policy scored in env 3
    // alone: a job with the same training environments and demonstrations
    // whose only unseen environment is 3.
    let bc = one.records.iter().find(|r| r.job.label == "bc").unwrap();
    let mut alone = bc.job.clone();
    alone.env.unseen_envs = vec![3];
    alone.dynamics = reproduce_dynamics(&alone.env);
    let (single, out3) = {
        let out = temp_dir("alone");
        let sweep = SweepOptions {
            out: out.clone(),
            threads: Some(2),
            command: "tests/panel.rs".into(),
        };
        (run_sweep(std::slice::from_ref(&alone), &sweep).unwrap(), out)
    };
    let in_panel = bc.outcome.scores.iter().find(|s| s.env_index == Some(3)).unwrap();
    let by_itself = single.records[0]
        .outcome
        .scores
        .iter()
        .find(|s| s.env_index == Some(3))
        .unwrap();
    assert_eq!(in_panel.returns, by_itself.returns);

    // The results folder: the panel columns and a strip plot.
    let outputs = write_outputs(&out, &one.records).unwrap();
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(
        summary.contains("| panel mean | worst env | share >= 0.9 | env 3 |"),
        "{summary}"
    );
    assert!(outputs.figures.iter().any(|f| f.stem == "strip-cartpole"));
    let strip = std::fs::read_to_string(out.join("figures/strip-cartpole.svg")).unwrap();
    for e in [3, 4, 7] {
        assert!(
            strip.contains(&format!("\"env_index\":{e}")),
            "env {e} missing from the strip plot"
        );
    }
    let fig4 = std::fs::read_to_string(out.join("figures/fig4-cartpole.svg")).unwrap();
    assert!(fig4.contains("\"worst\""));
    for dir in [out, out2, out3] {
        std::fs::remove_dir_all(dir).unwrap();
    }
}

fn reproduce_dynamics(env: &EnvSettings) -> Option<String> {
    ibc_agent::experiments::dynamics_fingerprint(env).ok()
}

/// The study over the number of training environments covers every method
/// of the plan among BC, IBC, ICP and ibc-inv (ibc-inv also with its
/// encoder on ICP's dims), and no other.
#[test]
fn the_train_envs_study_covers_the_invariance_methods() {
    let mut options = PlanOptions::with_protocol(Profile::Quick, Protocol::Panel);
    options.methods = vec![Method::Bc, Method::Icp, Method::IbcInv, Method::BcIrm];
    let jobs = plan(&options).unwrap();
    let settings = Profile::Quick.settings();
    let mut labels: Vec<&str> = jobs
        .iter()
        .filter(|j| j.study.as_ref().is_some_and(|s| s.name == TRAIN_ENVS_STUDY))
        .map(|j| j.label.as_str())
        .collect();
    labels.sort_unstable();
    labels.dedup();
    let mut expected: Vec<String> = [
        "bc",
        "ibc-inv",
        PAPER_PHASE_3_SERIES,
        INVARIANT_ENCODER_SERIES,
        LATENT_ENCODER_SERIES,
        "icp",
    ]
    .iter()
    .flat_map(|m| {
        settings
            .train_env_counts
            .iter()
            .map(move |k| format!("{m}/train-envs-{k}"))
    })
    .collect();
    expected.sort_unstable();
    assert_eq!(labels, expected);
    // ibc-inv's phase 3 reads what is invariant: the encoder on ICP's
    // dims, plain BC on its outputs. The paper-phase-3 series is ibc-inv
    // with IBC's phase 3 (every dim, BC+IRMv1 on the latents) and nothing
    // else; the invariant-encoder series is that with the encoder's inputs
    // chosen by ICP's search.
    let config_of = |label: &str| {
        let job = jobs
            .iter()
            .find(|j| j.label == label && j.task == Task::Acrobot && j.seed == 0)
            .unwrap();
        let JobPolicy::Learner {
            config: MethodConfig::IbcInv(c),
            ..
        } = &job.policy
        else {
            panic!("{label} runs ibc-inv, got {}", job.describe())
        };
        c.0.clone()
    };
    let mut inv = config_of("ibc-inv/train-envs-5");
    assert_eq!(inv.policy.irm, None);
    assert_eq!(inv.policy_trained_on, PolicyTrainedOn::EncoderOutputs);
    assert!(matches!(inv.encoder_inputs, EncoderInputs::Invariance(_)));
    let paper = config_of(&format!("{PAPER_PHASE_3_SERIES}/train-envs-5"));
    // IBC's BC+IRMv1, its anneal at the same fraction of the (quick
    // profile's) updates.
    let ibc = IbcConfig::default().policy;
    let mut irm = ibc.irm.clone().unwrap();
    irm.anneal_updates = irm.anneal_updates * paper.policy.updates / ibc.updates;
    assert_eq!(paper.policy.irm, Some(irm));
    let mut encoder = config_of(&format!("{INVARIANT_ENCODER_SERIES}/train-envs-5"));
    (inv.policy.irm, inv.policy_trained_on) = (paper.policy.irm.clone(), PolicyTrainedOn::Latents);
    assert_eq!(
        inv, encoder,
        "ibc-inv is the invariant-encoder series with its own phase-3 policy"
    );
    assert!(matches!(encoder.encoder_inputs, EncoderInputs::Invariance(_)));
    encoder.encoder_inputs = EncoderInputs::All;
    assert_eq!(encoder, paper);
    // The latent-encoder series: the search against the kept latents, its
    // FCIT seed the job's.
    let mut latent = config_of(&format!("{LATENT_ENCODER_SERIES}/entangled-5"));
    assert!(matches!(latent.encoder_inputs, EncoderInputs::LatentInvariance(_)));
    latent.encoder_inputs = EncoderInputs::All;
    assert_eq!(latent, config_of(&format!("{PAPER_PHASE_3_SERIES}/entangled-5")));
    let seed_of_search = |job: &Job| match &job.policy {
        JobPolicy::Learner {
            config: MethodConfig::IbcInv(c),
            ..
        } => match &c.0.encoder_inputs {
            EncoderInputs::LatentInvariance(search) => search.fcit.seed,
            other => panic!("{other:?}"),
        },
        _ => panic!("{}", job.describe()),
    };
    for job in jobs.iter().filter(|j| j.label.starts_with(LATENT_ENCODER_SERIES)) {
        assert_eq!(seed_of_search(job), job.seed, "{}", job.describe());
    }
    // No IBC among the methods: no phases study.
    assert!(
        jobs.iter()
            .all(|j| j.study.as_ref().is_none_or(|s| s.name != IBC_PHASES_STUDY))
    );
}

/// The panel protocol's main series runs ibc-inv twice at every N and seed:
/// as it is and with the paper's phase 3 (the series of the studies of the
/// same name, so the main series' N of the study over K is one run with
/// its K = 2). The paper's protocol keeps ibc-inv alone.
#[test]
fn the_panel_main_series_measures_ibc_inv_with_the_papers_phase_3_at_every_n() {
    let settings = Profile::Quick.settings();
    let main_of = |protocol: Protocol| {
        let mut options = PlanOptions::with_protocol(Profile::Quick, protocol);
        options.methods = vec![Method::Bc, Method::IbcInv];
        plan(&options)
            .unwrap()
            .into_iter()
            .filter(|j| j.study.is_none() && !j.on_plain_task() && j.label != "bc")
            .filter(|j| matches!(j.policy, JobPolicy::Learner { .. }))
            .collect::<Vec<Job>>()
    };
    let panel = main_of(Protocol::Panel);
    for (task, ns) in &settings.trajectories {
        for label in ["ibc-inv", PAPER_PHASE_3_SERIES] {
            let runs = panel.iter().filter(|j| j.task == *task && j.label == label).count();
            assert_eq!(runs, ns.len() * settings.seeds.len(), "{task:?} {label}");
        }
    }
    let paper = main_of(Protocol::Paper);
    let labels: BTreeSet<&str> = paper.iter().map(|j| j.label.as_str()).collect();
    assert_eq!(labels, BTreeSet::from(["ibc-inv"]));
    // The main series' run at the study's N is the study's K = 2 run.
    let mut options = PlanOptions::with_protocol(Profile::Quick, Protocol::Panel);
    options.methods = vec![Method::IbcInv];
    let jobs = plan(&options).unwrap();
    for task in [Task::CartPole, Task::Acrobot] {
        let run_of = |label: &str| {
            jobs.iter()
                .find(|j| {
                    j.task == task
                        && j.label == label
                        && j.seed == 0
                        && j.trajectories == settings.ablation_trajectories
                })
                .unwrap_or_else(|| panic!("{task:?} {label}"))
                .run_hash()
                .unwrap()
        };
        for label in ["ibc-inv", PAPER_PHASE_3_SERIES] {
            assert_eq!(
                run_of(label),
                run_of(&format!("{label}/train-envs-2")),
                "{task:?} {label}"
            );
        }
        assert_ne!(run_of(PAPER_PHASE_3_SERIES), run_of("ibc-inv"));
    }
}

/// The entangled study runs every learner series of the main series, each
/// schedule of the penalized methods included, with the main series'
/// configuration: the penalized methods and CCIL face the entangled mode
/// beside the methods of the study over K.
#[test]
fn the_entangled_study_runs_every_learner_of_the_main_series() {
    use ibc_agent::methods::bc::PenaltySchedule;
    let mut options = PlanOptions::with_protocol(Profile::Quick, Protocol::Panel);
    options.methods = vec![Method::Bc, Method::BcIrm, Method::Vrex, Method::Ccil, Method::Icp];
    options.penalty_schedules = vec![PenaltySchedule::Reference, PenaltySchedule::DomainBed];
    let jobs = plan(&options).unwrap();
    let settings = Profile::Quick.settings();
    let main: Vec<&Job> = jobs
        .iter()
        .filter(|j| j.study.is_none() && !j.on_plain_task())
        .collect();
    let series: BTreeSet<&str> = main.iter().map(|j| j.label.as_str()).collect();
    assert_eq!(
        series,
        [
            "bc",
            "bc-irm",
            "bc-irm-domainbed",
            "ccil",
            "icp",
            "vrex",
            "vrex-domainbed"
        ]
        .into()
    );
    for label in &series {
        let entangled: Vec<&Job> = jobs
            .iter()
            .filter(|j| j.study.as_ref().is_some_and(|s| s.name == ENTANGLED_STUDY))
            .filter(|j| j.label.split('/').next() == Some(label))
            .collect();
        assert_eq!(
            entangled.len(),
            2 * settings.train_env_counts.len() * settings.seeds.len(),
            "{label}"
        );
        let twin = main.iter().find(|j| j.label == *label).unwrap();
        for job in entangled {
            let (
                JobPolicy::Learner { config, .. },
                JobPolicy::Learner {
                    config: main_config, ..
                },
            ) = (&job.policy, &twin.policy)
            else {
                panic!("{} is a learner", job.describe())
            };
            let mut seeded = main_config.clone();
            seeded.set_seed(job.seed);
            assert_eq!(config, &seeded, "{}", job.describe());
            assert_eq!(
                job.env.family.spurious.entangle,
                Some(EntangleConfig { seed: job.seed })
            );
        }
    }
}

/// An entangled study job trains on its twin's episodes in the study over
/// K (the same start states and actions, the same noise), each observation
/// but the indicator mixed by the one matrix of the job's seed, in every
/// training environment alike.
#[test]
fn entangled_jobs_train_on_their_twins_episodes_mixed_by_one_matrix() {
    let mut options = PlanOptions::with_protocol(Profile::Quick, Protocol::Panel);
    options.tasks = vec![Task::Acrobot];
    options.methods = vec![Method::Bc];
    let jobs = plan(&options).unwrap();
    let find = |label: &str| jobs.iter().find(|j| j.label == label && j.seed == 1).unwrap();
    let (entangled, twin) = (find("bc/entangled-5"), find("bc/train-envs-5"));
    assert_ne!(entangled.hash().unwrap(), twin.hash().unwrap());
    let (mixed, raw) = (
        job_demonstrations(entangled).unwrap(),
        job_demonstrations(twin).unwrap(),
    );
    assert_eq!(mixed.len(), 5);
    assert_eq!(mixed.len(), raw.len());
    let dim = raw[0].episodes()[0].obs_dim();
    let n = dim - 1;
    let a = entangle_matrix(Task::Acrobot.id(), 1, n);
    let mut checked = 0;
    for (m, r) in mixed.iter().zip(&raw) {
        assert_eq!(m.episodes().len(), r.episodes().len());
        for (me, re) in m.episodes().iter().zip(r.episodes()) {
            assert_eq!((me.seed(), me.actions()), (re.seed(), re.actions()));
            for (x_mixed, x) in me
                .observations()
                .chunks_exact(dim)
                .zip(re.observations().chunks_exact(dim))
            {
                for (i, row) in a.chunks_exact(n).enumerate() {
                    let v: f64 = row.iter().zip(&x[..n]).map(|(&aij, &xj)| aij * f64::from(xj)).sum();
                    assert_eq!(x_mixed[i], v as f32);
                }
                // The indicator is left as it is.
                assert_eq!(x_mixed[n], x[n]);
                checked += 1;
            }
        }
    }
    assert!(checked > 100, "{checked} observations");
}
