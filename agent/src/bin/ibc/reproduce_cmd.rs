//! `ibc reproduce`: the paper's experiments end to end, cached per job.

use std::io::Write;
use std::path::{Path, PathBuf};

use clap::Args;
use ibc_agent::envs::Task;
use ibc_agent::experiments::report::{Outputs, write_outputs, write_partial_outputs};
use ibc_agent::experiments::{
    DEMO_SEED_STRIDE, Job, MAX_SEED, PlanOptions, Profile, Protocol, SweepOptions, SweepReport, TASKS, cached_part,
    plan, run_sweep_with_progress,
};
use ibc_agent::methods::bc::PenaltySchedule;
use ibc_agent::policy::Method;

use crate::bars::CountBar;
use crate::eval_cmd::{EnvList, parse_env_list};
use crate::{CliError, command_line, parse_task, read_json_file};

/// Arguments of `ibc reproduce`.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// The CI-sized plan (the default): a few N per task, 2 seeds, 3,000
    /// updates, 20 evaluation episodes.
    #[arg(long, conflicts_with = "full")]
    quick: bool,
    /// The paper's protocol: every N of its figures, 10 seeds, the
    /// methods' default configurations, 100 evaluation episodes.
    #[arg(long)]
    full: bool,
    /// What the plan measures: `paper` (training environments 0 and 1,
    /// the unseen environment 3, shared demonstrations, the paper's
    /// ablations) or `panel` (every run scored on a panel of unseen
    /// environments, distinct demonstrations, CCIL's selection in each
    /// scored environment, the studies over the number of training
    /// environments on plain and entangled observations, IBC phase by
    /// phase).
    #[arg(long, value_name = "P", default_value = "paper")]
    protocol: Protocol,
    /// Panel protocol: the unseen environments, indices and inclusive
    /// ranges, comma-separated, each 2 or above [default: 2..21].
    #[arg(long, value_name = "LIST", value_parser = parse_env_list)]
    panel: Option<EnvList>,
    /// Panel protocol: training environments of the main series, 2 to 16:
    /// the paper's 0 and 1, then the smallest indices from 2 up outside
    /// the panel [default: 2].
    #[arg(long, value_name = "K")]
    train_envs: Option<usize>,
    /// Tasks, comma-separated [default: cartpole,acrobot,lunarlander].
    #[arg(long, value_name = "T,...", value_delimiter = ',', value_parser = parse_task)]
    tasks: Vec<Task>,
    /// Methods besides the oracle (BC on the plain task), comma-separated:
    /// bc, bc-irm, ccil, ibc, icp, vrex, ibc-inv [default: the paper's bc,
    /// bc-irm, ccil, ibc].
    #[arg(long, value_name = "M,...", value_delimiter = ',')]
    methods: Vec<Method>,
    /// Schedules of the penalized methods (bc-irm, vrex), comma-separated:
    /// reference (Arjovsky et al.'s code, the series named after the
    /// method) and domainbed (DomainBed's, with training-domain validation
    /// of the weight and anneal step: the series `<method>-domainbed`)
    /// [default: reference].
    #[arg(long, value_name = "S,...", value_delimiter = ',')]
    penalty_schedules: Vec<PenaltySchedule>,
    /// Leave out the oracle line (BC on the plain task).
    #[arg(long)]
    no_oracle: bool,
    /// Replace the profile's seeds, comma-separated.
    #[arg(long, value_name = "S,...", value_delimiter = ',')]
    seeds: Vec<u64>,
    /// Replace the profile's trajectories per environment (the same N for
    /// every task), comma-separated.
    #[arg(long, value_name = "N,...", value_delimiter = ',')]
    trajectories: Vec<usize>,
    /// Replace the profile's Adam updates of every learner.
    #[arg(long, value_name = "U")]
    updates: Option<usize>,
    /// Replace the profile's evaluation episodes per environment (and of
    /// the expert and random lines).
    #[arg(long, value_name = "K")]
    episodes: Option<usize>,
    /// The results folder: job files in jobs/HASH.json, results.csv,
    /// results.json, summary.md, figures/.
    #[arg(long, value_name = "DIR", default_value = "results/reproduce")]
    out: PathBuf,
    /// Worker threads, 1 to 1024 (results do not depend on it) [default:
    /// all cores].
    #[arg(long, value_name = "N", value_parser = crate::parse_threads)]
    threads: Option<usize>,
    /// Print the plan's jobs as JSON lines ({"hash", "run_hash", "job"};
    /// jobs with one run_hash compute the same run) and exit.
    #[arg(long)]
    plan: bool,
    /// Run only the job in FILE (a job of --plan's output: the "job"
    /// object, or the whole line) into --out's cache, and exit.
    #[arg(long, value_name = "FILE", conflicts_with = "plan")]
    job: Option<PathBuf>,
    /// Run nothing: write the results folder from the plan's jobs already
    /// in --out's cache and say how many are missing (a sweep in progress,
    /// or one that another machine fills).
    #[arg(long, conflicts_with_all = ["plan", "job"])]
    cached: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
}

