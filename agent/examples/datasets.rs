//! Writes, reads and copies Minari datasets from the command line (the
//! Python test suite drives it to check this crate against minari).
//!
//! ```text
//! cargo run -p ibc-agent --example datasets -- collect --root DIR --task cartpole --env-indices 0,1,3
//! cargo run -p ibc-agent --example datasets -- dump --root DIR --id ibc_gym/cartpole/random-e0-v0
//! cargo run -p ibc-agent --example datasets -- copy --root DIR --id SRC --to-id DST
//! ```
//!
//! `collect` rolls out a seeded random policy (experts live elsewhere);
//! `dump` prints a dataset as JSON, observations widened to float64 so they
//! compare exactly.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use ibc_agent::dataset::space::{box_to_json, space_to_json};
use ibc_agent::dataset::{Actions, CollectConfig, Dataset, DatasetInfo, PolicyAction, WriteOptions, collect};
use ibc_agent::envs::{Pcg64, Space, Task};
use serde_json::{Value, json};

#[derive(Parser)]
#[command(about = "Write, read and copy Minari (arrow) datasets")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Roll out a seeded random policy once and write one dataset per environment index.
    Collect {
        /// The datasets root (Minari's MINARI_DATASETS_PATH).
        #[arg(long)]
        root: PathBuf,
        /// The task: cartpole, acrobot (or a gymnasium id).
        #[arg(long)]
        task: Task,
        /// Number of episodes.
        #[arg(long, default_value_t = 5)]
        episodes: usize,
        /// Episode i is reset with seed SEED + i.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The environment indices, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "0,1")]
        env_indices: Vec<u32>,
        /// The dataset name.
        #[arg(long, default_value = "random")]
        name: String,
        /// The dataset version.
        #[arg(long, default_value_t = 0)]
        version: u32,
        /// The time limit (default: the task's).
        #[arg(long)]
        max_episode_steps: Option<u32>,
        /// Seed of the random policy.
        #[arg(long, default_value_t = 12345)]
        policy_seed: u64,
        /// Noise std of the spurious dims (default 0.001).
        #[arg(long)]
        noise_std: Option<f64>,
        /// Leave out the environment indicator.
        #[arg(long)]
        no_indicator: bool,
        /// Number of spurious dims (default 3; 0 needs --copycat).
        #[arg(long)]
        num_spurious: Option<usize>,
        /// Previous-action dims (copycat), as a CopycatConfig JSON, e.g.
        /// `{}` or `{"envs": [0], "fill": -1.0}`.
        #[arg(long, value_name = "JSON")]
        copycat: Option<String>,
        /// CartPole's sutton_barto_reward.
        #[arg(long)]
        sutton_barto_reward: bool,
        /// Replace existing datasets.
        #[arg(long)]
        overwrite: bool,
        /// Also write the collected datasets, as `dump` prints them, to this file.
        #[arg(long)]
        dump: Option<PathBuf>,
    },
    /// Read a dataset and print it as JSON.
    Dump {
        /// The datasets root.
        #[arg(long)]
        root: PathBuf,
        /// The dataset id.
        #[arg(long)]
        id: String,
        /// Write to this file instead of stdout.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Read a dataset and write it again under another id.
    Copy {
        /// The datasets root.
        #[arg(long)]
        root: PathBuf,
        /// The dataset to read.
        #[arg(long)]
        id: String,
        /// The id to write it as.
        #[arg(long)]
        to_id: String,
        /// Replace an existing dataset.
        #[arg(long)]
        overwrite: bool,
    },
}

/// A dataset as JSON: ids, spaces, totals and every episode.
fn dump(ds: &Dataset) -> Value {
    let m = ds.metadata();
    let episodes: Vec<Value> = ds
        .episodes()
        .iter()
        .map(|ep| {
            let rows = |v: &[f32], dim: usize| -> Vec<Vec<f64>> {
                v.chunks(dim.max(1))
                    .map(|r| r.iter().map(|&x| f64::from(x)).collect())
                    .collect()
            };
            let actions = match ep.actions() {
                Actions::Discrete(a) => json!(a),
                Actions::Continuous { dim, values } => json!(rows(values, *dim)),
            };
            json!({
                "id": ep.id(),
                "seed": ep.seed(),
                "observations": rows(ep.observations(), ep.obs_dim()),
                "actions": actions,
                "rewards": ep.rewards(),
                "terminations": ep.terminations(),
                "truncations": ep.truncations(),
            })
        })
        .collect();
    json!({
        "dataset_id": ds.id(),
        "total_episodes": ds.total_episodes(),
        "total_steps": ds.total_steps(),
        "observation_space": box_to_json(&m.observation_space),
        "action_space": space_to_json(&m.action_space),
        "env_spec": m.env_spec.as_ref().map(|s| s.to_json()),
        "episodes": episodes,
    })
}

fn run(cli: Cli) -> Result<(), Box<dyn std::error::Error>> {
    match cli.command {
        Command::Collect {
            root,
            task,
            episodes,
            seed,
            env_indices,
            name,
            version,
            max_episode_steps,
            policy_seed,
            noise_std,
            no_indicator,
            num_spurious,
            copycat,
            sutton_barto_reward,
            overwrite,
            dump: dump_path,
        } => {
            let mut config = CollectConfig::new(task, name, episodes);
            config.base_seed = seed;
            config.env_indices = env_indices;
            config.version = version;
            config.env.max_episode_steps = max_episode_steps;
            config.env.cartpole.sutton_barto_reward = sutton_barto_reward;
            config.env.spurious.indicator = !no_indicator;
            if let Some(std) = noise_std {
                config.env.spurious.noise_std = std;
            }
            if let Some(k) = num_spurious {
                config.env.spurious.num_spurious = k;
            }
            if let Some(js) = copycat {
                config.env.spurious.copycat = Some(serde_json::from_str(&js)?);
            }
            config.info = DatasetInfo {
                algorithm_name: Some(format!("uniform random (policy seed {policy_seed})")),
                description: Some("random-policy demonstrations written by the ibc datasets example".into()),
                ..DatasetInfo::default()
            };
            let space = ibc_agent::envs::make(&config.env)?.action_space().clone();
            let mut rng = Pcg64::from_seed(policy_seed);
            let mut policy = |_: &[f32]| match &space {
                Space::Discrete(d) => PolicyAction::Discrete(d.sample(&mut rng)),
                Space::Box(b) => PolicyAction::Continuous(b.sample(&mut rng)),
            };
            let datasets = collect(&config, &mut policy)?;
            for ds in &datasets {
                let dir = ds.write(&root, WriteOptions { overwrite })?;
                println!("{}\t{}", ds.id(), dir.display());
            }
            if let Some(path) = dump_path {
                let all: Vec<Value> = datasets.iter().map(dump).collect();
                std::fs::write(path, serde_json::to_string(&json!({ "datasets": all }))?)?;
            }
        }
        Command::Dump { root, id, out } => {
            let text = serde_json::to_string(&dump(&Dataset::read(&root, &id)?))?;
            match out {
                Some(path) => std::fs::write(path, text)?,
                None => println!("{text}"),
            }
        }
        Command::Copy {
            root,
            id,
            to_id,
            overwrite,
        } => {
            let mut ds = Dataset::read(&root, &id)?;
            ds.metadata_mut().dataset_id = to_id;
            let dir = ds.write(&root, WriteOptions { overwrite })?;
            println!("{}\t{}", ds.id(), dir.display());
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
