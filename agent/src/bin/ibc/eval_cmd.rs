//! `ibc eval`: a trained policy in training and unseen environments.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use ibc_agent::envs::EnvSpec;
use ibc_agent::policy::PolicyCheckpoint;
use ibc_agent::policy::{EVAL_SEED, EvalSummary, evaluate_parallel};
use ibc_agent::write_atomic;
use serde::Serialize;

use crate::CliError;

/// Arguments of `ibc eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A policy file written by `ibc train`.
    #[arg(long, value_name = "FILE")]
    policy: PathBuf,
    /// Environments to evaluate in, comma-separated [default: the training
    /// environments and the unseen environment 3; the plain task for a
    /// policy trained on it].
    #[arg(long, value_name = "E,...", value_delimiter = ',')]
    env_index: Vec<u32>,
    /// Episodes per environment.
    #[arg(long, value_name = "K", default_value_t = 100)]
    episodes: usize,
    /// Episode i resets with seed S + i.
    #[arg(long, value_name = "S", default_value_t = EVAL_SEED)]
    seed: u64,
    /// Worker threads, 1 to 1024 (results do not depend on it) [default:
    /// all cores].
    #[arg(long, value_name = "T", value_parser = crate::parse_threads)]
    threads: Option<usize>,
    /// Print every episode's return.
    #[arg(long)]
    returns: bool,
    /// Also write the results as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

#[derive(Debug, Serialize)]
struct EnvResult {
    env_index: Option<u32>,
    training: bool,
    summary: EvalSummary,
}

/// Runs `ibc eval`.
pub fn run(args: &EvalArgs) -> Result<(), CliError> {
    if args.episodes == 0 {
        return Err(CliError::Usage("--episodes must be at least 1".into()));
    }
    let checkpoint = PolicyCheckpoint::load(&args.policy)?;
    let Some(train_env) = checkpoint.env.clone() else {
        return Err(CliError::Usage(format!(
            "{} was trained on synthetic data: there is no environment to evaluate it in",
            args.policy.display()
        )));
    };
    let training_envs = checkpoint.training_envs();
    let targets: Vec<Option<u32>> = if !args.env_index.is_empty() {
        args.env_index.iter().copied().map(Some).collect()
    } else if train_env.env_index.is_none() {
        vec![None]
    } else {
        let mut t: Vec<Option<u32>> = training_envs.iter().copied().map(Some).collect();
        if !training_envs.contains(&3) {
            t.push(Some(3));
        }
        t
    };
    let specs: Vec<EnvSpec> = targets
        .iter()
        .map(|&e| checkpoint.env_spec(e).unwrap_or_else(|| train_env.clone()))
        .collect();
    for spec in &specs {
        checkpoint.check_env(spec)?;
    }
    if let Some(path) = &args.json {
        crate::check_output(path)?;
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .map_err(|e| CliError::Usage(format!("cannot start {:?} threads: {e}", args.threads)))?;
    let policy = checkpoint.policy();
    let mut results = Vec::new();
    out!(
        "{} ({}), {} episodes per environment from seed {}",
        args.policy.display(),
        checkpoint.method,
        args.episodes,
        args.seed
    )?;
    for (e, spec) in targets.into_iter().zip(specs) {
        let summary = pool.install(|| evaluate_parallel(&spec, &policy, args.episodes, args.seed))?;
        let training = e.is_some_and(|e| training_envs.contains(&e));
        let label = match e {
            None => "plain task".to_string(),
            Some(e) => format!("env {e} ({})", if training { "training" } else { "unseen" }),
        };
        out!("{label:>22}: {:9.2} ± {:7.2}", summary.mean, summary.std)?;
        if args.returns {
            let r: Vec<String> = summary.returns().iter().map(|r| format!("{r:.1}")).collect();
            out!("{:>22}  {}", "returns", r.join(" "))?;
        }
        results.push(EnvResult {
            env_index: e,
            training,
            summary,
        });
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "policy": args.policy,
            "method": checkpoint.method,
            "episodes": args.episodes,
            "seed": args.seed,
            "results": results,
        }))
        .map_err(|e| CliError::Usage(e.to_string()))?;
        write_atomic(path, |w| w.write_all(text.as_bytes())).map_err(|source| CliError::Io {
            path: path.clone(),
            source,
        })?;
    }
    Ok(())
}