fn read_job(path: &Path) -> Result<Job, CliError> {
    let value = read_json_file(path)?;
    let job = value.get("job").cloned().unwrap_or(value);
    serde_json::from_value(job).map_err(|e| CliError::Usage(format!("{}: not a job: {e}", path.display())))
}

/// Runs `ibc reproduce`.
pub fn run(args: &ReproduceArgs) -> Result<(), CliError> {
    let options = plan_options(args)?;
    let sweep = SweepOptions {
        out: args.out.clone(),
        threads: args.threads,
        command: command_line(),
    };
    if !args.plan {
        crate::check_output_dir(&args.out)?;
    }
    if let Some(path) = &args.job {
        return run_one_job(path, &sweep, args.quiet);
    }
    let jobs = plan(&options).map_err(|e| CliError::Usage(e.to_string()))?;
    if args.plan {
        return print_plan(&jobs);
    }
    if args.cached {
        return write_cached(&jobs, &args.out);
    }
    eprintln!(
        "{} jobs ({:?} profile, {} protocol) into {}",
        jobs.len(),
        options.profile,
        options.protocol,
        args.out.display()
    );
    let report = sweep_with_bar(&jobs, &sweep, args.quiet)?;
    for (hash, reason) in &report.reruns {
        eprintln!("reran {hash}: {reason}");
    }
    let outputs = write_outputs(&args.out, &report.records)?;
    out!(
        "{} jobs: {} ran, {} cached, {} rerun, {} shared; {:.1} s",
        report.records.len(),
        report.executed.len(),
        report.cached,
        report.reruns.len(),
        report.shared.len(),
        report.wall_seconds
    )?;
    print_outputs(&args.out, &outputs)
}

