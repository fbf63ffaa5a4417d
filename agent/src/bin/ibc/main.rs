//! The `ibc` command: rollouts of any policy in any environment, the DQN
//! experts (training and evaluation), demonstration datasets, and the
//! offline learners (training and evaluation).

/// `println!` that returns a failed write to stdout as
/// [`CliError::Stdout`] instead of panicking (`ibc ... | head` closes the
/// pipe early; [`main`] then exits quietly, like other Unix tools).
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*).map_err($crate::CliError::Stdout)
    }};
}

mod bars;
mod collect_cmd;
mod eval_cmd;
mod expert_cmd;
mod gif;
mod reproduce_cmd;
mod rollout_cmd;
mod train_cmd;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use ibc_agent::dataset::DatasetError;
use ibc_agent::envs::{EnvError, SpuriousConfig, Task};
use ibc_agent::experts::ExpertError;
use ibc_agent::experts::dqn::DqnError;
use ibc_agent::methods::LearnError;
use ibc_agent::policy::CheckpointError;
use thiserror::Error;

/// The ibc toolkit: rollouts of any policy in any environment, and the DQN
/// experts that generate the demonstrations.
#[derive(Debug, Parser)]
#[command(name = "ibc", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a policy for some episodes: per-episode returns, mean ± std,
    /// optionally PNG frames or an animated GIF.
    Rollout(rollout_cmd::RolloutArgs),
    /// Train or evaluate the DQN experts.
    #[command(subcommand)]
    Expert(expert_cmd::ExpertCommand),
    /// Roll out a policy on the true state and write the demonstrations as
    /// Minari datasets, one per environment index.
    Collect(collect_cmd::CollectArgs),
    /// Train an offline learner (BC, BC+IRMv1, CCIL, IBC) on expert
    /// demonstrations and write a policy file.
    Train(train_cmd::TrainArgs),
    /// Evaluate a policy file in training and unseen environments.
    Eval(eval_cmd::EvalArgs),
    /// Run the paper's experiments (every method, N and seed on every task),
    /// cached per job, and write results.csv, results.json, summary.md and
    /// the figures.
    Reproduce(reproduce_cmd::ReproduceArgs),
}

/// Everything a subcommand can fail with.
#[derive(Debug, Error)]
pub enum CliError {
    /// An environment error.
    #[error(transparent)]
    Env(#[from] EnvError),
    /// An expert file error.
    #[error(transparent)]
    Expert(#[from] ExpertError),
    /// A training error.
    #[error(transparent)]
    Dqn(#[from] DqnError),
    /// A dataset error.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// An offline learner's error.
    #[error(transparent)]
    Learn(#[from] LearnError),
    /// A policy file error.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A file's contents are not what was expected (the cause names what).
    #[error("{}: {source}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// A sweep error.
    #[error(transparent)]
    Reproduce(#[from] ibc_agent::experiments::ReproduceError),
    /// Inconsistent arguments.
    #[error("{0}")]
    Usage(String),
    /// Standard output could not be written.
    #[error("stdout: {0}")]
    Stdout(std::io::Error),
}

/// Fails before any work is done if `path` could not be written (see
/// [`ibc_agent::check_writable`]).
pub fn check_output(path: &std::path::Path) -> Result<(), CliError> {
    ibc_agent::check_writable(path).map_err(|source| CliError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Fails before any work is done if files could not be written in `dir`.
pub fn check_output_dir(dir: &std::path::Path) -> Result<(), CliError> {
    ibc_agent::check_writable_dir(dir).map_err(|source| CliError::Io {
        path: dir.to_path_buf(),
        source,
    })
}

/// The most worker threads a command starts.
pub const MAX_THREADS: usize = 1024;

/// Parses a thread count: 1 to [`MAX_THREADS`].
pub fn parse_threads(s: &str) -> Result<usize, String> {
    match s.parse::<usize>() {
        Ok(n) if (1..=MAX_THREADS).contains(&n) => Ok(n),
        _ => Err(format!("expected a thread count from 1 to {MAX_THREADS}, got {s:?}")),
    }
}

/// Parses a task name (`cartpole`, `CartPole-v1`, `ibc_gym/Acrobot-v1`, ...).
pub fn parse_task(s: &str) -> Result<Task, String> {
    s.parse::<Task>().map_err(|e| e.to_string())
}

/// Parses an injection scheme given as inline JSON (`{"num_spurious": 0,
/// "copycat": {}}`) or as the path of a JSON file; fields left out keep
/// their defaults.
pub fn parse_spurious(s: &str) -> Result<SpuriousConfig, String> {
    let text = if s.trim_start().starts_with('{') {
        s.to_string()
    } else {
        std::fs::read_to_string(s).map_err(|e| format!("{s}: {e}"))?
    };
    serde_json::from_str(&text).map_err(|e| format!("invalid injection scheme: {e}"))
}

/// A JSON file's value (`--config` and `--job` files): an I/O error names
/// the file, bad JSON is a usage error naming it.
pub fn read_json_file(path: &std::path::Path) -> Result<serde_json::Value, CliError> {
    let text = std::fs::read_to_string(path).map_err(|source| CliError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| CliError::Usage(format!("{}: {e}", path.display())))
}

/// The command line as typed, with the program shown as `ibc` (recorded in
/// expert files so they say how to reproduce them).
pub fn command_line() -> String {
    let mut parts = vec!["ibc".to_string()];
    parts.extend(std::env::args().skip(1).map(|a| {
        if a.is_empty() || a.contains(char::is_whitespace) {
            format!("{a:?}")
        } else {
            a
        }
    }));
    parts.join(" ")
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Rollout(args) => rollout_cmd::run(&args),
        Command::Expert(cmd) => expert_cmd::run(&cmd),
        Command::Collect(args) => collect_cmd::run(&args),
        Command::Train(args) => train_cmd::run(&args),
        Command::Eval(args) => eval_cmd::run(&args),
        Command::Reproduce(args) => reproduce_cmd::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // The reader went away (`| head`): nothing left to tell anyone.
        Err(CliError::Stdout(e)) if e.kind() == std::io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
