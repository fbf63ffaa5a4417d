//! `ibc_agent::experiments`: stable job hashes, the job cache (a finished
//! sweep does no work, an interrupted one resumes, a damaged job file is
//! detected and rerun), figures that carry results.csv's series, and score
//! regressions of CI-sized fixed-seed runs of every method on every task.

use std::collections::{BTreeMap, BTreeSet, HashSet};
use std::path::{Path, PathBuf};

use ibc_agent::envs::Task;
use ibc_agent::experiments as reproduce;
use ibc_agent::experiments::cache::{self, CacheFault};
use ibc_agent::experiments::report::{self, write_outputs};
use ibc_agent::experiments::{
    EnvRole, Job, JobPolicy, JobRecord, PlanOptions, Profile, Study, SweepOptions, TASKS, method_config, plan,
    run_sweep,
};
use ibc_agent::policy::Method;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ibc-reproduce-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn options(out: &Path, threads: usize) -> SweepOptions {
    SweepOptions {
        out: out.to_path_buf(),
        threads: Some(threads),
        command: "tests/reproduce.rs".into(),
    }
}

/// A CI-sized learner job: `updates` Adam updates, `episodes` evaluation
/// episodes per environment.
fn learner(task: Task, method: Method, plain: bool, n: usize, seed: u64, updates: usize, episodes: usize) -> Job {
    let label = if plain {
        "bc-plain".to_string()
    } else {
        method.name().to_string()
    };
    Job::learner(
        task,
        &label,
        method_config(method, Some(updates)),
        plain,
        n,
        seed,
        episodes,
    )
}

/// Every evaluated environment's returns of one job.
type Returns = Vec<(Option<u32>, Vec<f64>)>;

/// Outcomes without their timings (which differ from run to run).
fn scores(records: &[JobRecord]) -> BTreeMap<String, Returns> {
    records
        .iter()
        .map(|r| {
            let s = r
                .outcome
                .scores
                .iter()
                .map(|s| (s.env_index, s.returns.clone()))
                .collect();
            (r.hash.clone(), s)
        })
        .collect()
}

#[test]
fn job_hash_is_stable() {
    // Computed once with this code (x86-64 Linux, glibc) and
    // recorded: the hash must not change between runs, builds or machines of
    // that platform. It changes, legitimately, when a field or a default of
    // Job, EnvSpec or BcConfig changes, when experts/cartpole.json does, or
    // when CartPole's simulated bits do (the dynamics fingerprint: a physics
    // or injection change, or a maths library that rounds differently), or
    // when the learners' arithmetic does (the learner fingerprint: a change
    // that rounds differently, or matrix kernels that do); then every cached
    // job reruns and this value is updated.
    let job = Job::learner(Task::CartPole, "bc", method_config(Method::Bc, None), false, 5, 3, 100);
    assert_eq!(job.hash().unwrap(), "864f34b6d74980b4");
    // Any change to the job changes the hash; its own clone does not.
    assert_eq!(job.clone().hash().unwrap(), job.hash().unwrap());
    let mut other = job.clone();
    other.seed = 4;
    assert_ne!(other.hash().unwrap(), job.hash().unwrap());
    let mut other = job.clone();
    other.env.unseen_envs = vec![4];
    assert_ne!(other.hash().unwrap(), job.hash().unwrap());
    // The job names the expert its demonstrations come from: another expert
    // file is another job, and a binary shipping another expert refuses it.
    assert_eq!(job.expert, reproduce::expert_fingerprint(Task::CartPole));
    assert_eq!(job.expert.as_ref().map(String::len), Some(16));
    assert!(job.validate().is_ok());
    let mut other = job.clone();
    other.expert = Some("0123456789abcdef".into());
    assert_ne!(other.hash().unwrap(), job.hash().unwrap());
    let err = other.validate().unwrap_err().to_string();
    assert!(
        err.contains("0123456789abcdef") && err.contains("plan the sweep again"),
        "{err}"
    );
    assert!(Job::reference(Task::CartPole, JobPolicy::Random, 10).expert.is_none());
    assert_eq!(
        Job::reference(Task::LunarLander, JobPolicy::Expert, 10).expert,
        reproduce::expert_fingerprint(Task::LunarLander)
    );
    // The job names the dynamics of its environments as this build
    // simulates them: a job planned by a build with other physics (here a
    // forged fingerprint, or none, as in plans made before the field) is
    // another job, and this build refuses it.
    let simulated = reproduce::dynamics_fingerprint(&job.env).unwrap();
    assert_eq!(job.dynamics.as_deref(), Some(simulated.as_str()));
    assert_eq!(simulated.len(), 16);
    for forged in [Some("fedcba9876543210".to_string()), None] {
        let mut other = job.clone();
        other.dynamics = forged.clone();
        assert_ne!(other.hash().unwrap(), job.hash().unwrap());
        let err = other.validate().unwrap_err().to_string();
        let named = forged.as_deref().unwrap_or("none");
        assert!(
            err.contains(named) && err.contains(&simulated) && err.contains("plan the sweep again"),
            "{err}"
        );
    }
    // The job names how this build trains networks: a learner job planned
    // by a build whose arithmetic differs (a forged fingerprint, or none, as
    // in plans made before the field) is another job, and this build
    // refuses it. The reference policies train nothing and carry none.
    let trains = reproduce::learner_fingerprint().unwrap();
    println!("learner fingerprint {trains}");
    assert_eq!(job.learner.as_deref(), Some(trains.as_str()));
    assert_eq!(trains.len(), 16);
    assert_eq!(reproduce::learner_fingerprint().unwrap(), trains);
    for forged in [Some("fedcba9876543210".to_string()), None] {
        let mut other = job.clone();
        other.learner = forged.clone();
        assert_ne!(other.hash().unwrap(), job.hash().unwrap());
        let err = other.validate().unwrap_err().to_string();
        let named = forged.as_deref().unwrap_or("none");
        assert!(
            err.contains(named) && err.contains(&trains) && err.contains("plan the sweep again"),
            "{err}"
        );
    }
    for policy in [JobPolicy::Random, JobPolicy::Expert] {
        let reference = Job::reference(Task::CartPole, policy, 10);
        assert!(reference.learner.is_none());
        assert!(reference.to_value().unwrap().get("learner").is_none());
        assert!(reference.validate().is_ok());
    }
    // The plans hash every job differently.
    let jobs = plan(&PlanOptions::new(Profile::Full)).unwrap();
    let hashes: BTreeSet<String> = jobs.iter().map(|j| j.hash().unwrap()).collect();
    assert_eq!(hashes.len(), jobs.len());
}