/// The plan the arguments ask for, after the checks every job makes
/// (checked once before planning, so --plan lists only jobs that can run).
fn plan_options(args: &ReproduceArgs) -> Result<PlanOptions, CliError> {
    let profile = if args.full { Profile::Full } else { Profile::Quick };
    let mut options = PlanOptions::with_protocol(profile, args.protocol);
    options.panel = args.panel.as_ref().map(|EnvList(list)| list.clone());
    options.train_envs = args.train_envs;
    if !args.tasks.is_empty() {
        options.tasks = args.tasks.clone();
    }
    if !args.methods.is_empty() {
        options.methods = args.methods.clone();
    }
    if !args.penalty_schedules.is_empty() {
        let mut schedules = Vec::new();
        for &s in &args.penalty_schedules {
            if !schedules.contains(&s) {
                schedules.push(s);
            }
        }
        options.penalty_schedules = schedules;
    }
    options.oracle = !args.no_oracle;
    options.seeds = (!args.seeds.is_empty()).then(|| args.seeds.clone());
    options.trajectories = (!args.trajectories.is_empty()).then(|| args.trajectories.clone());
    options.updates = args.updates;
    options.eval_episodes = args.episodes;
    if let Some(t) = options.tasks.iter().find(|t| !TASKS.contains(t)) {
        return Err(CliError::Usage(format!("{} is not one of the paper's tasks", t.id())));
    }
    if let Some(s) = args.seeds.iter().find(|&&s| s > MAX_SEED) {
        return Err(CliError::Usage(format!("--seeds: {s} is above {MAX_SEED}")));
    }
    if let Some(n) = args
        .trajectories
        .iter()
        .find(|&&n| n == 0 || n as u64 > DEMO_SEED_STRIDE)
    {
        return Err(CliError::Usage(format!(
            "--trajectories: {n} is not in 1..={DEMO_SEED_STRIDE}"
        )));
    }
    if args.updates == Some(0) || args.episodes == Some(0) {
        return Err(CliError::Usage("--updates and --episodes must be at least 1".into()));
    }
    Ok(options)
}

/// `--job FILE`: runs that one job into the cache.
fn run_one_job(path: &Path, sweep: &SweepOptions, quiet: bool) -> Result<(), CliError> {
    let job = read_job(path)?;
    let report = sweep_with_bar(std::slice::from_ref(&job), sweep, quiet)?;
    out!(
        "{} {} ({})",
        report.records.first().map(|r| r.hash.as_str()).unwrap_or(""),
        if !report.executed.is_empty() {
            "done"
        } else if !report.shared.is_empty() {
            "shared"
        } else {
            "cached"
        },
        job.describe()
    )?;
    Ok(())
}

/// `--plan`: every job as a JSON line on stdout.
fn print_plan(jobs: &[Job]) -> Result<(), CliError> {
    let mut stdout = std::io::stdout().lock();
    for job in jobs {
        let line = serde_json::json!({"hash": job.hash()?, "run_hash": job.run_hash()?, "job": job});
        match writeln!(stdout, "{line}") {
            Ok(()) => {}
            // The reader stopped early (`| head`): nothing more to say.
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
            Err(source) => {
                return Err(CliError::Io {
                    path: "stdout".into(),
                    source,
                });
            }
        }
    }
    Ok(())
}

/// `--cached`: the results folder from the jobs already cached.
fn write_cached(jobs: &[Job], out: &Path) -> Result<(), CliError> {
    let part = cached_part(jobs, out)?;
    for (hash, reason) in &part.unusable {
        eprintln!("unusable {hash}: {reason}");
    }
    let outputs = write_partial_outputs(out, &part.records, part.not_cached())?;
    out!(
        "{} jobs: {} cached, {} missing, {} unusable, {} shared; nothing ran",
        part.records.len() + part.not_cached(),
        part.records.len(),
        part.missing.len(),
        part.unusable.len(),
        part.shared
    )?;
    print_outputs(out, &outputs)
}

/// The results folder's notes and what it holds, on stdout.
fn print_outputs(out: &Path, outputs: &Outputs) -> Result<(), CliError> {
    for note in &outputs.notes {
        out!("note: {note}")?;
    }
    out!(
        "{} (results.csv, results.json, summary.md, {} figures in figures/)",
        out.display(),
        outputs.figures.len()
    )?;
    Ok(())
}

/// [`run_sweep_with_progress`] with a bar of the jobs on stderr (unless
/// `quiet`).
fn sweep_with_bar(jobs: &[Job], options: &SweepOptions, quiet: bool) -> Result<SweepReport, CliError> {
    let bar = CountBar::new(
        !quiet,
        "{elapsed_precise} [{bar:30}] {pos}/{len} jobs (eta {eta}) {msg}",
    );
    let report = run_sweep_with_progress(jobs, options, &bar);
    bar.finish();
    Ok(report?)
}
