//! `ibc train`: an offline learner on expert demonstrations.

use std::path::{Path, PathBuf};

use clap::Args;
use ibc_agent::dataset::{Dataset, DemoMode, dataset_id};
use ibc_agent::envs::{SpuriousConfig, Task};
use ibc_agent::methods::{
    DemoSource, LearnError, Method, MethodConfig, MethodReport, PreparedRun, TrainRequest, Trained, train_with_progress,
};

use crate::bars::StageBars;
use crate::{CliError, command_line, parse_spurious, parse_task, read_json_file};

/// Arguments of `ibc train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The learner: bc, bc-irm, vrex, ccil, ibc, ibc-inv or icp.
    #[arg(long)]
    method: Method,
    /// Task with discrete actions: cartpole, acrobot or lunarlander (gymnasium
    /// ids such as CartPole-v1 work too).
    #[arg(long, value_parser = parse_task)]
    task: Task,
    /// Trajectories per training environment (the first N episodes of each
    /// environment's demonstrations).
    #[arg(long, value_name = "N", default_value_t = 10)]
    trajectories: usize,
    /// Training environments, comma-separated.
    #[arg(long, value_name = "E,...", value_delimiter = ',', default_values_t = [0u32, 1])]
    envs: Vec<u32>,
    /// The injection scheme (inline JSON or a JSON file; SpuriousConfig's
    /// fields, defaults for the rest), e.g. '{"num_spurious": 0, "copycat":
    /// {}}' for de Haan's copycat case: one dim holding the previous action.
    /// In-memory demonstrations only (datasets carry their own).
    #[arg(long, value_name = "JSON", value_parser = parse_spurious)]
    spurious: Option<SpuriousConfig>,
    /// Train on the plain task (true state only, no injection): the oracle
    /// line of the paper's figures. Ignores --envs.
    #[arg(long)]
    plain: bool,
    /// Read the demonstrations from Minari datasets under DIR (ids
    /// ibc_gym/TASK/NAME-eE-v0, as `ibc collect` writes them). Without it
    /// they are generated in memory from the shipped expert, exactly as
    /// `ibc collect --seed S` would write them.
    #[arg(long, value_name = "DIR")]
    data: Option<PathBuf>,
    /// Dataset name under --data.
    #[arg(long, default_value = "expert")]
    dataset_name: String,
    /// First reset seed of the in-memory demonstrations.
    #[arg(long, value_name = "S", default_value_t = 0)]
    demo_seed: u64,
    /// In-memory demonstrations: `shared` (every training environment gets
    /// the same expert episodes, episode i reset with seed S + i) or
    /// `distinct` (the environment at position p of --envs resets its
    /// episode i with seed S + p * N + i) [default: shared]. Not with --data
    /// (datasets carry their own) nor `distinct` with --plain (one
    /// environment).
    #[arg(long, value_name = "MODE", value_parser = parse_demos)]
    demos: Option<DemoMode>,
    /// A JSON file with the method's configuration (every field optional;
    /// see the "config" of any policy file). --seed and --updates override it.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Seed of initialization, minibatches and masks.
    #[arg(long)]
    seed: Option<u64>,
    /// Number of Adam updates of the policy [default: 10000] (IBC: its
    /// phase-3 policy; phase 1's updates are in --config).
    #[arg(long)]
    updates: Option<usize>,
    /// CCIL: the environment its graph selection interacts with [default: 3,
    /// the unseen environment, where de Haan et al. intervene].
    #[arg(long, value_name = "E")]
    selection_env: Option<u32>,
    /// Output policy file [default: policies/TASK-METHOD-nN-sSEED.json].
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// No progress bars (they show only on a terminal anyway).
    #[arg(long)]
    quiet: bool,
}

/// `shared` or `distinct`.
pub(crate) fn parse_demos(s: &str) -> Result<DemoMode, String> {
    s.parse()
}

fn read_config(method: Method, path: &Path) -> Result<MethodConfig, CliError> {
    let value = read_json_file(path)?;
    MethodConfig::from_json_fields(method, value).map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))
}

/// Runs `ibc train`.
pub fn run(args: &TrainArgs) -> Result<(), CliError> {
    if args.trajectories == 0 {
        return Err(CliError::Usage("--trajectories must be at least 1".into()));
    }
    if !args.plain && args.envs.is_empty() {
        return Err(CliError::Usage("--envs needs at least one environment".into()));
    }
    match (args.demos, &args.data, args.plain) {
        (Some(_), Some(_), _) => {
            return Err(CliError::Usage(
                "--demos shapes in-memory demonstrations; datasets carry their own".into(),
            ));
        }
        (Some(DemoMode::Distinct), None, true) => {
            return Err(CliError::Usage(
                "--demos distinct needs several training environments; --plain has one".into(),
            ));
        }
        _ => {}
    }
    if args.plain && args.data.is_some() {
        return Err(CliError::Usage(
            "--plain trains on in-memory demonstrations of the plain task; drop --data".into(),
        ));
    }
    if args.spurious.is_some() && (args.data.is_some() || args.plain) {
        return Err(CliError::Usage(
            "--spurious shapes in-memory demonstrations; datasets and --plain carry their own".into(),
        ));
    }
    let config = method_config(args)?;
    let source = match &args.data {
        Some(root) => DemoSource::Datasets(
            args.envs
                .iter()
                .map(|&e| Dataset::read(root, &dataset_id(args.task, &args.dataset_name, e, 0)))
                .collect::<Result<_, _>>()?,
        ),
        None => DemoSource::Expert {
            demo_seed: args.demo_seed,
            mode: args.demos.unwrap_or_default(),
            spurious: args.spurious.clone(),
        },
    };
    let request = TrainRequest {
        trajectories: args.trajectories,
        envs: args.envs.clone(),
        plain: args.plain,
        source,
        selection_env: args.selection_env,
        ..TrainRequest::new(args.task, config.clone())
    };
    // Refusals of the request are usage errors, before any output.
    let PreparedRun {
        demos,
        env,
        selection_env,
    } = request.prepare().map_err(|e| match e {
        LearnError::Data(reason) | LearnError::Config(reason) => CliError::Usage(reason),
        other => other.into(),
    })?;
    eprintln!(
        "training {} on {} rows ({} trajectories x environments {:?}), {} updates",
        args.method,
        demos.len(),
        args.trajectories,
        demos.env_indices(),
        config.updates()
    );
    let out = args.out.clone().unwrap_or_else(|| default_out(args, &config));
    crate::check_output(&out)?;
    let bars = StageBars::new(!args.quiet);
    let trained = train_with_progress(&demos, &config, Some(&env), selection_env, &command_line(), &bars);
    bars.finish();
    let Trained { checkpoint, report } = trained?;
    checkpoint.save(&out)?;
    print_report(&report)?;
    out!(
        "{} -> {} (training accuracy {:.4})",
        args.method,
        out.display(),
        report.headline().train_accuracy.map_or(f64::NAN, shown)
    )?;
    Ok(())
}