/// The fingerprint follows what the environments do: another task, another
/// environment index, a small change of LunarLander's gravity (a physics
/// change the rollouts must see) each give another value; environments that
/// do not build are an error, not a fingerprint.
#[test]
fn dynamics_fingerprint_tells_worlds_apart() {
    use ibc_agent::envs::LunarLanderConfig;
    use reproduce::{EnvSettings, ReproduceError, dynamics_fingerprint};

    // (That the same settings give the same value in every process is what
    // `job_hash_is_stable`'s recorded hash checks.)
    let paper = |task| dynamics_fingerprint(&EnvSettings::paper(task)).unwrap();
    let all: BTreeSet<String> = TASKS.into_iter().map(paper).collect();
    assert_eq!(all.len(), TASKS.len());

    let mut unseen4 = EnvSettings::paper(Task::CartPole);
    unseen4.unseen_envs = vec![4];
    assert_ne!(dynamics_fingerprint(&unseen4).unwrap(), paper(Task::CartPole));

    let with_gravity = |gravity| {
        let mut settings = EnvSettings::paper(Task::LunarLander);
        settings.family.lunar_lander = LunarLanderConfig {
            gravity,
            ..LunarLanderConfig::default()
        };
        settings
    };
    assert_eq!(
        dynamics_fingerprint(&with_gravity(-10.0)).unwrap(),
        paper(Task::LunarLander)
    );
    assert_ne!(
        dynamics_fingerprint(&with_gravity(-9.99)).unwrap(),
        paper(Task::LunarLander)
    );

    let err = dynamics_fingerprint(&with_gravity(0.0)).unwrap_err();
    assert!(matches!(err, ReproduceError::Env { env_index: None, .. }), "{err}");
    let text = err.to_string();
    assert!(text.contains("gravity") && text.contains("the plain task"), "{text}");
}

