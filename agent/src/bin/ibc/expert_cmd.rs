//! `ibc expert train` and `ibc expert eval`.

use std::path::PathBuf;

use clap::{Args, Subcommand};
use ibc_agent::envs::{EnvSpec, Task};
use ibc_agent::experts::dqn::{DqnConfig, evaluate_greedy, train_with_progress};
use ibc_agent::experts::{Evaluation, Expert, recipe, shipped};
use ibc_agent::policy::{EVAL_SEED, last_seed};

use crate::bars::CountBar;
use crate::{CliError, command_line, parse_task};

/// `ibc expert ...`.
#[derive(Debug, Subcommand)]
pub enum ExpertCommand {
    /// Train a DQN expert on the plain task and write its weights file.
    /// Without options this reproduces the shipped expert.
    Train(TrainArgs),
    /// Evaluate an expert greedily on the plain task: per-episode returns
    /// and mean ± std.
    Eval(EvalArgs),
}

/// Arguments of `ibc expert train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Task: cartpole, acrobot or lunarlander.
    #[arg(long, value_parser = parse_task)]
    task: Task,
    /// Where to write the expert file [default: experts/TASK.json, the
    /// shipped file's path relative to the current directory].
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Seed of the run (environment, initial weights, exploration and
    /// minibatches all derive from it) [default: the recipe's (0; LunarLander
    /// 1), or the --config file's].
    #[arg(long, value_name = "S")]
    seed: Option<u64>,
    /// Double DQN: the online network picks the bootstrap action.
    #[arg(long)]
    double: bool,
    /// The reference algorithm alone: stop at the moving-average target and
    /// keep the last network (no checkpoint selection).
    #[arg(long)]
    reference: bool,
    /// A JSON DqnConfig replacing the shipped recipe (missing fields take
    /// the paper's defaults, docs/experts.md; --seed, --double and
    /// --reference apply on top).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// No progress bar (it is also hidden when stderr is not a terminal).
    #[arg(long)]
    quiet: bool,
}

/// Arguments of `ibc expert eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// Task: cartpole, acrobot or lunarlander.
    #[arg(long, value_parser = parse_task)]
    task: Task,
    /// Expert file [default: the task's shipped expert, built into this
    /// binary].
    #[arg(long, value_name = "FILE")]
    weights: Option<PathBuf>,
    /// Number of episodes.
    #[arg(long, value_name = "K", default_value_t = 100)]
    episodes: usize,
    /// Episode i resets with seed S + i.
    #[arg(long, value_name = "S", default_value_t = EVAL_SEED)]
    seed: u64,
}

/// Runs `ibc expert ...`.
pub fn run(cmd: &ExpertCommand) -> Result<(), CliError> {
    match cmd {
        ExpertCommand::Train(a) => train_cmd(a),
        ExpertCommand::Eval(a) => eval_cmd(a),
    }
}

/// How the expert was trained, in words (its file's `notes`).
fn notes(config: &DqnConfig) -> String {
    // The notes are recorded in the expert file (the shipped experts carry
    // this very text, and their bytes are part of every job's hash), so
    // they keep their wording; "SPEC §5 DQN" is the paper's DQN of
    // docs/experts.md.
    if config.selection.episodes > 0 {
        format!(
            "SPEC §5 DQN plus checkpoint selection: every {} training episodes the greedy policy played {} \
             episodes reset with seeds {}, {}, ...; the network with the best mean was kept (the earliest on \
             ties). The selection seeds are disjoint from the evaluation seeds ({EVAL_SEED}, {}, ...).",
            config.selection.every,
            config.selection.episodes,
            config.selection.seed,
            config.selection.seed + 1,
            EVAL_SEED + 1,
        )
    } else {
        "SPEC §5 DQN alone: stopped at the moving-average target or max_episodes; the last network is kept.".into()
    }
}

fn train_cmd(a: &TrainArgs) -> Result<(), CliError> {
    let mut config = match &a.config {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|source| CliError::Io {
                path: path.clone(),
                source,
            })?;
            serde_json::from_str::<DqnConfig>(&text)
                .map_err(|e| CliError::Usage(format!("{}: not a DQN configuration: {e}", path.display())))?
        }
        None => recipe(a.task),
    };
    if let Some(s) = a.seed {
        config.seed = s;
    }
    config.double_dqn |= a.double;
    if a.reference {
        config.selection.episodes = 0;
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from(shipped::repo_path(a.task)));
    crate::check_output(&out)?;
    let config_json = serde_json::to_string(&config).map_err(|e| CliError::Usage(e.to_string()))?;
    eprintln!("training {} with {config_json}", a.task);

    let bar = CountBar::new(!a.quiet, "{elapsed_precise} [{bar:30}] ep {pos}/{len} | {msg}");
    let trained = train_with_progress(a.task, &config, &bar);
    bar.finish();
    let trained = trained?;
    let r = &trained.report;
    out!(
        "{}: {} episodes, {} steps, {} updates in {:.1} s ({:.0} steps/s; learning {:.1} s, {:.0} updates/s; \
         selection {:.1} s); moving average {:.2}, stop: {:?}",
        a.task,
        r.episodes,
        r.steps,
        r.updates,
        r.wall_seconds,
        r.steps as f64 / r.wall_seconds.max(1e-9),
        r.learn_seconds,
        r.updates as f64 / r.learn_seconds.max(1e-9),
        r.selection_seconds,
        r.final_avg_return,
        r.stop
    )?;
    if let Some(cp) = &r.selected {
        out!(
            "selected the checkpoint of episode {}: {:.2} ± {:.2} on {} selection episodes",
            cp.episode,
            cp.mean,
            cp.std,
            config.selection.episodes
        )?;
    }
    let notes = notes(&config);
    let mut expert = Expert::from_trained(trained, command_line(), notes);
    let eval = evaluate_greedy(&EnvSpec::new(a.task), &expert.q_net, 100, EVAL_SEED)?;
    out!(
        "greedy evaluation, 100 episodes, seeds {EVAL_SEED}..{}: {:.2} ± {:.2}",
        EVAL_SEED + 99,
        eval.mean,
        eval.std
    )?;
    expert.training.evaluation = Some(Evaluation {
        episodes: 100,
        seed: EVAL_SEED,
        mean: eval.mean,
        std: eval.std,
    });
    expert.save(&out)?;
    out!("wrote {}", out.display())?;
    Ok(())
}

fn eval_cmd(a: &EvalArgs) -> Result<(), CliError> {
    if a.episodes == 0 {
        return Err(CliError::Usage("--episodes must be at least 1".into()));
    }
    let (expert, name) = match &a.weights {
        Some(p) => (Expert::load(p)?.require_task(a.task)?, p.display().to_string()),
        None => (
            shipped::load(a.task)?,
            format!("built-in {}", shipped::repo_path(a.task)),
        ),
    };
    let last = last_seed(a.seed, a.episodes)?;
    let summary = evaluate_greedy(&EnvSpec::new(a.task), &expert.q_net, a.episodes, a.seed)?;
    out!(
        "{} expert {name}: greedy, {} episodes, seeds {}..{last}",
        a.task,
        a.episodes,
        a.seed
    )?;
    let returns: Vec<String> = summary.returns().iter().map(|r| format!("{r}")).collect();
    out!("returns: {}", returns.join(" "))?;
    out!("mean {:.2} ± {:.2}", summary.mean, summary.std)?;
    Ok(())
}
