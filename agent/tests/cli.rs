//! The `ibc` binary end to end: help, rollout output, PNG frames, GIFs,
//! expert training and evaluation, errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn ibc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ibc")).args(args).output().unwrap()
}

fn ok(args: &[&str]) -> String {
    let out = ibc(args);
    assert!(
        out.status.success(),
        "ibc {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

fn fails(args: &[&str]) -> String {
    let out = ibc(args);
    assert!(!out.status.success(), "ibc {args:?} should fail");
    String::from_utf8(out.stderr).unwrap()
}

/// A fresh scratch folder for one test.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("ibc-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The returns of `episode` lines and the `mean a ± b` line.
fn parse_rollout(stdout: &str) -> (Vec<f64>, f64, f64) {
    let returns = stdout
        .lines()
        .filter(|l| l.starts_with("episode"))
        .map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            let i = w.iter().position(|&x| x == "return").unwrap();
            w[i + 1].parse().unwrap()
        })
        .collect();
    let mean_line = stdout.lines().find(|l| l.starts_with("mean")).unwrap();
    let w: Vec<&str> = mean_line.split_whitespace().collect();
    (returns, w[1].parse().unwrap(), w[3].parse().unwrap())
}

#[test]
fn help_explains_every_flag() {
    let cases: [(&[&str], &[&str]); 5] = [
        (&["--help"], &["rollout", "expert", "collect", "train", "eval"]),
        (
            &["rollout", "--help"],
            &[
                "--task",
                "--policy",
                "--env-index",
                "--episodes",
                "--seed",
                "--frames",
                "--gif",
                "--fps",
            ],
        ),
        (
            &["expert", "train", "--help"],
            &[
                "--task",
                "--out",
                "--seed",
                "--double",
                "--reference",
                "--config",
                "--quiet",
            ],
        ),
        (
            &["expert", "eval", "--help"],
            &["--task", "--weights", "--episodes", "--seed"],
        ),
        (
            &["train", "--help"],
            &[
                "--method",
                "--task",
                "--trajectories",
                "--envs",
                "--data",
                "--demos",
                "--config",
                "--seed",
                "--updates",
                "--out",
                "--quiet",
            ],
        ),
    ];
    for (args, flags) in cases {
        let text = ok(args);
        for flag in flags {
            // Every flag appears with an explanation on its line or the next.
            let lines: Vec<&str> = text.lines().collect();
            let i = lines
                .iter()
                .position(|l| l.trim_start().starts_with(flag) || l.contains(&format!(" {flag}")))
                .unwrap_or_else(|| panic!("{args:?}: {flag} missing in\n{text}"));
            let words = |l: &str| {
                l.split_whitespace()
                    .filter(|w| !w.starts_with('-') && !w.starts_with('<'))
                    .count()
            };
            let described = words(lines[i]) >= 2 || lines.get(i + 1).is_some_and(|l| words(l) >= 2);
            assert!(described, "{args:?}: {flag} has no explanation:\n{text}");
        }
    }
}

#[test]
fn rollout_prints_returns_and_their_mean() {
    const ARGS: [&str; 9] = [
        "rollout",
        "--task",
        "cartpole",
        "--policy",
        "random",
        "--episodes",
        "4",
        "--seed",
        "7",
    ];
    let out = ok(&ARGS);
    assert!(
        out.starts_with("CartPole-v1, plain task, policy random, seeds 7..10"),
        "{out}"
    );
    let (returns, mean, std) = parse_rollout(&out);
    assert_eq!(returns.len(), 4);
    let m = returns.iter().sum::<f64>() / 4.0;
    let s = (returns.iter().map(|r| (r - m).powi(2)).sum::<f64>() / 4.0).sqrt();
    assert!((mean - m).abs() < 0.006 && (std - s).abs() < 0.006, "{out}");
    assert_eq!(out, ok(&ARGS), "reproducible from the seed");
}

#[test]
fn default_rollout_runs_the_builtin_expert_even_in_unseen_environments() {
    let out = ok(&["rollout", "--task", "cartpole"]);
    let (returns, mean, std) = parse_rollout(&out);
    assert_eq!(returns, vec![500.0; 10], "{out}");
    assert_eq!((mean, std), (500.0, 0.0));
    let out = ok(&[
        "rollout",
        "--task",
        "CartPole-v1",
        "--env-index",
        "3",
        "--episodes",
        "2",
    ]);
    assert!(out.contains("unseen environment 3"), "{out}");
    assert_eq!(parse_rollout(&out).0, vec![500.0; 2]);
    let out = ok(&["rollout", "--task", "acrobot", "--env-index", "1", "--episodes", "3"]);
    assert!(out.contains("training environment 1"), "{out}");
    assert!(parse_rollout(&out).0.iter().all(|&r| r > -500.0), "{out}");
}

