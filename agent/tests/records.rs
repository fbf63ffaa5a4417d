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

use std::collections::BTreeMap;
use std::path::Path;

use ibc_agent::experiments::{EnvRole, JobRecord, PlanOptions, Profile, Protocol, plan};
use ibc_agent::methods::bc::PenaltySchedule;
use ibc_agent::policy::Method;

/// The folder of the shipped records.
fn records_dir() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/panel-full/jobs")
}

#[test]
fn the_shipped_records_are_jobs_of_the_full_panel_plan() {
    let mut options = PlanOptions::with_protocol(Profile::Full, Protocol::Panel);
    options.methods = Method::EVERY.to_vec();
    options.penalty_schedules = vec![PenaltySchedule::Reference, PenaltySchedule::DomainBed];
    let jobs = plan(&options).unwrap();
    let planned: BTreeMap<String, _> = jobs.iter().map(|job| (job.hash().unwrap(), job)).collect();
    assert_eq!(planned.len(), jobs.len(), "the plan's job hashes are distinct");

    let mut checked = 0;
    for entry in std::fs::read_dir(records_dir()).unwrap() {
        let path = entry.unwrap().path();
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let hash = name
            .strip_suffix(".json")
            .unwrap_or_else(|| panic!("{name}: not a job record"));
        let text = std::fs::read_to_string(&path).unwrap();
        let record: JobRecord = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(record.hash, hash, "{name}: the file is named after its job's hash");
        let job = planned.get(hash).unwrap_or_else(|| {
            panic!("{name}: not a job of this build's full panel plan (stale: re-measure or remove it)")
        });
        assert_eq!(&record.job, *job, "{name}: the record's job is the plan's");
        // Every environment the job scores, each with its episodes.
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
        checked += 1;
    }
    // The folder is not empty: the test checks something.
    assert!(checked > 0);
}
