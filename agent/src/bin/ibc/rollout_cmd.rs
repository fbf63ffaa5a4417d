//! `ibc rollout`.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::gif::GifEncoder;
use clap::Args;
use ibc_agent::envs::{Env, EnvSpec, Task, make};
use ibc_agent::experts::{Expert, shipped};
use ibc_agent::policy::PolicyCheckpoint;
use ibc_agent::policy::{EvalSummary, last_seed, run_episode};
use ibc_agent::policy::{Policy, RandomPolicy};
use ibc_agent::tasks;
use ibc_agent::write_atomic;

use crate::{CliError, parse_task};

/// Arguments of `ibc rollout`.
#[derive(Debug, Args)]
pub struct RolloutArgs {
    /// Task: cartpole, acrobot, lunarlander or lunarlandercontinuous (gymnasium
    /// ids such as CartPole-v1 work too).
    #[arg(long, value_parser = parse_task)]
    task: Task,
    /// Policy: `expert` (the task's shipped expert, built into this binary),
    /// `random` (uniformly random actions), or the path of an expert file or
    /// of a policy file written by `ibc train`.
    #[arg(long, default_value = "expert")]
    policy: String,
    /// Environment index of the spurious-correlate injection: 0 and 1 are
    /// the training environments, 2 and up unseen ones. Omitted: the plain
    /// task. Experts act on the true state s in every environment.
    #[arg(long, value_name = "E")]
    env_index: Option<u32>,
    /// Episodes to run [default: 10, or 1 when recording with --frames or
    /// --gif].
    #[arg(long, value_name = "K")]
    episodes: Option<usize>,
    /// Episode i resets with seed S + i; the random policy draws from S too.
    #[arg(long, value_name = "S", default_value_t = 0)]
    seed: u64,
    /// Write every frame as a PNG into DIR (created if missing), named
    /// epEEE_tTTTT.png (episode, step). The PNGs are uncompressed: about 0.7 MB per
    /// frame.
    #[arg(long, value_name = "DIR")]
    frames: Option<PathBuf>,
    /// Write an animated GIF of every episode to FILE.
    #[arg(long, value_name = "FILE")]
    gif: Option<PathBuf>,
    /// Frames per second of the GIF [default: the task's render fps,
    /// CartPole 50, Acrobot 15]. GIF delays count hundredths of a second,
    /// so the rate is rounded to 100/round(100/N).
    #[arg(long, value_name = "N")]
    fps: Option<u32>,
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> CliError + '_ {
    move |source| CliError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// An expert file or a policy file written by `ibc train` (told apart by
/// their `format` field), with the environment to run it in: a policy
/// file's own environment family (its injection scheme and arguments) in
/// environment `env_index`, or for an expert the task's default one.
fn load_policy_file(
    path: &Path,
    task: Task,
    env_index: Option<u32>,
) -> Result<(Box<dyn Policy>, String, EnvSpec), CliError> {
    let text = std::fs::read_to_string(path).map_err(io_err(path))?;
    let value = serde_json::from_str::<serde_json::Value>(&text).map_err(|e| CliError::File {
        path: path.to_path_buf(),
        source: format!("not a policy or expert file (invalid or truncated JSON: {e})").into(),
    })?;
    let format = value.get("format").and_then(|f| f.as_str()).map(str::to_string);
    if format.as_deref() == Some(ibc_agent::policy::FORMAT) {
        let cp = PolicyCheckpoint::from_json(&text).map_err(|source| CliError::File {
            path: path.to_path_buf(),
            source: Box::new(source),
        })?;
        if cp.task() != Some(task) {
            return Err(CliError::Usage(format!(
                "{} was trained on {}, not {task}",
                path.display(),
                cp.task()
                    .map_or_else(|| "synthetic data".to_string(), |t| t.to_string())
            )));
        }
        let name = format!("{} {}", cp.method, path.display());
        let spec = cp.env_spec(env_index).unwrap_or_else(|| default_spec(task, env_index));
        cp.check_env(&spec)?;
        return Ok((Box::new(cp.policy()), name, spec));
    }
    let expert = Expert::from_json(&text)
        .map_err(|source| CliError::File {
            path: path.to_path_buf(),
            source: Box::new(source),
        })?
        .require_task(task)?;
    Ok((
        Box::new(expert.policy()),
        format!("expert {}", path.display()),
        default_spec(task, env_index),
    ))
}

/// The task with its default arguments and injection, in environment `env_index`.
fn default_spec(task: Task, env_index: Option<u32>) -> EnvSpec {
    let mut spec = EnvSpec::new(task);
    spec.env_index = env_index;
    spec
}

/// The policy `--policy` names, its name for the log, and the
/// environment it acts in.
fn choose_policy(args: &RolloutArgs) -> Result<(Box<dyn Policy>, String, EnvSpec), CliError> {
    Ok(match args.policy.as_str() {
        "expert" => (
            Box::new(shipped::load(args.task)?.policy()),
            format!("expert (built-in {})", shipped::repo_path(args.task)),
            default_spec(args.task, args.env_index),
        ),
        "random" => {
            let spec = default_spec(args.task, args.env_index);
            let space = spec.action_space()?;
            (Box::new(RandomPolicy::new(space, args.seed)), "random".into(), spec)
        }
        path => load_policy_file(Path::new(path), args.task, args.env_index)?,
    })
}

/// Runs `ibc rollout`.
pub fn run(args: &RolloutArgs) -> Result<(), CliError> {
    let recording = args.frames.is_some() || args.gif.is_some();
    let episodes = args.episodes.unwrap_or(if recording { 1 } else { 10 });
    if episodes == 0 {
        return Err(CliError::Usage("--episodes must be at least 1".into()));
    }
    let fps = args.fps.unwrap_or_else(|| tasks::info(args.task).render_fps);
    if fps == 0 {
        return Err(CliError::Usage("--fps must be positive".into()));
    }
    let (mut policy, policy_name, spec) = choose_policy(args)?;
    let mut env = make(&spec)?;
    let where_ = match spec.injection()? {
        None => "plain task".to_string(),
        Some(inj) if inj.is_training => format!("training environment {}", inj.env_index),
        Some(inj) => format!("unseen environment {}", inj.env_index),
    };
    let last = last_seed(args.seed, episodes)?;
    out!(
        "{}, {where_}, policy {policy_name}, seeds {}..{last}",
        args.task,
        args.seed
    )?;

    if let Some(dir) = &args.frames {
        crate::check_output_dir(dir)?;
    }
    if let Some(path) = &args.gif {
        crate::check_output(path)?;
    }
    let mut gif: Option<GifEncoder<Vec<u8>>> = None;
    let delay_cs = (100.0 / f64::from(fps)).round().max(1.0) as u16;

    let mut results = Vec::new(); // grows: `episodes` comes from the user
    for ep in 0..episodes {
        let seed = args.seed + ep as u64;
        let mut t = 0usize;
        let mut record = |env: &dyn Env| -> Result<(), CliError> {
            if !recording {
                return Ok(());
            }
            let frame = env.render()?;
            if let Some(dir) = &args.frames {
                let path = dir.join(format!("ep{ep:03}_t{t:04}.png"));
                let png = frame.to_png();
                write_atomic(&path, |w| w.write_all(&png)).map_err(io_err(&path))?;
            }
            if let Some(path) = &args.gif {
                if gif.is_none() {
                    gif = Some(GifEncoder::new(Vec::new(), frame.width, frame.height, delay_cs).map_err(io_err(path))?);
                }
                if let Some(g) = gif.as_mut() {
                    g.add_frame(&frame).map_err(io_err(path))?;
                }
            }
            t += 1;
            Ok(())
        };
        let e = run_episode(env.as_mut(), policy.as_mut(), Some(seed), &mut record)?;
        out!(
            "episode {ep:3}  seed {seed:<6}  return {:9.2}  steps {:4}  {}",
            e.ret,
            e.length,
            if e.terminated { "terminated" } else { "truncated" }
        )?;
        results.push(e);
    }
    let summary = EvalSummary::new(args.seed, results);
    out!("mean {:.2} ± {:.2} over {episodes} episodes", summary.mean, summary.std)?;

    if let (Some(path), Some(g)) = (&args.gif, gif) {
        let frames = g.frames();
        let bytes = g.finish().map_err(io_err(path))?;
        write_atomic(path, |w| w.write_all(&bytes)).map_err(io_err(path))?;
        out!(
            "wrote {} ({frames} frames at {:.4} fps)",
            path.display(),
            100.0 / f64::from(delay_cs)
        )?;
    }
    if let Some(dir) = &args.frames {
        out!("wrote PNG frames to {}", dir.display())?;
    }
    Ok(())
}
