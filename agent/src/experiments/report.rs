//! The results folder: results.csv and results.json (every run),
//! summary.md (mean ± std over seeds and normalized scores) and the
//! figures ([`super::figures`]).
//!
//! Aggregation is [`super::aggregate`]'s: a point of a series is the mean
//! and the standard deviation (ddof 0) over the runs' seeds. The
//! normalized score is `(R - R_random) / (R_expert - R_random)` with the
//! expert and random means measured by the sweep's reference jobs.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use ibc_envs::Task;

use super::aggregate::{
    PanelStat, Point, SeriesKey, is_panel, main_labels, panel_series, reference, references, series, studies,
    study_labels, tasks_of,
};
use super::{EnvRole, JobPolicy, JobRecord, ReproduceError, figures};
use crate::atomic::write_atomic;
use crate::policy::{References, SOLVED_SHARE_AT};

/// The paper's expert and random scores (its Table 1, listed in
/// `docs/reproduce.md`), for comparison in summary.md: `(task, expert, random)`.
pub const PAPER_SCORES: [(Task, f64, f64); 3] = [
    (Task::CartPole, 500.0, 19.12),
    (Task::Acrobot, -87.32, -439.92),
    (Task::LunarLander, 271.71, -452.22),
];

/// `(r - random) / (expert - random)`.
pub fn normalized(r: f64, expert: f64, random: f64) -> f64 {
    (r - random) / (expert - random)
}