#[test]
fn plans_cover_every_method_n_and_seed() {
    let quick = plan(&PlanOptions::new(Profile::Quick)).unwrap();
    let full = plan(&PlanOptions::new(Profile::Full)).unwrap();
    let settings = Profile::Full.settings();
    for task in TASKS {
        let ns = &settings.trajectories.iter().find(|(t, _)| *t == task).unwrap().1;
        for label in ["bc-plain", "bc", "bc-irm", "ccil", "ibc"] {
            let runs: Vec<&Job> = full.iter().filter(|j| j.task == task && j.label == label).collect();
            assert_eq!(runs.len(), ns.len() * settings.seeds.len(), "{task:?} {label}");
            assert!(runs.iter().all(|j| j.eval_episodes == 100));
        }
        for reference in ["expert", "random"] {
            assert_eq!(
                full.iter().filter(|j| j.task == task && j.label == reference).count(),
                1
            );
        }
        assert!(quick.iter().any(|j| j.task == task && j.label == "ccil"));
        assert!(quick.iter().any(|j| j.task == task && j.label == "ibc"));
        // The ablations run on CartPole only, as in the paper.
        let studies = full.iter().filter(|j| j.task == task && j.study.is_some()).count();
        if task == Task::CartPole {
            let variants = 2 + settings.ablation_latent_dims.len() + settings.ablation_thresholds.len();
            assert_eq!(studies, variants * settings.seeds.len());
        } else {
            assert_eq!(studies, 0, "{task:?}");
        }
    }
    // Table 2's two priors, every latent dim and threshold, at N = 5.
    let ablations: Vec<&Job> = full.iter().filter(|j| j.study.is_some()).collect();
    assert!(ablations.iter().all(|j| j.trajectories == 5));
    for (study, label) in [
        ("table2-prior", "ibc/nf-ivae"),
        ("table2-prior", "ibc/ivae"),
        ("fig5-latent-dims", "ibc/latent-6"),
        ("fig5-threshold", "ibc/threshold-2"),
    ] {
        assert!(
            ablations
                .iter()
                .any(|j| j.label == label && j.study.as_ref().unwrap().name == study),
            "{study} {label}"
        );
    }
    // Variants equal to IBC's own configuration share the main series' run
    // at N = 5: Table 2's NF-iVAE and the latent dim that is dim(x) = 8
    // (CartPole's 4 state dims, 3 spurious dims and the indicator).
    let run_of = |label: &str, seed: u64| {
        full.iter()
            .find(|j| j.label == label && j.seed == seed && j.trajectories == 5)
            .unwrap_or_else(|| panic!("no {label} job at N = 5, seed {seed}"))
            .run_hash()
            .unwrap()
    };
    for seed in [0, 9] {
        let main = run_of("ibc", seed);
        assert_eq!(run_of("ibc/nf-ivae", seed), main);
        assert_eq!(run_of("ibc/latent-8", seed), main);
        assert_ne!(run_of("ibc/latent-6", seed), main);
        assert_ne!(run_of("ibc/threshold-2", seed), main);
    }
    let runs: HashSet<String> = full.iter().map(|j| j.run_hash().unwrap()).collect();
    assert_eq!(full.len() - runs.len(), 2 * settings.seeds.len());

    // The quick profile shrinks IBC's phase-1 budget; the full one does not.
    let phase1 = |jobs: &[Job]| -> u64 {
        let job = jobs.iter().find(|j| j.label == "ibc").unwrap();
        let v = serde_json::to_value(&job.policy).unwrap();
        v.pointer("/config/config/phase1/updates").unwrap().as_u64().unwrap()
    };
    assert_eq!((phase1(&quick), phase1(&full)), (1_500, 3_000));
    assert_eq!(settings.seeds.len(), 10);
    assert!(quick.len() < full.len());
}