/// The method's configuration: `--config` or the defaults, then `--seed`
/// and `--updates`.
fn method_config(args: &TrainArgs) -> Result<MethodConfig, CliError> {
    let mut config = match &args.config {
        Some(path) => read_config(args.method, path)?,
        None => MethodConfig::default_for(args.method),
    };
    if let Some(seed) = args.seed {
        config.set_seed(seed);
    }
    if let Some(updates) = args.updates {
        config.set_updates(updates);
    }
    Ok(config)
}

/// `policies/TASK-METHOD[-plain]-nN-sSEED.json`.
fn default_out(args: &TrainArgs, config: &MethodConfig) -> PathBuf {
    PathBuf::from(format!(
        "policies/{}-{}{}-n{}-s{}.json",
        ibc_agent::tasks::info(args.task).name,
        args.method,
        if args.plain { "-plain" } else { "" },
        args.trajectories,
        config.seed()
    ))
}

/// A value as the JSON text it is in the policy file.
fn json(value: &impl serde::Serialize) -> serde_json::Value {
    serde_json::to_value(value).unwrap_or(serde_json::Value::Null)
}

/// A number as the policy file holds it: JSON has no NaN nor infinity
/// (they are written `null`), and those show as NaN.
fn shown(x: f64) -> f64 {
    if x.is_finite() { x } else { f64::NAN }
}

/// What a training-domain validation, CCIL's selection and IBC's phases
/// did, one line each.
fn print_report(report: &MethodReport) -> Result<(), CliError> {
    if let Some(grid) = &report.policy_fit().selection {
        let shown_points: Vec<String> = grid
            .points
            .iter()
            .map(|p| {
                format!(
                    "{:e}@{}: {:.3}",
                    p.penalty_weight, p.anneal_updates, p.mean_held_out_accuracy
                )
            })
            .collect();
        if let Some(chosen) = grid.points.get(grid.chosen) {
            out!(
                "training-domain validation ({} of {} rows held out): weight {:e}, anneal {} chosen of {}",
                grid.rows_held_out,
                grid.rows_kept + grid.rows_held_out,
                chosen.penalty_weight,
                chosen.anneal_updates,
                shown_points.join(", ")
            )?;
        }
    }
    match report {
        MethodReport::Bc(_) | MethodReport::BcIrm(_) | MethodReport::Vrex(_) => {}
        MethodReport::Ccil(r) => {
            let graph = &r.selection;
            out!(
                "graph selection: mode {}, {} episodes in environment {}, graph {}",
                json(&graph.mode),
                graph.episodes_used,
                json(&graph.env_index),
                json(&graph.graph)
            )?;
        }
        MethodReport::Icp(r) => {
            let accepted = r.candidates.iter().filter(|c| c.accepted).count();
            out!(
                "ICP: dims {}{} of {}, {accepted} of {} sets invariant at level {:.3e} ({} rows)",
                json(&r.dims),
                if r.fallback {
                    " (no invariant set: all read)"
                } else {
                    ""
                },
                json(&r.candidate_dims),
                r.candidates.len(),
                shown(r.level),
                r.rows
            )?;
        }
        MethodReport::Ibc(r) => {
            let (tests, level) = match (&r.parents, &r.invariance) {
                (Some(p), _) => (format!("{} collider tests", p.tests), p.level),
                (None, Some(inv)) => (
                    format!(
                        "{} of {} latent sets invariant",
                        inv.candidates.iter().filter(|c| c.accepted).count(),
                        inv.candidates.len()
                    ),
                    inv.level,
                ),
                (None, None) => ("no tests".to_string(), f64::NAN),
            };
            out!(
                "IBC: parents {} of {} latents{} ({tests} at level {:.3e}), identifiability MCC {}, \
                 encoder R^2 {:.3}{}, phases {:.1} s / {:.1} s / {:.1} s",
                json(&r.kept),
                r.phase1.latent_dim,
                if r.fallback { " (none found: all kept)" } else { "" },
                shown(level),
                r.identifiability
                    .as_ref()
                    .map(|m| m.mcc)
                    .filter(|m| m.is_finite())
                    .map_or_else(|| "n/a".to_string(), |m| format!("{m:.3}")),
                shown(r.encoder.r2),
                r.encoder_dims
                    .as_ref()
                    .map_or_else(String::new, |dims| format!(" on observation dims {}", json(dims))),
                shown(r.timings.phase1),
                shown(r.timings.phase2),
                shown(r.timings.phase3),
            )?;
        }
    }
    Ok(())
}