fn method_name(record: &JobRecord) -> String {
    match &record.job.policy {
        JobPolicy::Learner { config, .. } => serde_json::to_value(config)
            .ok()
            .and_then(|v| v.get("method").and_then(|m| m.as_str()).map(str::to_string))
            .unwrap_or_default(),
        _ => record.job.label.clone(),
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// The header of results.csv.
pub const CSV_HEADER: &str =
    "hash,task,label,method,plain,study,parameter,value,trajectories,seed,env_index,role,episodes,mean,std";

/// results.csv: one row per job and evaluated environment.
pub fn results_csv(records: &[JobRecord]) -> String {
    let mut out = String::from(CSV_HEADER);
    out.push('\n');
    for r in records {
        let job = &r.job;
        let (study, parameter, value) = match &job.study {
            Some(s) => (s.name.clone(), s.parameter.clone(), s.value.to_string()),
            None => (String::new(), String::new(), String::new()),
        };
        for s in &r.outcome.scores {
            let _ = writeln!(
                out,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
                r.hash,
                job.task.id(),
                csv_field(&job.label),
                csv_field(&method_name(r)),
                job.on_plain_task(),
                csv_field(&study),
                csv_field(&parameter),
                value,
                job.trajectories,
                job.seed,
                s.env_index.map(|e| e.to_string()).unwrap_or_default(),
                s.role.name(),
                s.returns.len(),
                s.mean,
                s.std
            );
        }
    }
    out
}

fn cell(points: &[Point], x: f64) -> Option<Point> {
    points.iter().find(|p| p.x == x).copied()
}

fn fmt_point(p: Option<Point>) -> String {
    p.map(|p| format!("{:.2} ± {:.2}", p.mean, p.std)).unwrap_or_default()
}

fn fmt_norm(p: Option<Point>, refs: Option<(f64, f64)>) -> String {
    match (p, refs) {
        (Some(p), Some((e, r))) => format!("{:.3}", normalized(p.mean, e, r)),
        _ => String::new(),
    }
}

/// The main series of `task`: one row per label and N.
fn main_table(md: &mut String, records: &[JobRecord], task: Task, refs: Option<(f64, f64)>) {
    md.push_str("| method | N | runs | plain task | training envs | unseen env | normalized |\n");
    md.push_str("|---|---:|---:|---:|---:|---:|---:|\n");
    for label in main_labels(records, task) {
        let get = |role| {
            series(
                records,
                &SeriesKey {
                    task,
                    label: &label,
                    role,
                    study: None,
                },
            )
        };
        let (plain, training, unseen) = (get(EnvRole::Plain), get(EnvRole::Training), get(EnvRole::Unseen));
        let xs: BTreeSet<u64> = plain
            .iter()
            .chain(&training)
            .chain(&unseen)
            .map(|p| p.x as u64)
            .collect();
        for x in xs {
            let x = x as f64;
            let (p, t, u) = (cell(&plain, x), cell(&training, x), cell(&unseen, x));
            let runs = p.or(t).or(u).map(|p| p.runs).unwrap_or(0);
            let _ = writeln!(
                md,
                "| {label} | {x} | {runs} | {} | {} | {} | {} |",
                fmt_point(p),
                fmt_point(t),
                fmt_point(u),
                fmt_norm(u.or(p), refs)
            );
        }
    }
    md.push('\n');
}

fn fmt_share(p: Option<Point>) -> String {
    p.map(|p| format!("{:.2} ± {:.2}", p.mean, p.std)).unwrap_or_default()
}

/// The environment of the paper's protocol, shown beside the panel
/// columns when the panel has it.
const PAPER_UNSEEN_ENV: u32 = 3;

/// The main series of `task` scored on a panel: one row per label and N,
/// with the panel mean, the worst environment, the share solved and the
/// paper's environment 3 (when in the panel), each mean ± std over seeds.
fn panel_table(md: &mut String, records: &[JobRecord], task: Task, refs: Option<&References>) {
    let _ = writeln!(
        md,
        "| method | N | runs | plain task | training envs | panel mean | worst env | share >= {SOLVED_SHARE_AT} | env {PAPER_UNSEEN_ENV} | normalized (panel mean) |"
    );
    md.push_str("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    for label in main_labels(records, task) {
        let key = |role| SeriesKey {
            task,
            label: &label,
            role,
            study: None,
        };
        let plain = series(records, &key(EnvRole::Plain));
        let training = series(records, &key(EnvRole::Training));
        let stat = |stat| panel_series(records, &key(EnvRole::Unseen), stat, refs);
        let (mean, worst, share, env3) = (
            stat(PanelStat::Mean),
            stat(PanelStat::Worst),
            stat(PanelStat::SolvedShare),
            stat(PanelStat::Env(PAPER_UNSEEN_ENV)),
        );
        let xs: BTreeSet<u64> = plain.iter().chain(&training).chain(&mean).map(|p| p.x as u64).collect();
        for x in xs {
            let x = x as f64;
            let (p, t, m) = (cell(&plain, x), cell(&training, x), cell(&mean, x));
            let runs = p.or(t).or(m).map(|p| p.runs).unwrap_or(0);
            let norm = fmt_norm(m.or(p), refs.map(|r| (r.expert, r.random)));
            let _ = writeln!(
                md,
                "| {label} | {x} | {runs} | {} | {} | {} | {} | {} | {} | {norm} |",
                fmt_point(p),
                fmt_point(t),
                fmt_point(m),
                fmt_point(cell(&worst, x)),
                fmt_share(cell(&share, x)),
                fmt_point(cell(&env3, x)),
            );
        }
    }
    md.push('\n');
}

/// The ablation study `name` of `task` (its parameter `parameter`): one
/// row per variant and value.
fn study_table(
    md: &mut String,
    records: &[JobRecord],
    task: Task,
    (name, parameter): (&str, &str),
    refs: Option<(f64, f64)>,
) {
    let _ = writeln!(md, "### {name} ({})\n", task.id());
    let panel = is_panel(records, task);
    if panel {
        let _ = writeln!(
            md,
            "| variant | {parameter} | runs | panel mean | worst env | normalized |"
        );
        md.push_str("|---|---:|---:|---:|---:|---:|\n");
    } else {
        let _ = writeln!(md, "| variant | {parameter} | runs | unseen env | normalized |");
        md.push_str("|---|---:|---:|---:|---:|\n");
    }
    let panel_refs = refs.and_then(|(e, r)| References::new(e, r, "the sweep"));
    for label in study_labels(records, task, name) {
        let key = SeriesKey {
            task,
            label,
            role: EnvRole::Unseen,
            study: Some(name),
        };
        let worst = panel_series(records, &key, PanelStat::Worst, panel_refs.as_ref());
        for p in series(records, &key) {
            let (x, runs, point, norm) = (p.x, p.runs, fmt_point(Some(p)), fmt_norm(Some(p), refs));
            if panel {
                let w = fmt_point(cell(&worst, x));
                let _ = writeln!(md, "| {label} | {x} | {runs} | {point} | {w} | {norm} |");
            } else {
                let _ = writeln!(md, "| {label} | {x} | {runs} | {point} | {norm} |");
            }
        }
    }
    md.push('\n');
}

/// summary.md: per task the reference scores, then mean ± std over seeds
/// per label and N in the plain task, the training envs and the unseen
/// env, with the normalized score of the unseen env (the plain task for
/// the oracle); one table per ablation study; the figures written.
///
/// `missing` is the number of the plan's jobs left out of `records` (0 for
/// a finished sweep); when it is not 0 the summary says so first.
pub fn summary_markdown(
    records: &[JobRecord],
    figures: &[figures::Figure],
    notes: &[String],
    missing: usize,
) -> String {
    let mut md = String::from("# ibc reproduce: summary\n\n");
    if missing > 0 {
        let _ = writeln!(
            md,
            "**Partial**: {} of the plan's {} jobs, the ones in the cache; {missing} not run yet \
             (the runs column says how many seeds each cell has).\n",
            records.len(),
            records.len() + missing
        );
    }
    let _ = writeln!(
        md,
        "{} runs. Each cell: mean ± std over seeds of a run's mean return (over its \
         evaluation episodes; over the role's environments). Normalized: (R - R_random) / \
         (R_expert - R_random), with the expert and random means measured here.\n",
        records.len()
    );
    for task in tasks_of(records) {
        let expert = reference(records, task, &JobPolicy::Expert);
        let random = reference(records, task, &JobPolicy::Random);
        let refs = expert.zip(random);
        let _ = writeln!(md, "## {}\n", task.id());
        let paper = PAPER_SCORES.iter().find(|(t, _, _)| *t == task);
        let fmt = |v: Option<f64>| v.map(|v| format!("{v:.2}")).unwrap_or_else(|| "not run".into());
        let _ = writeln!(
            md,
            "Expert {} (paper {}), random {} (paper {}).\n",
            fmt(expert),
            fmt(paper.map(|p| p.1)),
            fmt(random),
            fmt(paper.map(|p| p.2))
        );
        if is_panel(records, task) {
            let _ = writeln!(
                md,
                "Scored on a panel of unseen environments: a run's panel mean is the mean over the panel of its \
                 environments' mean returns, its worst env the lowest of them, its share the fraction of the \
                 panel at or above {SOLVED_SHARE_AT} normalized score; each cell is the mean ± std over seeds.\n"
            );
            panel_table(&mut md, records, task, references(records, task).as_ref());
        } else {
            main_table(&mut md, records, task, refs);
        }
        for (name, parameter) in studies(records, task) {
            study_table(&mut md, records, task, (&name, &parameter), refs);
        }
    }
    md.push_str("## Figures\n\n");
    for f in figures {
        let _ = writeln!(md, "- {}: {} ({}.png, {}.svg)", f.title, f.stem, f.stem, f.stem);
    }
    for n in notes {
        let _ = writeln!(md, "- {n}");
    }
    md
}

fn write_text(path: &Path, text: &str) -> Result<(), ReproduceError> {
    write_atomic(path, |w| w.write_all(text.as_bytes())).map_err(|source| ReproduceError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// What [`write_outputs`] wrote.
#[derive(Debug, Clone)]
pub struct Outputs {
    /// Every file written.
    pub files: Vec<PathBuf>,
    /// The figures.
    pub figures: Vec<figures::Figure>,
    /// Figures that were skipped, and why.
    pub notes: Vec<String>,
}

/// Writes results.csv, results.json, summary.md and the figures (PNG and
/// SVG, in `figures/`) under `out`.
pub fn write_outputs(out: &Path, records: &[JobRecord]) -> Result<Outputs, ReproduceError> {
    write_partial_outputs(out, records, 0)
}

/// [`write_outputs`] for a part of a plan: `records` are the jobs done so
/// far and `missing` the number not done, which summary.md states at the
/// top.
pub fn write_partial_outputs(out: &Path, records: &[JobRecord], missing: usize) -> Result<Outputs, ReproduceError> {
    std::fs::create_dir_all(out).map_err(|source| ReproduceError::Io {
        path: out.to_path_buf(),
        source,
    })?;
    let mut files = Vec::new();
    let csv = out.join("results.csv");
    write_text(&csv, &results_csv(records))?;
    files.push(csv);
    let json = out.join("results.json");
    let text = serde_json::to_string_pretty(records).map_err(|e| ReproduceError::Output(e.to_string()))?;
    write_text(&json, &text)?;
    files.push(json);
    let (figs, notes) = figures::draw_all(&out.join("figures"), records)?;
    for f in &figs {
        files.extend(f.files.iter().cloned());
    }
    let summary = out.join("summary.md");
    write_text(&summary, &summary_markdown(records, &figs, &notes, missing))?;
    files.push(summary);
    Ok(Outputs {
        files,
        figures: figs,
        notes,
    })
}
