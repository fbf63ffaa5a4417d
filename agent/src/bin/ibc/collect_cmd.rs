//! `ibc collect`: demonstrations as Minari datasets, one per environment.

use std::path::PathBuf;

use clap::Args;
use ibc_agent::dataset::{CollectConfig, DatasetError, DemoMode, PolicyAction, WriteOptions, collect, dataset_dir};
use ibc_agent::envs::{Action, SpuriousConfig, Task, make};
use ibc_agent::experts::{Expert, shipped};
use ibc_agent::policy::{Policy, RandomPolicy};

use crate::{CliError, parse_spurious, parse_task};

/// Arguments of `ibc collect`.
#[derive(Debug, Args)]
pub struct CollectArgs {
    /// Task: cartpole, acrobot, lunarlander or lunarlandercontinuous (gymnasium
    /// ids such as CartPole-v1 work too).
    #[arg(long, value_parser = parse_task)]
    task: Task,
    /// Policy acting on the true state s: `expert` (the shipped expert),
    /// `random`, or the path of an expert file.
    #[arg(long, default_value = "expert")]
    policy: String,
    /// Episodes to roll out per environment; with --demos shared every
    /// environment's dataset holds the same trajectories (only the spurious
    /// dims differ).
    #[arg(long, value_name = "N", default_value_t = 20)]
    episodes: usize,
    /// Episode i resets with seed S + i; the random policy draws from S too.
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed: u64,
    /// `shared`: one rollout for every environment (episode i reset with
    /// seed S + i); `distinct`: each environment its own episodes, the one
    /// at position p of --env-indices resetting episode i with seed
    /// S + p * N + i (recorded in its metadata as "ibc_demos").
    #[arg(long, value_name = "MODE", default_value = "shared", value_parser = crate::train_cmd::parse_demos)]
    demos: DemoMode,
    /// Environment indices to write a dataset for, comma-separated (0 and 1
    /// train, 2 and up unseen).
    #[arg(long, value_name = "E,...", value_delimiter = ',', default_values_t = [0u32, 1])]
    env_indices: Vec<u32>,
    /// The injection scheme (inline JSON or a JSON file; SpuriousConfig's
    /// fields, defaults for the rest), e.g. '{"num_spurious": 0, "copycat":
    /// {}}' for de Haan's copycat case.
    #[arg(long, value_name = "JSON", value_parser = parse_spurious)]
    spurious: Option<SpuriousConfig>,
    /// Root folder of the datasets (what minari reads as
    /// MINARI_DATASETS_PATH).
    #[arg(long, value_name = "DIR", default_value = "datasets")]
    root: PathBuf,
    /// Dataset name: ids are ibc_gym/TASK/NAME-eE-vVERSION [default: the
    /// policy, expert or random].
    #[arg(long)]
    name: Option<String>,
    /// Dataset version.
    #[arg(long, default_value_t = 0)]
    version: u32,
    /// Replace datasets that already exist (otherwise they are an error).
    #[arg(long)]
    overwrite: bool,
}

/// Runs `ibc collect`.
pub fn run(args: &CollectArgs) -> Result<(), CliError> {
    if args.episodes == 0 {
        return Err(CliError::Usage("--episodes must be at least 1".into()));
    }
    let (mut policy, kind): (Box<dyn Policy>, &str) = match args.policy.as_str() {
        "expert" => (Box::new(shipped::load(args.task)?.policy()), "expert"),
        "random" => {
            let space = make(&ibc_agent::envs::EnvSpec::new(args.task))?.action_space().clone();
            (Box::new(RandomPolicy::new(space, args.seed)), "random")
        }
        path => (
            Box::new(
                Expert::load(std::path::Path::new(path))?
                    .require_task(args.task)?
                    .policy(),
            ),
            "expert",
        ),
    };
    let mut config = CollectConfig::new(args.task, args.name.as_deref().unwrap_or(kind), args.episodes);
    config.base_seed = args.seed;
    config.demos = args.demos;
    if let Some(sp) = &args.spurious {
        config.env.spurious = sp.clone();
    }
    config.env_indices = args.env_indices.clone();
    config.version = args.version;
    // All or nothing: every target is checked before anything is collected.
    for (i, e) in args.env_indices.iter().enumerate() {
        if args.env_indices[..i].contains(e) {
            return Err(CliError::Usage(format!("--env-indices lists environment {e} twice")));
        }
        let dir = dataset_dir(&args.root, &config.dataset_id(*e))?;
        if dir.exists() && !args.overwrite {
            return Err(DatasetError::AlreadyExists { path: dir }.into());
        }
    }
    crate::check_output_dir(&args.root)?;
    let mut act = |s: &[f32]| match policy.act(s) {
        Action::Discrete(a) => PolicyAction::Discrete(a),
        Action::Continuous(v) => PolicyAction::Continuous(v.to_vec()),
    };
    let datasets = collect(&config, &mut act)?;
    let options = WriteOptions {
        overwrite: args.overwrite,
    };
    for ds in &datasets {
        let path = ds.write(&args.root, options)?;
        let episodes = ds.episodes();
        let mean = episodes.iter().map(|e| e.rewards().iter().sum::<f64>()).sum::<f64>() / episodes.len() as f64;
        out!(
            "{}: {} episodes, {} steps, mean return {mean:.2} -> {}",
            ds.metadata().dataset_id,
            episodes.len(),
            ds.total_steps(),
            path.display()
        )?;
    }
    Ok(())
}