/// The cache: a partial sweep, then the whole plan runs only what is
/// missing; a rerun does nothing; damaged files are found and rerun; and
/// the results folder carries the series of results.csv into the figures.
#[test]
fn cache_resumes_reruns_damaged_files_and_feeds_the_figures() {
    let out = temp_dir("cache");
    let mut jobs = vec![
        Job::reference(Task::CartPole, JobPolicy::Expert, 5),
        Job::reference(Task::CartPole, JobPolicy::Random, 5),
    ];
    for n in [1, 2, 3] {
        jobs.push(learner(Task::CartPole, Method::Bc, true, n, 0, 150, 3));
        jobs.push(learner(Task::CartPole, Method::Bc, false, n, 0, 150, 3));
    }
    let hashes: Vec<String> = jobs.iter().map(|j| j.hash().unwrap()).collect();

    // An interrupted sweep: only the first three jobs finished.
    let first = run_sweep(&jobs[..3], &options(&out, 2)).unwrap();
    assert_eq!(first.executed.len(), 3);
    let resumed = run_sweep(&jobs, &options(&out, 2)).unwrap();
    assert_eq!(resumed.cached, 3);
    let ran: BTreeSet<&String> = resumed.executed.iter().collect();
    let missing: BTreeSet<&String> = hashes[3..].iter().collect();
    assert_eq!(ran, missing, "only the missing jobs run");
    assert_eq!(resumed.records.len(), jobs.len());

    // A finished sweep costs nothing.
    let again = run_sweep(&jobs, &options(&out, 1)).unwrap();
    assert!(again.executed.is_empty());
    assert_eq!(again.cached, jobs.len());
    assert_eq!(scores(&again.records), scores(&resumed.records));

    // Damage three files: truncated, garbage, another job's file under this name.
    let path = |i: usize| cache::job_path(&out, &hashes[i]);
    let text = std::fs::read_to_string(path(4)).unwrap();
    std::fs::write(path(4), &text[..text.len() / 2]).unwrap();
    std::fs::write(path(5), "{\"format\": \"ibc-reproduce-job\", oops").unwrap();
    std::fs::copy(path(7), path(6)).unwrap();
    assert!(matches!(
        cache::load(&out, &hashes[4]).unwrap(),
        Some(Err(CacheFault::Truncated { .. }))
    ));
    assert!(matches!(
        cache::load(&out, &hashes[5]).unwrap(),
        Some(Err(CacheFault::Corrupt(_)))
    ));
    assert!(matches!(
        cache::load(&out, &hashes[6]).unwrap(),
        Some(Err(CacheFault::Mismatch { .. }))
    ));
    let repaired = run_sweep(&jobs, &options(&out, 2)).unwrap();
    let ran: BTreeSet<&String> = repaired.executed.iter().collect();
    assert_eq!(ran, [&hashes[4], &hashes[5], &hashes[6]].into_iter().collect());
    assert_eq!(repaired.reruns.len(), 3);
    assert!(repaired.reruns.iter().any(|(_, why)| why.contains("truncated")));
    assert!(repaired.reruns.iter().any(|(_, why)| why.contains("does not match")));
    // Same seeds, same results: a rerun job (any thread count) reproduces
    // its first run exactly.
    assert_eq!(scores(&repaired.records), scores(&resumed.records));
    assert!(run_sweep(&jobs, &options(&out, 2)).unwrap().executed.is_empty());

    // The results folder.
    let outputs = write_outputs(&out, &repaired.records).unwrap();
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(report::CSV_HEADER));
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    // Reference jobs: one row (plain task); learners on the plain task one,
    // the others three (envs 0, 1, 3).
    assert_eq!(rows.len(), 2 + 3 + 3 * 3);
    // The series of fig4 as results.csv has them: per label, the N of its rows.
    let mut from_csv: BTreeMap<String, BTreeSet<u64>> = BTreeMap::new();
    for r in &rows {
        let (label, role, n) = (r[2], r[11], r[8].parse::<u64>().unwrap());
        if (label == "bc" && role == "unseen") || (label == "bc-plain" && role == "plain") {
            from_csv.entry(label.to_string()).or_default().insert(n);
        }
    }
    assert_eq!(from_csv.len(), 2);
    let svg = std::fs::read_to_string(out.join("figures/fig4-cartpole.svg")).unwrap();
    let start = svg.find("<![CDATA[").unwrap() + 9;
    let end = svg[start..].find("]]>").unwrap() + start;
    let series: serde_json::Value = serde_json::from_str(&svg[start..end]).unwrap();
    let mut from_svg: BTreeMap<String, BTreeSet<u64>> = BTreeMap::new();
    for s in series.as_array().unwrap() {
        let label = s["label"]
            .as_str()
            .unwrap()
            .trim_end_matches(" (plain task)")
            .to_string();
        let xs = s["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["x"].as_f64().unwrap() as u64);
        from_svg.insert(label, xs.collect());
    }
    assert_eq!(from_svg, from_csv);
    // The mean of bc's unseen point at N=2 is the mean of its CSV row.
    let csv_mean: f64 = rows
        .iter()
        .find(|r| r[2] == "bc" && r[11] == "unseen" && r[8] == "2")
        .map(|r| r[13].parse().unwrap())
        .unwrap();
    let svg_mean = series
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["label"] == "bc")
        .and_then(|s| s["points"].as_array().unwrap().iter().find(|p| p["x"] == 2.0))
        .map(|p| p["mean"].as_f64().unwrap())
        .unwrap();
    assert_eq!(svg_mean, csv_mean);
    // Drawn, not only described: each series is a 3-point polyline (width
    // 2) and its legend text is in the SVG.
    let drawn = svg
        .split("<polyline")
        .skip(1)
        .filter(|p| p.contains("stroke-width=\"2\""))
        .filter(|p| {
            let points = p.split("points=\"").nth(1).unwrap().split('"').next().unwrap();
            points.split_whitespace().count() == 3
        })
        .count();
    assert_eq!(drawn, 2);
    assert!(svg.contains("bc-plain (plain task)"));
    for stem in ["fig3-cartpole", "fig4-cartpole"] {
        let png = std::fs::read(out.join(format!("figures/{stem}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{stem}.png");
        assert!(png.len() > 5_000, "{stem}.png is {} bytes", png.len());
    }
    assert_eq!(outputs.figures.len(), 2);
    // No ablation jobs yet: Table 2 / Fig. 5 are skipped with a note.
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("no ablation jobs"));
    assert!(summary.contains("| bc | 2 | 1 |"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    assert_eq!(json.as_array().unwrap().len(), jobs.len());

    // Ablation jobs, when a plan has them, get a table and a figure each.
    // (Stand-ins made from BC's records: IBC fills reproduce::ablation_jobs.)
    let mut records = repaired.records.clone();
    for (i, r) in repaired.records.iter().filter(|r| r.job.label == "bc").enumerate() {
        for (variant, value) in [("ibc", 1.0), ("ibc/ivae", 0.0)] {
            let mut r = r.clone();
            r.job.label = variant.into();
            r.job.study = Some(Study {
                name: "table2-prior".into(),
                parameter: "NF prior".into(),
                value,
            });
            r.job.seed = i as u64;
            r.hash = r.job.hash().unwrap();
            records.push(r);
        }
    }
    let out2 = out.join("with-studies");
    let outputs = write_outputs(&out2, &records).unwrap();
    // The study's figure is one line over its parameter: a point per
    // variant, each over that variant's runs (3 N).
    let table2 = outputs
        .figures
        .iter()
        .find(|f| f.stem == "table2-prior-cartpole")
        .unwrap();
    assert_eq!(table2.lines.len(), 1);
    let xs: Vec<(f64, usize)> = table2.lines[0].points.iter().map(|p| (p.x, p.runs)).collect();
    assert_eq!(xs, [(0.0, 3), (1.0, 3)]);
    let unseen_bc: Vec<f64> = records
        .iter()
        .filter(|r| r.job.label == "ibc/ivae")
        .map(|r| r.outcome.mean_of(EnvRole::Unseen).unwrap())
        .collect();
    let expect = unseen_bc.iter().sum::<f64>() / unseen_bc.len() as f64;
    assert!((table2.lines[0].points[0].mean - expect).abs() < 1e-9);
    let svg = std::fs::read_to_string(out2.join("figures/table2-prior-cartpole.svg")).unwrap();
    assert!(svg.contains("IBC, unseen env"));
    let summary = std::fs::read_to_string(out2.join("summary.md")).unwrap();
    assert!(summary.contains("### table2-prior (CartPole-v1)"));
    // Three N merged per variant and value: 3 runs each.
    assert!(summary.contains("| ibc/ivae | 0 | 3 |"), "{summary}");
    assert!(!summary.contains("no ablation jobs"));
    std::fs::remove_dir_all(&out).unwrap();
}

/// CI-sized fixed-seed runs of every method on every task. Printed with
/// `--nocapture` (the numbers the thresholds below come from).
#[test]
fn score_regressions() {
    let out = temp_dir("scores");
    let mut jobs = Vec::new();
    for (task, n) in [(Task::CartPole, 5), (Task::Acrobot, 5), (Task::LunarLander, 8)] {
        jobs.push(Job::reference(task, JobPolicy::Expert, 10));
        jobs.push(Job::reference(task, JobPolicy::Random, 10));
        jobs.push(learner(task, Method::Bc, true, n, 0, 1_000, 10));
        for method in Method::ALL {
            jobs.push(learner(task, method, false, n, 0, 1_000, 10));
        }
    }
    let report = run_sweep(&jobs, &options(&out, 2)).unwrap();
    let get = |task: Task, label: &str, role: EnvRole| {
        report
            .records
            .iter()
            .find(|r| r.job.task == task && r.job.label == label)
            .and_then(|r| r.outcome.mean_of(role))
            .unwrap()
    };
    for r in &report.records {
        let s: Vec<String> = r
            .outcome
            .scores
            .iter()
            .map(|s| format!("{}={:.2}", s.role.name(), s.mean))
            .collect();
        println!("{:?} {} {}", r.job.task, r.job.label, s.join(" "));
    }
    std::fs::remove_dir_all(&out).unwrap();
    let (cp, ac, ll) = (Task::CartPole, Task::Acrobot, Task::LunarLander);
    let (plain, training, unseen) = (EnvRole::Plain, EnvRole::Training, EnvRole::Unseen);
    // Thresholds: the numbers this test measures (seed 0, 1,000 updates, 10
    // evaluation episodes; printed above; LunarLander with the shipped
    // gamma-0.995 expert on the lander with soft leg joint limits and
    // flown steps), each
    // with a margin for floating-point differences between machines. The
    // runs are deterministic, so on one machine they reproduce exactly.
    //
    // The shipped experts near the paper's (measured 500.00, -82.10, 272.14;
    // paper 500, -87.32, 271.71) and random far below (26.30, -499.50,
    // -129.97; before flown steps 274.53 and -109.74; on the lander before
    // the soft limits, whose hard limits threw it up spinning, random
    // measured -210.55).
    assert!(get(cp, "expert", plain) >= 495.0);
    assert!(get(ac, "expert", plain) >= -100.0);
    assert!(get(ll, "expert", plain) >= 230.0);
    assert!(get(cp, "random", plain) <= 40.0);
    assert!(get(ac, "random", plain) <= -450.0);
    assert!(get(ll, "random", plain) <= -90.0);
    // The oracle (BC on the plain task) near the expert on CartPole
    // (measured 500.00) and Acrobot (-84.80 against the expert's -82.10).
    // On LunarLander 1,000 updates on 8 trajectories are not enough: it
    // measured -60.90, normalized (R - R_random) / (R_expert - R_random) =
    // 0.172 (before flown steps -26.21 and 0.217; 0.399 before the soft
    // limits), so only "above random" is asserted there.
    assert!(get(cp, "bc-plain", plain) >= 475.0);
    assert!(get(ac, "bc-plain", plain) >= -100.0);
    let norm = |task, r| report::normalized(r, get(task, "expert", plain), get(task, "random", plain));
    assert!(norm(ll, get(ll, "bc-plain", plain)) >= 0.15);
    // BC degraded in the unseen environment of CartPole: 471.20 in the
    // training envs (442.40, 500.00), 10.60 in env 3.
    assert!(get(cp, "bc", training) >= 400.0);
    assert!(get(cp, "bc", unseen) <= 60.0);
    // Orderings in the unseen environment that these runs show by a wide
    // margin: CartPole CCIL 196.20 > BC 10.60 (its graph selection runs in
    // env 3); Acrobot oracle -84.80 > BC -102.60. (Measured but not
    // asserted: Acrobot BC+IRMv1 -92.20, CCIL -97.40, too close at 10
    // episodes; CartPole BC+IRMv1 32.80, which also collapses in its
    // training envs, 48.10 and 33.10, as README's CartPole table shows at
    // 10k updates; LunarLander BC -24.84, BC+IRMv1 -236.98, CCIL -19.42
    // (before flown steps -23.86, -62.46, -82.27). Before the soft limits
    // BC was 117.03 and CCIL -314.87, and with earlier
    // experts' demonstrations BC+IRMv1 and CCIL were once ahead of BC and
    // once behind: at this budget the LunarLander orderings between BC,
    // BC+IRMv1 and CCIL move with the demonstrations and the physics, so
    // none is asserted.)
    assert!(get(cp, "ccil", unseen) >= get(cp, "bc", unseen) + 100.0);
    assert!(get(ac, "bc-plain", plain) >= get(ac, "bc", unseen) + 8.0);
    // IBC (phase 1 at 500 updates here): CartPole 500.00 in both training
    // envs and 17.20 in env 3 (as confused as BC); Acrobot -82.20 / -76.70
    // in training and -500.00 in env 3, far below BC's -102.60; LunarLander
    // -82.13 / -86.95 in training and -241.93 in env 3, far below BC's
    // -24.84 (before flown steps -64.57 / 64.52 / -255.17 against -23.86;
    // -56.85 / 56.22 / -260.99 before phase 1's score became a
    // pullback, which rounds differently and left the CartPole and Acrobot
    // returns as they were; on the previous lander -161.27 against 117.03;
    // with an earlier
    // expert's demonstrations IBC was far above BC there, 212.10 against
    // -57.09). The orderings asserted are those two wide gaps.
    assert!(get(cp, "ibc", training) >= 450.0);
    assert!(get(cp, "ibc", unseen) <= 60.0);
    assert!(get(ac, "bc", unseen) >= get(ac, "ibc", unseen) + 200.0);
    assert!(get(ll, "bc", unseen) >= get(ll, "ibc", unseen) + 100.0);
}

/// `ibc reproduce` killed mid-sweep resumes: the rerun finds the finished
/// jobs' files and runs only the rest.
#[test]
fn killed_cli_sweep_resumes() {
    let out = temp_dir("killed");
    let args = [
        "reproduce",
        "--tasks",
        "cartpole",
        "--methods",
        "bc",
        "--seeds",
        "0,1,2,3",
        "--trajectories",
        "1",
        "--updates",
        "200",
        "--episodes",
        "3",
        "--threads",
        "1",
        "--quiet",
        "--out",
    ];
    let total = 2 + 4 + 4; // expert, random, the oracle and BC at 4 seeds
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_ibc"))
        .args(args)
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let job_files = || {
        std::fs::read_dir(out.join("jobs"))
            .map(|d| {
                d.filter_map(Result::ok)
                    .filter(|e| e.file_name().to_string_lossy().ends_with(".json"))
                    .count()
            })
            .unwrap_or(0)
    };
    let start = std::time::Instant::now();
    while job_files() < 3 && start.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let finished = job_files();
    assert!(finished >= 3, "fewer than 3 jobs finished in 120 s");
    assert!(finished < total, "the sweep ended before it was killed");
    let rerun = std::process::Command::new(env!("CARGO_BIN_EXE_ibc"))
        .args(args)
        .arg(&out)
        .output()
        .unwrap();
    assert!(rerun.status.success(), "{}", String::from_utf8_lossy(&rerun.stderr));
    let stdout = String::from_utf8_lossy(&rerun.stdout);
    let want = format!("{total} jobs: {} ran, {finished} cached, 0 rerun", total - finished);
    println!("killed after {finished} jobs; rerun: {stdout}");
    assert!(stdout.contains(&want), "expected {want:?} in:\n{stdout}");
    assert_eq!(job_files(), total);
    // And once more: nothing to do.
    let again = std::process::Command::new(env!("CARGO_BIN_EXE_ibc"))
        .args(args)
        .arg(&out)
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&again.stdout).contains(&format!("{total} jobs: 0 ran, {total} cached")));
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn cached_flag_reports_the_finished_part_and_runs_nothing() {
    let out = temp_dir("cached");
    let args = [
        "reproduce",
        "--tasks",
        "cartpole",
        "--methods",
        "bc",
        "--seeds",
        "0",
        "--trajectories",
        "1",
        "--updates",
        "100",
        "--episodes",
        "2",
        "--threads",
        "2",
        "--quiet",
        "--out",
    ];
    let ibc = |extra: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_ibc"))
            .args(args)
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    // Nothing cached yet: an empty results folder, every job missing.
    let (stdout, _) = ibc(&["--cached"]);
    assert!(
        stdout.contains("4 jobs: 0 cached, 4 missing, 0 unusable, 0 shared; nothing ran"),
        "{stdout}"
    );
    assert!(!out.join("jobs").exists(), "--cached wrote job files");

    let (stdout, _) = ibc(&[]);
    assert!(stdout.contains("4 jobs: 4 ran, 0 cached"), "{stdout}");
    let records: Vec<JobRecord> =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap();
    let path_of = |label: &str| {
        let r = records.iter().find(|r| r.job.label == label).unwrap();
        cache::job_path(&out, &r.hash)
    };
    // BC's file gone, the oracle's truncated.
    std::fs::remove_file(path_of("bc")).unwrap();
    let oracle = std::fs::read_to_string(path_of("bc-plain")).unwrap();
    std::fs::write(path_of("bc-plain"), &oracle[..oracle.len() / 3]).unwrap();

    let (stdout, stderr) = ibc(&["--cached"]);
    assert!(
        stdout.contains("4 jobs: 2 cached, 1 missing, 1 unusable, 0 shared; nothing ran"),
        "{stdout}"
    );
    assert!(stderr.contains("truncated"), "{stderr}");
    assert!(!path_of("bc").exists(), "--cached ran the missing job");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("**Partial**: 2 of the plan's 4 jobs"), "{summary}");
    let csv = std::fs::read_to_string(out.join("results.csv")).unwrap();
    let labels: BTreeSet<&str> = csv.lines().skip(1).map(|l| l.split(',').nth(2).unwrap()).collect();
    assert_eq!(labels, ["expert", "random"].into_iter().collect());

    // The sweep itself then runs exactly the two, and the summary is whole.
    let (stdout, _) = ibc(&[]);
    assert!(stdout.contains("4 jobs: 2 ran, 2 cached, 1 rerun"), "{stdout}");
    let (stdout, _) = ibc(&["--cached"]);
    assert!(stdout.contains("4 jobs: 4 cached, 0 missing, 0 unusable"), "{stdout}");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(!summary.contains("Partial"));
    std::fs::remove_dir_all(&out).unwrap();
}