#[test]
fn frames_and_gif_show_the_same_episode() {
    let dir = scratch("frames");
    let frames = dir.join("frames");
    let gif = dir.join("ep.gif");
    let out = ok(&[
        "rollout",
        "--task",
        "cartpole",
        "--policy",
        "random",
        "--seed",
        "3",
        "--frames",
        frames.to_str().unwrap(),
        "--gif",
        gif.to_str().unwrap(),
    ]);
    let (returns, _, _) = parse_rollout(&out);
    assert_eq!(returns.len(), 1, "one episode when recording");
    let steps = returns[0] as usize;
    // One frame after the reset and one per step.
    let mut pngs: Vec<PathBuf> = std::fs::read_dir(&frames).unwrap().map(|e| e.unwrap().path()).collect();
    pngs.sort();
    assert_eq!(pngs.len(), steps + 1);
    assert!(pngs[0].ends_with("ep000_t0000.png"));
    for p in &pngs {
        let b = std::fs::read(p).unwrap();
        assert_eq!(&b[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(&b[16..24], &[0, 0, 2, 88, 0, 0, 1, 144], "600x400 IHDR");
    }
    let bytes = std::fs::read(&gif).unwrap();
    assert_eq!(count_gif_frames(&bytes), steps + 1);
    check_with_pil(&gif, &pngs[0], steps + 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Walks the GIF's block structure without decoding any pixels: header,
/// logical screen, extensions and image descriptors with their sub-blocks,
/// trailer. Returns the number of images.
fn count_gif_frames(b: &[u8]) -> usize {
    assert_eq!(&b[..6], b"GIF89a");
    assert_eq!(u16::from_le_bytes([b[6], b[7]]), 600);
    assert_eq!(u16::from_le_bytes([b[8], b[9]]), 400);
    let mut pos = 13 + if b[10] & 0x80 != 0 { 3 << ((b[10] & 7) + 1) } else { 0 };
    let skip_sub_blocks = |pos: &mut usize| {
        while b[*pos] != 0 {
            *pos += usize::from(b[*pos]) + 1;
        }
        *pos += 1;
    };
    let mut frames = 0;
    loop {
        match b[pos] {
            0x21 => {
                pos += 2;
                skip_sub_blocks(&mut pos);
            }
            0x2c => {
                let flags = b[pos + 9];
                pos += 10;
                if flags & 0x80 != 0 {
                    pos += 3 << ((flags & 7) + 1);
                }
                assert!((2..=12).contains(&b[pos]), "LZW minimum code size");
                pos += 1;
                skip_sub_blocks(&mut pos);
                frames += 1;
            }
            0x3b => {
                assert_eq!(pos, b.len() - 1, "trailer is the last byte");
                return frames;
            }
            x => panic!("unexpected block 0x{x:02x} at {pos}"),
        }
    }
}

/// Decodes the GIF with Pillow and compares its first frame with the PNG
/// frame of the same step. Pillow is optional locally; CI (CI=true)
/// requires it (requirements-test.txt installs it).
fn check_with_pil(gif: &Path, first_png: &Path, frames: usize) {
    let have_pil = Command::new("python3")
        .args(["-c", "import PIL"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !have_pil {
        assert!(std::env::var_os("CI").is_none(), "CI needs Pillow for the GIF check");
        println!("Pillow not installed: GIF pixel check skipped");
        return;
    }
    let script = r#"
import sys
from PIL import Image, ImageChops, ImageSequence
gif = Image.open(sys.argv[1])
n = sum(1 for _ in ImageSequence.Iterator(gif))
assert n == int(sys.argv[3]), (n, sys.argv[3])
assert gif.size == (600, 400), gif.size
gif.seek(0)
first = gif.convert("RGB")
png = Image.open(sys.argv[2]).convert("RGB")
diff = ImageChops.difference(first, png)
far = sum(1 for px in diff.getdata() if max(px) > 24)
assert far < 100, far
print("ok", n, far)
"#;
    let out = Command::new("python3")
        .args([
            "-c",
            script,
            gif.to_str().unwrap(),
            first_png.to_str().unwrap(),
            &frames.to_string(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "Pillow check failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("ok"));
}

#[test]
fn expert_eval_reports_the_builtin_scores() {
    let out = ok(&["expert", "eval", "--task", "cartpole", "--episodes", "5"]);
    assert!(out.contains("built-in experts/cartpole.json"), "{out}");
    assert!(out.contains("returns: 500 500 500 500 500"), "{out}");
    assert!(out.trim_end().ends_with("mean 500.00 ± 0.00"), "{out}");
}

#[test]
fn bad_arguments_and_files_fail_clearly() {
    let e = fails(&["rollout", "--task", "pendulum"]);
    assert!(e.contains("unknown task"), "{e}");
    let e = fails(&["rollout", "--task", "cartpole", "--policy", "/nonexistent/expert.json"]);
    assert!(e.contains("/nonexistent/expert.json"), "{e}");
    let dir = scratch("bad");
    let cut = dir.join("cut.json");
    let text = ibc_agent::experts::shipped::json(ibc_agent::envs::Task::Acrobot).unwrap();
    std::fs::write(&cut, &text[..text.len() / 2]).unwrap();
    let e = fails(&[
        "expert",
        "eval",
        "--task",
        "acrobot",
        "--weights",
        cut.to_str().unwrap(),
    ]);
    assert!(e.contains("truncated expert file"), "{e}");
    let whole = dir.join("acrobot.json");
    std::fs::write(&whole, text).unwrap();
    let e = fails(&["rollout", "--task", "cartpole", "--policy", whole.to_str().unwrap()]);
    assert!(e.contains("expert is for Acrobot-v1, not CartPole-v1"), "{e}");
    let e = fails(&["rollout", "--task", "cartpole", "--episodes", "0"]);
    assert!(e.contains("--episodes"), "{e}");
    let e = fails(&[
        "rollout",
        "--task",
        "cartpole",
        "--episodes",
        "2",
        "--seed",
        &u64::MAX.to_string(),
    ]);
    assert!(e.contains("do not fit"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `expert train` writes a loadable file, and its weights do not depend on
/// the number of threads rayon may use (burn's Flex backend is built
/// without threads; this guards against that changing).
#[test]
fn expert_train_is_independent_of_the_thread_count() {
    let dir = scratch("train");
    let config = dir.join("small.json");
    std::fs::write(
        &config,
        r#"{"max_episodes": 30, "selection": {"episodes": 5, "every": 10}}"#,
    )
    .unwrap();
    let mut layers = Vec::new();
    for threads in ["1", "2"] {
        let out = dir.join(format!("e{threads}.json"));
        let o = Command::new(env!("CARGO_BIN_EXE_ibc"))
            .args(["expert", "train", "--task", "cartpole", "--quiet", "--seed", "5"])
            .args(["--config", config.to_str().unwrap(), "--out", out.to_str().unwrap()])
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(stdout.contains("30 episodes"), "{stdout}");
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        assert_eq!(v["config"]["seed"], 5);
        assert_eq!(v["training"]["checkpoints"].as_array().unwrap().len(), 3);
        layers.push(v["layers"].clone());
        let eval = ok(&[
            "expert",
            "eval",
            "--task",
            "cartpole",
            "--weights",
            out.to_str().unwrap(),
            "--episodes",
            "3",
        ]);
        assert!(eval.contains("mean"), "{eval}");
    }
    assert_eq!(layers[0], layers[1]);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn collect_writes_one_dataset_per_environment() {
    use ibc_agent::dataset::{Actions, Dataset};
    let dir = scratch("collect");
    let root = dir.to_str().unwrap();
    let args = [
        "collect",
        "--task",
        "cartpole",
        "--episodes",
        "3",
        "--env-indices",
        "0,3",
        "--root",
        root,
    ];
    let out = ok(&args);
    assert_eq!(out.lines().count(), 2, "{out}");
    let e0 = Dataset::read(&dir, "ibc_gym/cartpole/expert-e0-v0").unwrap();
    let e3 = Dataset::read(&dir, "ibc_gym/cartpole/expert-e3-v0").unwrap();
    assert_eq!(e0.episodes().len(), 3);
    for (a, b) in e0.episodes().iter().zip(e3.episodes()) {
        // The same raw trajectory: the shipped expert balances 500 steps.
        assert_eq!(a.rewards().iter().sum::<f64>(), 500.0);
        assert_eq!(a.rewards(), b.rewards());
        let (Actions::Discrete(x), Actions::Discrete(y)) = (a.actions(), b.actions()) else {
            panic!("CartPole actions are discrete");
        };
        assert_eq!(x, y);
        // Only the spurious dims differ: the first 4 of 8 are the true state.
        assert_eq!(a.obs_dim(), 8);
        assert_eq!(a.observation(10).unwrap()[..4], b.observation(10).unwrap()[..4]);
        assert_ne!(a.observation(10).unwrap()[4..7], b.observation(10).unwrap()[4..7]);
    }
    // An existing dataset is never replaced unless asked.
    let err = fails(&args);
    assert!(err.contains("exists"), "{err}");
    let mut again = args.to_vec();
    again.push("--overwrite");
    ok(&again);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn train_eval_and_rollout_a_learned_policy() {
    let dir = scratch("train");
    let data = dir.join("data");
    ok(&[
        "collect",
        "--task",
        "cartpole",
        "--episodes",
        "2",
        "--root",
        data.to_str().unwrap(),
    ]);
    let policy = dir.join("bc.json");
    let out = ok(&[
        "train",
        "--method",
        "bc",
        "--task",
        "cartpole",
        "--trajectories",
        "2",
        "--updates",
        "200",
        "--data",
        data.to_str().unwrap(),
        "--out",
        policy.to_str().unwrap(),
    ]);
    assert!(out.contains("bc ->"), "{out}");
    let cp = ibc_agent::policy::PolicyCheckpoint::load(&policy).unwrap();
    assert_eq!(
        cp.report["rows"], 2000,
        "2 expert episodes of 500 steps in each of 2 environments"
    );
    assert!(cp.command.starts_with("ibc train --method bc"), "{}", cp.command);

    // In-memory demonstrations (seed 0) are what `ibc collect` wrote.
    let mem = dir.join("bc-mem.json");
    ok(&[
        "train",
        "--method",
        "bc",
        "--task",
        "cartpole",
        "--trajectories",
        "2",
        "--updates",
        "200",
        "--out",
        mem.to_str().unwrap(),
        "--quiet",
    ]);
    let cp_mem = ibc_agent::policy::PolicyCheckpoint::load(&mem).unwrap();
    assert_eq!(
        cp_mem.net, cp.net,
        "same demonstrations, same seed, same weights (with or without progress bars)"
    );

    let json = dir.join("eval.json");
    let out = ok(&[
        "eval",
        "--policy",
        policy.to_str().unwrap(),
        "--episodes",
        "3",
        "--returns",
        "--json",
        json.to_str().unwrap(),
    ]);
    for label in ["env 0 (training)", "env 1 (training)", "env 3 (unseen)", "returns"] {
        assert!(out.contains(label), "{label} missing from {out}");
    }
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["results"].as_array().unwrap().len(), 3);
    let one = ok(&[
        "eval",
        "--policy",
        policy.to_str().unwrap(),
        "--episodes",
        "3",
        "--env-index",
        "3",
        "--threads",
        "1",
    ]);
    let two = ok(&[
        "eval",
        "--policy",
        policy.to_str().unwrap(),
        "--episodes",
        "3",
        "--env-index",
        "3",
        "--threads",
        "2",
    ]);
    assert_eq!(one, two, "results do not depend on the thread count");

    let (returns, _, _) = parse_rollout(&ok(&[
        "rollout",
        "--task",
        "cartpole",
        "--policy",
        policy.to_str().unwrap(),
        "--env-index",
        "3",
        "--episodes",
        "3",
    ]));
    let eval3: Vec<f64> = serde_json::from_value(v["results"][2]["summary"]["episodes"].clone())
        .map(|e: Vec<serde_json::Value>| e.iter().map(|x| x["ret"].as_f64().unwrap()).collect())
        .unwrap();
    assert_eq!(returns, eval3, "rollout and eval run the same episodes");

    // Errors name the problem.
    let err = fails(&["rollout", "--task", "acrobot", "--policy", policy.to_str().unwrap()]);
    assert!(err.contains("trained on CartPole-v1"), "{err}");
    std::fs::write(dir.join("cut.json"), &std::fs::read_to_string(&policy).unwrap()[..200]).unwrap();
    let err = fails(&["eval", "--policy", dir.join("cut.json").to_str().unwrap()]);
    assert!(err.contains("truncated policy file"), "{err}");
    let err = fails(&["train", "--method", "dagger", "--task", "cartpole"]);
    assert!(err.contains("unknown method"), "{err}");
    let err = fails(&[
        "train",
        "--method",
        "bc",
        "--task",
        "cartpole",
        "--trajectories",
        "3",
        "--data",
        data.to_str().unwrap(),
    ]);
    assert!(err.contains("has 2 episodes, 3 asked for"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// ibc-inv's phase 3 as it ships, under a `--config` that sets only the
/// budgets: the encoder on ICP's dims and plain BC trained on its outputs.
/// The summary line names the dims the encoder reads, and the file keeps
/// both choices.
#[test]
fn train_ibc_inv_with_the_encoder_on_icp_dims() {
    let dir = scratch("ibc-inv-deployed");
    let config = dir.join("small.json");
    std::fs::write(
        &config,
        r#"{"phase1": {"updates": 200, "eval_every": 50}, "phase2_rows": 1000,
            "policy": {"updates": 300}, "encoder": {"updates": 200}}"#,
    )
    .unwrap();
    let policy = dir.join("ibc-inv.json");
    let out = ok(&[
        "train",
        "--method",
        "ibc-inv",
        "--task",
        "cartpole",
        "--trajectories",
        "2",
        "--demos",
        "distinct",
        "--config",
        config.to_str().unwrap(),
        "--out",
        policy.to_str().unwrap(),
    ]);
    let cp = ibc_agent::policy::PolicyCheckpoint::load(&policy).unwrap();
    assert_eq!(cp.method, ibc_agent::policy::Method::IbcInv);
    let dims = cp.report["encoder_dims"].clone();
    assert!(dims.is_array(), "{}", cp.report);
    assert!(
        out.contains(&format!("on observation dims {dims}")),
        "{dims} missing from {out}"
    );
    assert_eq!(cp.config["config"]["encoder_inputs"]["rule"], "invariance");
    assert_eq!(cp.config["config"]["policy_trained_on"], "encoder_outputs");
    assert_eq!(cp.config["config"]["policy"]["irm"], serde_json::Value::Null);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn train_and_eval_ibc() {
    let dir = scratch("ibc");
    let config = dir.join("small.json");
    std::fs::write(
        &config,
        r#"{"phase1": {"updates": 200, "eval_every": 50}, "phase2_rows": 1000,
            "policy": {"updates": 300}, "encoder": {"updates": 200}}"#,
    )
    .unwrap();
    let policy = dir.join("ibc.json");
    let out = ok(&[
        "train",
        "--method",
        "ibc",
        "--task",
        "cartpole",
        "--trajectories",
        "1",
        "--seed",
        "4",
        "--config",
        config.to_str().unwrap(),
        "--out",
        policy.to_str().unwrap(),
    ]);
    assert!(out.contains("IBC: parents"), "{out}");
    assert!(out.contains("identifiability MCC"), "{out}");
    let cp = ibc_agent::policy::PolicyCheckpoint::load(&policy).unwrap();
    assert_eq!(cp.method, ibc_agent::policy::Method::Ibc);
    // --seed reaches every phase; the file keeps the whole config.
    for p in [
        "/config/phase1/seed",
        "/config/parents/fcit/seed",
        "/config/policy/seed",
        "/config/encoder/seed",
    ] {
        assert_eq!(cp.config.pointer(p), Some(&serde_json::json!(4)), "{p}");
    }
    assert_eq!(cp.config["config"]["phase1"]["updates"], 200);
    assert_eq!(cp.report["phase2_rows"], 1000);
    assert_eq!(cp.training_envs(), vec![0, 1]);
    let out = ok(&["eval", "--policy", policy.to_str().unwrap(), "--episodes", "2"]);
    for label in ["env 0 (training)", "env 1 (training)", "env 3 (unseen)"] {
        assert!(out.contains(label), "{label} missing from {out}");
    }
    let err = fails(&[
        "train",
        "--method",
        "ibc",
        "--task",
        "cartpole",
        "--config",
        dir.join("missing.json").to_str().unwrap(),
    ]);
    assert!(err.contains("missing.json"), "{err}");
    std::fs::write(&config, r#"{"phase1": {"projections": 0}}"#).unwrap();
    let err = fails(&[
        "train",
        "--method",
        "ibc",
        "--task",
        "cartpole",
        "--trajectories",
        "1",
        "--config",
        config.to_str().unwrap(),
    ]);
    assert!(err.contains("projections"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A reader that goes away (`ibc rollout ... | head -1`) ends the command
/// quietly: exit code 0 and no panic message, like other Unix tools.
#[test]
fn closed_stdout_is_not_a_panic() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_ibc"))
        .args("rollout --task cartpole --policy random --episodes 2000".split(' '))
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Read one line, then close the pipe while 2000 episode lines remain.
    let mut stdout = child.stdout.take().unwrap();
    let mut first = [0u8; 1];
    std::io::Read::read_exact(&mut stdout, &mut first).unwrap();
    drop(stdout);
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {stderr}", out.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
}

/// A policy runs only in environments of its own shape; outputs, counts and
/// dataset families are checked before any work, never a panic or abort.
#[test]
fn mismatches_and_bad_outputs_fail_before_any_work() {
    let train_fails = |task: &str, extra: &[&str]| {
        let mut args = vec![
            "train",
            "--method",
            "bc",
            "--task",
            task,
            "--trajectories",
            "1",
            "--quiet",
        ];
        args.extend_from_slice(extra);
        fails(&args)
    };
    let collect = |succeeds: bool, extra: &[&str]| {
        let mut args = vec!["collect", "--task", "cartpole", "--episodes", "1"];
        args.extend_from_slice(extra);
        if succeeds { ok(&args) } else { fails(&args) }
    };
    let dir = scratch("mismatch");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let policy = dir.join("bc.json");
    let plain = dir.join("plain.json");
    for (out, extra) in [(&policy, None), (&plain, Some("--plain"))] {
        let mut args = vec!["train", "--method", "bc", "--task", "cartpole", "--trajectories", "1"];
        args.extend(["--updates", "20", "--quiet"]);
        args.extend(extra);
        let out = s(out);
        args.extend(["--out", &out]);
        ok(&args);
    }
    // An 8-dim policy on the plain task, a 4-dim one in environment 0.
    let e = fails(&["rollout", "--task", "cartpole", "--policy", &s(&policy)]);
    assert!(
        e.contains("does not fit CartPole-v1 (plain task)") && !e.contains("panicked"),
        "{e}"
    );
    let e = fails(&["eval", "--policy", &s(&plain), "--env-index", "0", "--episodes", "1"]);
    assert!(
        e.contains("does not fit CartPole-v1 environment 0") && !e.contains("panicked"),
        "{e}"
    );
    // The policy's own injection scheme is the one rolled out.
    let out = ok(&[
        "rollout",
        "--task",
        "cartpole",
        "--policy",
        &s(&policy),
        "--env-index",
        "1",
        "--episodes",
        "1",
    ]);
    assert!(out.contains("training environment 1"), "{out}");
    // A file whose header disagrees with its environment is refused on load.
    let text = std::fs::read_to_string(&policy).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["env"]["spurious"]["indicator"] = serde_json::json!(false);
    let edited = dir.join("edited.json");
    std::fs::write(&edited, v.to_string()).unwrap();
    let e = fails(&["eval", "--policy", &s(&edited), "--episodes", "1"]);
    assert!(
        e.contains("edited.json") && e.contains("observes 7 dims, the policy reads 8"),
        "{e}"
    );
    // A truncated policy file is named as such, with its path.
    let cut = dir.join("cut.json");
    std::fs::write(&cut, &text[..300]).unwrap();
    let e = fails(&[
        "rollout",
        "--task",
        "cartpole",
        "--policy",
        &s(&cut),
        "--env-index",
        "0",
    ]);
    assert!(
        e.contains("cut.json") && e.contains("not a policy or expert file"),
        "{e}"
    );
    let e = fails(&["eval", "--policy", &s(&cut)]);
    assert!(e.contains("cut.json: truncated policy file"), "{e}");

    // Unwritable outputs fail at once (a file stands where a folder should).
    let blocker = dir.join("blocker");
    std::fs::write(&blocker, b"x").unwrap();
    let inside = s(&blocker.join("p.json"));
    let e = train_fails("cartpole", &["--out", &inside]);
    assert!(e.contains("blocker") && !e.contains("bc ->"), "{e}");
    let e = fails(&["eval", "--policy", &s(&policy), "--episodes", "1", "--json", &inside]);
    assert!(e.contains("blocker"), "{e}");
    // Absurd counts are errors, not aborts.
    let e = fails(&["eval", "--policy", &s(&policy), "--threads", "5000"]);
    assert!(e.contains("thread count from 1 to 1024"), "{e}");
    let big = dir.join("big.json");
    std::fs::write(&big, r#"{"batch_size": 100000000}"#).unwrap();
    let e = train_fails("cartpole", &["--config", &s(&big)]);
    assert!(e.contains("batch_size must be at most"), "{e}");
    // Penalty configurations: each error names the field or the method.
    let penalty_fails = |method: &str, json: &str| {
        let file = dir.join(format!("{method}-penalty.json"));
        std::fs::write(&file, json).unwrap();
        fails(&[
            "train",
            "--method",
            method,
            "--task",
            "cartpole",
            "--trajectories",
            "1",
            "--quiet",
            "--config",
            &s(&file),
        ])
    };
    let e = penalty_fails("vrex", r#"{"irm": {"kind": "irmv1"}}"#);
    assert!(e.contains("kind must be \"vrex\""), "{e}");
    let e = penalty_fails("bc-irm", r#"{"irm": {"kind": "vrex"}}"#);
    assert!(e.contains("--method vrex"), "{e}");
    let e = penalty_fails("bc-irm", r#"{"irm": {"schedule": "domainbed"}}"#);
    assert!(e.contains("rescale false"), "{e}");
    let e = penalty_fails("bc-irm", r#"{"irm": {"schedule": "domain_bed"}}"#);
    assert!(e.contains("domain_bed"), "{e}");
    let e = penalty_fails("vrex", r#"{"irm": {"selection": {"holdout": 1.5}}}"#);
    assert!(e.contains("holdout must be in (0, 1)"), "{e}");

    // collect: every target is checked before anything is written.
    let root = dir.join("ds");
    let e = collect(false, &["--env-indices", "0,0", "--root", &s(&root)]);
    assert!(e.contains("environment 0 twice"), "{e}");
    collect(true, &["--env-indices", "1", "--root", &s(&root)]);
    let e = collect(false, &["--env-indices", "2,1", "--root", &s(&root)]);
    assert!(e.contains("expert-e1-v0: a dataset already exists"), "{e}");
    assert!(
        !root.join("ibc_gym/cartpole/expert-e2-v0").exists(),
        "e2 was written before the check"
    );
    // train --data: datasets of two injection schemes are not one family.
    let noisy = r#"{"noise_std": 0.5}"#;
    collect(true, &["--env-indices", "0", "--root", &s(&root), "--spurious", noisy]);
    let e = train_fails("cartpole", &["--data", &s(&root)]);
    assert!(
        e.contains("different environment arguments or injection schemes"),
        "{e}"
    );
    let e = train_fails("acrobot", &["--data", &s(&root)]);
    assert!(
        e.contains("ibc_gym/acrobot/expert-e0-v0") && !e.contains("panicked"),
        "{e}"
    );
    // reproduce --plan lists only jobs that can run.
    let plan = ["reproduce", "--tasks", "cartpole", "--methods", "bc", "--plan"];
    let e = fails(&[&plan[..], &["--seeds", "900"]].concat());
    assert!(e.contains("--seeds: 900 is above 899"), "{e}");
    let e = fails(&[&plan[..], &["--trajectories", "1001"]].concat());
    assert!(e.contains("--trajectories: 1001"), "{e}");
    let e = fails(&[&plan[..], &["--updates", "0"]].concat());
    assert!(e.contains("--updates and --episodes"), "{e}");
    let e = fails(&[&plan[..], &["--penalty-schedules", "domain_bed"]].concat());
    assert!(e.contains("unknown penalty schedule"), "{e}");
    // The panel protocol's options, checked before planning.
    let panel = [&plan[..], &["--protocol", "panel"]].concat();
    for (extra, message) in [
        (&["--panel", "0..5"][..], "panel environment 0 is a training mixing"),
        (&["--panel", "5..2"][..], "reversed"),
        (&["--panel", ""][..], "empty item"),
        (&["--panel", "2,3,3"][..], "listed twice"),
        (&["--train-envs", "1"][..], "1 training environments"),
        (&["--train-envs", "17"][..], "17 training environments"),
    ] {
        let e = fails(&[&panel[..], extra].concat());
        assert!(e.contains(message), "{extra:?}: {e}");
    }
    let e = fails(&[&plan[..], &["--panel", "2..5"]].concat());
    assert!(e.contains("belongs to the panel protocol"), "{e}");
    let e = fails(&[&plan[..], &["--protocol", "panels"]].concat());
    assert!(e.contains("unknown protocol"), "{e}");
    let listed = ok(&[&panel[..], &["--panel", "2..4", "--train-envs", "3"]].concat());
    let bc = listed
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .find(|l| l["job"]["label"] == "bc")
        .unwrap();
    assert_eq!(bc["job"]["env"]["unseen_envs"], serde_json::json!([2, 3, 4]));
    assert_eq!(bc["job"]["env"]["train_envs"], serde_json::json!([0, 1, 5]));
    assert_eq!(bc["job"]["env"]["demos"], "distinct");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// `--env-index` lists are checked before anything is loaded: every error
/// names the list, exits as the other usage errors (`--threads 5000`), and
/// comes before the (missing) policy file is read.
#[test]
fn eval_env_lists_are_usage_errors() {
    let missing = "/nonexistent/policy.json";
    let usage = ibc(&["eval", "--policy", missing, "--threads", "5000"]).status.code();
    assert!(usage.is_some_and(|c| c != 0), "{usage:?}");
    let cases = [
        ("0,,1", "empty item"),
        ("", "empty item"),
        ("5..2", "reversed"),
        ("1..x", "not an environment index"),
        ("0,1,2..21,3", "environment 3 is listed twice"),
        ("0..10000", "more than 10000 environments"),
    ];
    for (list, message) in cases {
        let out = ibc(&["eval", "--policy", missing, "--env-index", list]);
        let err = String::from_utf8(out.stderr).unwrap();
        assert_eq!(out.status.code(), usage, "{list:?}: {err}");
        assert!(err.contains(message) && !err.contains("nonexistent"), "{list:?}: {err}");
    }
}

/// The per-environment scores of a panel are those of each environment
/// evaluated alone, at any thread count; the panel aggregates the unseen
/// ones.
#[test]
fn eval_panel_scores_match_alone_and_across_threads() {
    let dir = scratch("panel");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let policy = s(&dir.join("bc.json"));
    ok(&[
        "train",
        "--method",
        "bc",
        "--task",
        "cartpole",
        "--trajectories",
        "1",
        "--updates",
        "20",
        "--quiet",
        "--out",
        &policy,
    ]);
    let eval = |list: &str, threads: &str, name: &str| {
        let json = dir.join(name);
        let out = ok(&[
            "eval",
            "--policy",
            &policy,
            "--episodes",
            "4",
            "--seed",
            "7",
            "--env-index",
            list,
            "--threads",
            threads,
            "--json",
            &s(&json),
        ]);
        let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        (out, v)
    };
    let (alone_out, alone) = eval("5", "1", "alone.json");
    let (one_out, one) = eval("0,1,2..6", "1", "one.json");
    let (two_out, two) = eval("0,1,2..=6", "2", "two.json");
    assert_eq!(one_out, two_out, "the thread count changes nothing");
    assert_eq!(one["results"], two["results"]);
    assert_eq!(one["panel"], two["panel"]);
    let results = one["results"].as_array().unwrap();
    let envs: Vec<u64> = results.iter().map(|r| r["env_index"].as_u64().unwrap()).collect();
    assert_eq!(envs, vec![0, 1, 2, 3, 4, 5, 6]);
    assert_eq!(results[5], alone["results"][0], "env 5 alone and in the panel");
    assert!(
        alone["panel"].is_null() && !alone_out.contains("unseen panel"),
        "{alone_out}"
    );

    // The panel: the unseen envs 2..6 (0 and 1 are the training envs).
    let panel = &one["panel"];
    let means: Vec<f64> = results[2..]
        .iter()
        .map(|r| r["summary"]["mean"].as_f64().unwrap())
        .collect();
    let got: Vec<f64> = panel["envs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["mean"].as_f64().unwrap())
        .collect();
    assert_eq!(got, means);
    let mean = means.iter().sum::<f64>() / 5.0;
    assert!((panel["mean"].as_f64().unwrap() - mean).abs() < 1e-9, "{panel}");
    let worst = means.iter().copied().fold(f64::INFINITY, f64::min);
    assert_eq!(panel["worst"]["mean"].as_f64().unwrap(), worst);
    let refs = &panel["references"];
    assert_eq!(refs["expert"].as_f64().unwrap(), 500.0, "the shipped CartPole expert");
    assert!(
        refs["source"].as_str().unwrap().contains("experts/cartpole.json"),
        "{refs}"
    );
    assert!(panel["share_at_threshold"].is_number(), "{panel}");
    assert!(
        one_out.contains("unseen panel (5 envs)") && one_out.contains("references"),
        "{one_out}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn train_demos_distinct_is_recorded_and_bad_modes_are_usage_errors() {
    let dir = scratch("demos");
    let policy = dir.join("bc-distinct.json");
    let base = [
        "train",
        "--method",
        "bc",
        "--task",
        "cartpole",
        "--trajectories",
        "1",
        "--updates",
        "20",
        "--quiet",
    ];
    let out = ok(&[&base[..], &["--demos", "distinct", "--out", policy.to_str().unwrap()]].concat());
    assert!(out.contains("bc ->"), "{out}");
    let cp = ibc_agent::policy::PolicyCheckpoint::load(&policy).unwrap();
    assert!(cp.command.contains("--demos distinct"), "{}", cp.command);

    // Unknown modes are clap usage errors (exit code 2).
    let usage = |args: &[&str]| {
        let out = ibc(args);
        assert_eq!(
            out.status.code(),
            Some(2),
            "ibc {args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stderr).unwrap()
    };
    let e = usage(&[&base[..], &["--demos", "bogus"]].concat());
    assert!(e.contains("bogus"), "{e}");
    let e = usage(&[
        "collect",
        "--task",
        "cartpole",
        "--demos",
        "bogus",
        "--root",
        dir.to_str().unwrap(),
    ]);
    assert!(e.contains("bogus"), "{e}");
    // Refused before any work, as the other meaningless combinations are.
    let e = fails(&[&base[..], &["--demos", "distinct", "--plain"]].concat());
    assert!(e.contains("--plain"), "{e}");
    let e = fails(&[&base[..], &["--demos", "shared", "--data", dir.to_str().unwrap()]].concat());
    assert!(e.contains("datasets carry their own"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn collect_demos_distinct_writes_disjoint_seeds() {
    let dir = scratch("collect-demos");
    let root = dir.to_str().unwrap();
    ok(&[
        "collect",
        "--task",
        "cartpole",
        "--episodes",
        "2",
        "--seed",
        "10",
        "--demos",
        "distinct",
        "--root",
        root,
    ]);
    for (e, first) in [(0, 10), (1, 12)] {
        let ds = ibc_agent::dataset::Dataset::read(&dir, &format!("ibc_gym/cartpole/expert-e{e}-v0")).unwrap();
        let seeds: Vec<Option<u64>> = ds.episodes().iter().map(|ep| ep.seed()).collect();
        assert_eq!(seeds, vec![Some(first), Some(first + 1)]);
        assert_eq!(ds.metadata().extra["ibc_demos"]["mode"], "distinct");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
