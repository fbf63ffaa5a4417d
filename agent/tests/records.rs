//! The job records shipped in `docs/panel-full/jobs/`: the measurements of
//! the full panel protocol behind RESULTS.md, kept in the repository so the
//! plan (many CPU-hours) can be filled in parts, by different machines of
//! one arithmetic, and its tables rewritten with `ibc reproduce --cached`.
//!
//! Each record must be a job of this build's full panel plan, every method
//! and penalty schedule in it, exactly as that plan writes it: a record
//! whose job hash this build no longer plans (a learner, an environment or
//! an expert whose fingerprint moved) is stale and must be re-measured or
//! removed, and this test names it.

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use ibc_agent::experiments::{EnvRole, Job, JobRecord, PlanOptions, Profile, Protocol, cache, plan};
use ibc_agent::methods::bc::PenaltySchedule;
use ibc_agent::policy::Method;
use ibc_envs::Task;

/// The results folder whose cache holds the shipped records.
fn records_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/panel-full")
}

/// The full panel plan with every method and penalty schedule, by hash.
fn full_plan() -> BTreeMap<String, Job> {
    let mut options = PlanOptions::with_protocol(Profile::Full, Protocol::Panel);
    options.methods = Method::EVERY.to_vec();
    options.penalty_schedules = vec![PenaltySchedule::Reference, PenaltySchedule::DomainBed];
    let jobs = plan(&options).unwrap();
    let planned: BTreeMap<String, Job> = jobs.iter().map(|job| (job.hash().unwrap(), job.clone())).collect();
    assert_eq!(planned.len(), jobs.len(), "the plan's job hashes are distinct");
    planned
}

/// Every record of the cache under `out` (`out/jobs/HASH.json`), with its
/// file name, read as a sweep reads it: the format, the version and the
/// hash its name and its job give must agree.
fn records(out: &Path) -> Vec<(String, JobRecord)> {
    let mut found = Vec::new();
    for entry in std::fs::read_dir(out.join("jobs")).unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().into_owned();
        let hash = name
            .strip_suffix(".json")
            .unwrap_or_else(|| panic!("{name}: not a job record"));
        let record = cache::load(out, hash)
            .unwrap()
            .unwrap_or_else(|| panic!("{name}: vanished"))
            .unwrap_or_else(|fault| panic!("{name}: {fault}"));
        found.push((name, record));
    }
    found
}

/// Every environment the record's job scores, each with its episodes.
fn check_scores(name: &str, record: &JobRecord) {
    let job = &record.job;
    let envs = &job.env;
    let roles = |role: EnvRole| record.outcome.scores.iter().filter(move |s| s.role == role);
    let training: Vec<u32> = roles(EnvRole::Training).filter_map(|s| s.env_index).collect();
    let unseen: Vec<u32> = roles(EnvRole::Unseen).filter_map(|s| s.env_index).collect();
    if job.on_plain_task() {
        assert_eq!(roles(EnvRole::Plain).count(), 1, "{name}");
    } else {
        assert_eq!(training, envs.train_envs, "{name}");
        assert_eq!(unseen, envs.unseen_envs, "{name}");
    }
    for score in &record.outcome.scores {
        assert_eq!(score.returns.len(), job.eval_episodes, "{name}: {:?}", score.env_index);
        let mean = score.returns.iter().sum::<f64>() / score.returns.len() as f64;
        assert!((mean - score.mean).abs() <= 1e-9 * mean.abs().max(1.0), "{name}");
    }
}

#[test]
fn the_shipped_records_are_jobs_of_the_full_panel_plan() {
    let planned = full_plan();
    let mut checked = 0;
    for (name, record) in records(&records_dir()) {
        let job = planned.get(&record.hash).unwrap_or_else(|| {
            panic!("{name}: not a job of this build's full panel plan (stale: re-measure or remove it)")
        });
        assert_eq!(&record.job, job, "{name}: the record's job is the plan's");
        check_scores(&name, &record);
        checked += 1;
    }
    // The folder is not empty: the test checks something.
    assert!(checked > 0);
}

/// The diagnostics of `docs/panel-full/diagnostics/jobs/`: plan jobs run
/// with phase 3 changed. Each must be a job of the plan with exactly the
/// changes its label's last part names, joined by `+`: `bc-phase3` (the
/// policy as plain BC, `"irm": null`) and `encoder-outputs` (the policy
/// trained on the encoder's outputs, `"policy_trained_on":
/// "encoder_outputs"`), so the RESULTS rows that pair them with the plan's
/// runs compare like with like.
#[test]
fn the_diagnostic_records_are_plan_jobs_with_phase_3_changed() {
    let planned = full_plan();
    let by_label: HashMap<(Task, &str, u64, usize), &Job> = planned
        .values()
        .map(|job| ((job.task, job.label.as_str(), job.seed, job.trajectories), job))
        .collect();
    let dir = records_dir().join("diagnostics");
    let mut checked = 0;
    for (name, record) in records(&dir) {
        let job = &record.job;
        let (label, changes) = job
            .label
            .rsplit_once('/')
            .unwrap_or_else(|| panic!("{name}: no change named in {}", job.label));
        let key = (job.task, label, job.seed, job.trajectories);
        let source = by_label
            .get(&key)
            .unwrap_or_else(|| panic!("{name}: no plan job {key:?}"));
        let mut expected = serde_json::to_value(source).unwrap();
        expected["label"] = job.label.clone().into();
        let config = &mut expected["policy"]["config"]["config"];
        for change in changes.split('+') {
            match change {
                "bc-phase3" => {
                    let irm = &mut config["policy"]["irm"];
                    assert!(!irm.is_null(), "{name}: the plan's job has a penalty to remove");
                    *irm = serde_json::Value::Null;
                }
                "encoder-outputs" => {
                    // The plan's job trains on the latents: IBC leaves that
                    // out of its JSON, ibc-inv writes it.
                    let on = config.get("policy_trained_on");
                    assert!(on.is_none_or(|v| v == "latents"), "{name}: {on:?}");
                    config["policy_trained_on"] = "encoder_outputs".into();
                }
                other => panic!("{name}: unknown change {other:?}"),
            }
        }
        assert_eq!(serde_json::to_value(job).unwrap(), expected, "{name}");
        check_scores(&name, &record);
        checked += 1;
    }
    assert!(checked > 0);
}