#[test]
fn jobs_that_compute_the_same_run_share_it() {
    let out = temp_dir("shared");
    let main = learner(Task::CartPole, Method::Bc, false, 1, 0, 100, 2);
    // A study's variant with the main series' configuration: only the label
    // and the study differ, as Table 2's NF-iVAE against IBC at N = 5.
    let mut variant = main.clone();
    variant.label = "bc/same".into();
    variant.study = Some(Study {
        name: "same-config".into(),
        parameter: "p".into(),
        value: 0.0,
    });
    let mut other = main.clone();
    other.seed = 1;
    let (hm, hv) = (main.hash().unwrap(), variant.hash().unwrap());
    assert_ne!(hm, hv);
    assert_eq!(main.run_hash().unwrap(), variant.run_hash().unwrap());
    assert_ne!(main.run_hash().unwrap(), other.run_hash().unwrap());

    let jobs = [main.clone(), variant.clone(), other.clone()];
    let first = run_sweep(&jobs, &options(&out, 2)).unwrap();
    assert_eq!(first.executed.len(), 2, "the variant did not run");
    assert_eq!(first.shared, std::slice::from_ref(&hv));
    let record = |r: &[JobRecord], h: &str| r.iter().find(|r| r.hash == h).cloned().unwrap();
    let (m, v) = (record(&first.records, &hm), record(&first.records, &hv));
    assert_eq!(v.job, variant);
    assert_eq!(v.outcome.same_run_as.as_deref(), Some(hm.as_str()));
    assert_eq!(m.outcome.same_run_as, None);
    assert_eq!(v.outcome.scores, m.outcome.scores);
    // The copy is a job file of its own, and a finished sweep costs nothing.
    let again = run_sweep(&jobs, &options(&out, 1)).unwrap();
    assert!(again.executed.is_empty() && again.shared.is_empty());
    assert_eq!(again.cached, 3);
    assert_eq!(again.records, first.records);

    // The variant ran on its own gives what the main job gave: the copy
    // stands for a real run.
    let alone = temp_dir("shared-alone");
    let ran = run_sweep(std::slice::from_ref(&variant), &options(&alone, 2)).unwrap();
    assert_eq!(ran.executed, std::slice::from_ref(&hv));
    assert_eq!(ran.records[0].outcome.scores, m.outcome.scores);
    // The main job planned alone into that folder (another plan's part,
    // or `--job`) finds the variant's file there and takes its outcome.
    let part = ibc_agent::experiments::cached_part(std::slice::from_ref(&main), &alone).unwrap();
    assert_eq!((part.records.len(), part.shared, part.missing.len()), (1, 1, 0));
    assert_eq!(part.records[0].outcome.same_run_as.as_deref(), Some(hv.as_str()));
    let twin = run_sweep(std::slice::from_ref(&main), &options(&alone, 1)).unwrap();
    assert!(twin.executed.is_empty(), "the twin in the folder ran again");
    assert_eq!(twin.shared, std::slice::from_ref(&hm));
    assert_eq!(twin.records[0].job, main);
    assert_eq!(twin.records[0].outcome.same_run_as.as_deref(), Some(hv.as_str()));
    assert_eq!(twin.records[0].outcome.scores, m.outcome.scores);
    assert!(cache::load(&alone, &hm).unwrap().is_some_and(|r| r.is_ok()));

    // The main job's file lost: it is restored from the variant's copy, as
    // its own run (no same_run_as pointing at itself).
    std::fs::remove_file(cache::job_path(&out, &hm)).unwrap();
    let part = ibc_agent::experiments::cached_part(&jobs, &out).unwrap();
    assert_eq!((part.records.len(), part.shared, part.missing.len()), (3, 1, 0));
    let restored = run_sweep(&jobs, &options(&out, 2)).unwrap();
    assert!(restored.executed.is_empty());
    assert_eq!(restored.shared, std::slice::from_ref(&hm));
    let m2 = record(&restored.records, &hm);
    assert_eq!(m2.outcome.same_run_as, None);
    assert_eq!(m2.outcome.scores, m.outcome.scores);
    std::fs::remove_dir_all(&out).unwrap();
    std::fs::remove_dir_all(&alone).unwrap();
}
