//! `ibc train`: an offline learner on expert demonstrations.

use std::path::{Path, PathBuf};

use clap::Args;
use ibc_agent::data::Demonstrations;
use ibc_agent::dataset::{Dataset, DemoMode, dataset_id};
use ibc_agent::envs::{EnvSpec, SpuriousConfig, Task};
use ibc_agent::experts::shipped;
use ibc_agent::methods::{
    LearnError, Method, MethodConfig, MethodReport, Trained, check_width, demonstrations, train_with_progress,
};

use crate::bars::StageBars;
use crate::{CliError, command_line, parse_spurious, parse_task, read_json_file};

/// Arguments of `ibc train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The learner: bc, bc-irm, ccil or ibc.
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
    let tagged = serde_json::json!({"method": method.name(), "config": value});
    serde_json::from_value(tagged)
        .map_err(|e| CliError::Usage(format!("{}: not a {method} configuration: {e}", path.display())))
}

/// The environment family (task, arguments, injection scheme) that made
/// every dataset, which must be one and of `task`.
fn dataset_family(datasets: &[Dataset], task: Task) -> Result<EnvSpec, CliError> {
    let mut family: Option<(String, EnvSpec)> = None;
    for ds in datasets {
        let Some(gym) = ds.metadata().env_spec.as_ref() else {
            return Err(CliError::Usage(format!("{} records no env_spec", ds.id())));
        };
        let mut spec = gym.to_env_spec()?;
        spec.env_index = None;
        if spec.task != task {
            return Err(CliError::Usage(format!(
                "{} was collected on {}, --task is {task}",
                ds.id(),
                spec.task
            )));
        }
        match &family {
            None => family = Some((ds.id().to_string(), spec)),
            Some((first, f)) if *f != spec => {
                return Err(CliError::Usage(format!(
                    "{first} and {} were collected with different environment arguments or injection \
                     schemes: train on datasets of one family",
                    ds.id()
                )));
            }
            Some(_) => {}
        }
    }
    family
        .map(|(_, spec)| spec)
        .ok_or_else(|| CliError::Usage("no datasets given".into()))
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
    let config = method_config(args)?;
    let env_indices: Vec<u32> = if args.plain { Vec::new() } else { args.envs.clone() };
    let mut family = EnvSpec::new(args.task);
    if let Some(sp) = &args.spurious {
        if args.data.is_some() || args.plain {
            return Err(CliError::Usage(
                "--spurious shapes in-memory demonstrations; datasets and --plain carry their own".into(),
            ));
        }
        family.spurious = sp.clone();
    }
    let datasets = read_or_generate(args, &family, &env_indices)?;
    let refs: Vec<&Dataset> = datasets.iter().collect();
    let demos = Demonstrations::from_datasets(&refs, Some(args.trajectories))?;
    let mut env = match (
        &args.data,
        datasets.first().and_then(|d| d.metadata().env_spec.as_ref()),
    ) {
        // Datasets say which injection made them: all must say the same.
        (Some(_), Some(_)) => dataset_family(&datasets, args.task)?,
        _ => family,
    };
    env.env_index = env_indices.first().copied();
    // Training checks this too; checked here, it fails before any output.
    check_width(&demos, &env).map_err(|e| match e {
        LearnError::Data(reason) => CliError::Usage(reason),
        other => other.into(),
    })?;
    let selection_env = if args.plain {
        None
    } else {
        Some(args.selection_env.unwrap_or(3))
    };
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

/// The datasets under `--data`, or demonstrations of the shipped expert
/// generated in memory.
fn read_or_generate(args: &TrainArgs, family: &EnvSpec, env_indices: &[u32]) -> Result<Vec<Dataset>, CliError> {
    match &args.data {
        Some(root) => {
            if args.plain {
                return Err(CliError::Usage(
                    "--plain trains on in-memory demonstrations of the plain task; drop --data".into(),
                ));
            }
            Ok(env_indices
                .iter()
                .map(|&e| Dataset::read(root, &dataset_id(args.task, &args.dataset_name, e, 0)))
                .collect::<Result<_, _>>()?)
        }
        None => {
            let mut expert = shipped::load(args.task)?.policy();
            Ok(demonstrations(
                family,
                env_indices,
                args.trajectories,
                args.demo_seed,
                args.demos.unwrap_or_default(),
                &mut expert,
            )?)
        }
    }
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

/// What CCIL's selection and IBC's phases did, one line each.
fn print_report(report: &MethodReport) -> Result<(), CliError> {
    match report {
        MethodReport::Bc(_) | MethodReport::BcIrm(_) => {}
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
        MethodReport::Ibc(r) => {
            out!(
                "IBC: parents {} of {} latents{} ({} tests at level {:.3e}), identifiability MCC {}, \
                 encoder R^2 {:.3}, phases {:.1} s / {:.1} s / {:.1} s",
                json(&r.kept),
                r.phase1.latent_dim,
                if r.fallback { " (none found: all kept)" } else { "" },
                r.parents.tests,
                shown(r.parents.level),
                r.identifiability
                    .as_ref()
                    .map(|m| m.mcc)
                    .filter(|m| m.is_finite())
                    .map_or_else(|| "n/a".to_string(), |m| format!("{m:.3}")),
                shown(r.encoder.r2),
                shown(r.timings.phase1),
                shown(r.timings.phase2),
                shown(r.timings.phase3),
            )?;
        }
    }
    Ok(())
}
