//! `ibc eval`: a trained policy in training and unseen environments.

use std::io::Write;
use std::path::PathBuf;

use clap::Args;
use ibc_agent::envs::{EnvSpec, make};
use ibc_agent::experts::{ExpertError, shipped};
use ibc_agent::policy::{EVAL_SEED, EvalSummary, evaluate, evaluate_parallel};
use ibc_agent::policy::{PanelSummary, PolicyCheckpoint, RandomPolicy, References, SOLVED_SHARE_AT};
use ibc_agent::write_atomic;
use serde::Serialize;

use crate::CliError;

/// Arguments of `ibc eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// A policy file written by `ibc train`.
    #[arg(long, value_name = "FILE")]
    policy: PathBuf,
    /// Environments to evaluate in: comma-separated indices and inclusive
    /// ranges (`0,1,3`, `2..21` = 2 to 21, `2..=21` the same; at most
    /// 10,000) [default: the training environments and the unseen
    /// environment 3; the plain task for a policy trained on it].
    #[arg(long, value_name = "LIST", value_parser = parse_env_list)]
    env_index: Option<EnvList>,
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

/// The environments of `--env-index`, as [`ibc_agent::policy::parse_env_list`]
/// reads them.
#[derive(Debug, Clone)]
pub struct EnvList(pub(crate) Vec<u32>);

pub(crate) fn parse_env_list(s: &str) -> Result<EnvList, String> {
    ibc_agent::policy::parse_env_list(s)
        .map(EnvList)
        .map_err(|e| e.to_string())
}

/// The seed of the random reference policy's generator: the sweep's
/// reference jobs' seed, so `ibc eval`'s random score is theirs for the same
/// episodes and reset seeds.
const RANDOM_REFERENCE_SEED: u64 = 0;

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
    let targets: Vec<Option<u32>> = if let Some(EnvList(list)) = &args.env_index {
        list.iter().copied().map(Some).collect()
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
    let panel = match unseen_panel(&results) {
        Some(envs) => {
            let plain = EnvSpec {
                env_index: None,
                ..train_env.clone()
            };
            let refs = pool.install(|| references(&plain, args.episodes, args.seed))?;
            let panel = PanelSummary::new(&envs, refs, SOLVED_SHARE_AT).map_err(|e| CliError::Usage(e.to_string()))?;
            print_panel(&panel, &plain)?;
            Some(panel)
        }
        None => None,
    };
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "policy": args.policy,
            "method": checkpoint.method,
            "episodes": args.episodes,
            "seed": args.seed,
            "results": results,
            "panel": panel,
        }))
        .map_err(|e| CliError::Usage(e.to_string()))?;
        write_atomic(path, |w| w.write_all(text.as_bytes())).map_err(|source| CliError::Io {
            path: path.clone(),
            source,
        })?;
    }
    Ok(())
}

/// The unseen environments of `results` when there are two or more (a
/// panel), with their summaries.
fn unseen_panel(results: &[EnvResult]) -> Option<Vec<(u32, &EvalSummary)>> {
    let unseen: Vec<(u32, &EvalSummary)> = results
        .iter()
        .filter(|r| !r.training)
        .filter_map(|r| r.env_index.map(|e| (e, &r.summary)))
        .collect();
    (unseen.len() > 1).then_some(unseen)
}

/// The reference scores of the normalization, measured on the plain task
/// `plain` with the evaluation's episodes and reset seeds: the shipped
/// expert (as the sweep's expert job) and uniform random actions from one
/// generator stream (as its random job). `None` when the task has no
/// shipped expert.
fn references(plain: &EnvSpec, episodes: usize, seed: u64) -> Result<Option<References>, CliError> {
    let expert = match shipped::load(plain.task) {
        Ok(expert) => expert.policy(),
        Err(ExpertError::NotShipped(_)) => return Ok(None),
        Err(e) => return Err(e.into()),
    };
    let expert_score = evaluate_parallel(plain, &expert, episodes, seed)?.mean;
    let mut env = make(plain)?;
    let mut random = RandomPolicy::new(env.action_space().clone(), RANDOM_REFERENCE_SEED);
    let random_score = evaluate(env.as_mut(), &mut random, episodes, seed)?.mean;
    let source = format!(
        "measured on the plain task, {episodes} episodes from seed {seed}: shipped expert {}, \
         uniform random actions with generator seed {RANDOM_REFERENCE_SEED}",
        shipped::repo_path(plain.task)
    );
    Ok(References::new(expert_score, random_score, source))
}

/// The panel line (mean ± std over the unseen environments, the worst one,
/// the share solved) and the references it is normalized with.
fn print_panel(panel: &PanelSummary, plain: &EnvSpec) -> Result<(), CliError> {
    let label = format!("unseen panel ({} envs)", panel.envs.len());
    let solved = match (panel.count_at_threshold(), panel.share_at_threshold) {
        (Some(k), Some(share)) => format!(
            "{k}/{} ({share:.2}) at >= {} normalized",
            panel.envs.len(),
            panel.threshold
        ),
        _ => "not normalized".to_string(),
    };
    out!(
        "{label:>22}: {:9.2} ± {:7.2}  worst env {} ({:.2}), {solved}",
        panel.mean,
        panel.std,
        panel.worst.env_index,
        panel.worst.mean
    )?;
    match &panel.references {
        Some(r) => out!(
            "{:>22}: expert {:.2}, random {:.2} ({})",
            "references",
            r.expert,
            r.random,
            r.source
        ),
        None => out!(
            "{:>22}: none for {} (no shipped expert, or it does not score above random)",
            "references",
            plain.task
        ),
    }
}
