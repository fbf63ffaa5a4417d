//! The numbers a sweep's report and figures both read: the points of a
//! series (mean and standard deviation over seeds of a run's score in a
//! role), the reference lines (expert, random) and which tasks, labels and
//! studies the records hold.
//!
//! A run's score in a role (training, unseen, plain) is the mean over that
//! role's environments of the run's mean return; a point of a series
//! (task, label, role, N or study value) is the mean and the standard
//! deviation (ddof 0) of that score over the runs' seeds.
//!
//! Over a panel of unseen environments a run also has its worst
//! environment's mean return, the share of the panel it solves
//! (normalized score at or above [`SOLVED_SHARE_AT`]) and its return in
//! any one panel environment ([`PanelStat`]); their points are the same
//! mean ± std over seeds ([`panel_series`]).

use ibc_envs::Task;

use super::{EnvRole, Job, JobPolicy, JobRecord, TASKS};
use crate::policy::{PanelSummary, References, SOLVED_SHARE_AT};

/// One point of a series.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// N, or the study's parameter value.
    pub x: f64,
    /// Mean over seeds.
    pub mean: f64,
    /// Standard deviation over seeds (ddof 0).
    pub std: f64,
    /// Number of runs (seeds).
    pub runs: usize,
}

/// Which runs form a series.
#[derive(Debug, Clone, PartialEq)]
pub struct SeriesKey<'a> {
    /// The task.
    pub task: Task,
    /// The job label.
    pub label: &'a str,
    /// The role whose score is used.
    pub role: EnvRole,
    /// `None`: main runs (x = N); `Some(name)`: that study's runs (x = its
    /// value), all N together.
    pub study: Option<&'a str>,
}

/// Mean and population standard deviation.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// The points of a series, sorted by x; runs without a score in the role
/// are left out.
pub fn series(records: &[JobRecord], key: &SeriesKey<'_>) -> Vec<Point> {
    points(records, key.role, |job| series_x(job, key))
}

/// Where `job` falls on the x axis of the series `key` (N, or the study's
/// value), if it is one of its runs.
fn series_x(job: &Job, key: &SeriesKey<'_>) -> Option<f64> {
    if job.task != key.task || job.label != key.label {
        return None;
    }
    match (&job.study, key.study) {
        (None, None) => Some(job.trajectories as f64),
        (Some(s), Some(name)) if s.name == name => Some(s.value),
        _ => None,
    }
}

/// Every run of `study` on `task` as one series over the study's parameter
/// (whatever the variant's label), sorted by x: one point per value.
pub fn study_series(records: &[JobRecord], task: Task, study: &str, role: EnvRole) -> Vec<Point> {
    points(records, role, |job| match &job.study {
        Some(s) if job.task == task && s.name == study => Some(s.value),
        _ => None,
    })
}

/// The mean ± std over the runs at each x that `x_of` gives (runs it maps
/// to `None` are left out, and so are runs without a score in `role`).
fn points(records: &[JobRecord], role: EnvRole, x_of: impl Fn(&Job) -> Option<f64>) -> Vec<Point> {
    points_by(records, |r| r.outcome.mean_of(role), x_of)
}

/// The mean ± std over the runs at each x that `x_of` gives of the score
/// `score_of` gives (runs either maps to `None` are left out).
fn points_by(
    records: &[JobRecord],
    score_of: impl Fn(&JobRecord) -> Option<f64>,
    x_of: impl Fn(&Job) -> Option<f64>,
) -> Vec<Point> {
    let mut by_x: Vec<(f64, Vec<f64>)> = Vec::new();
    for r in records {
        let Some(x) = x_of(&r.job) else {
            continue;
        };
        let Some(score) = score_of(r) else {
            continue;
        };
        match by_x.iter_mut().find(|(px, _)| *px == x) {
            Some((_, v)) => v.push(score),
            None => by_x.push((x, vec![score])),
        }
    }
    by_x.sort_by(|a, b| a.0.total_cmp(&b.0));
    by_x.into_iter()
        .map(|(x, v)| {
            let (mean, std) = mean_std(&v);
            Point {
                x,
                mean,
                std,
                runs: v.len(),
            }
        })
        .collect()
}

/// The measured mean return of a reference policy (`expert` or `random`)
/// on `task`, if the sweep has it.
pub fn reference(records: &[JobRecord], task: Task, policy: &JobPolicy) -> Option<f64> {
    let means: Vec<f64> = records
        .iter()
        .filter(|r| r.job.task == task && &r.job.policy == policy)
        .filter_map(|r| r.outcome.mean_of(EnvRole::Plain))
        .collect();
    (!means.is_empty()).then(|| mean_std(&means).0)
}

/// The labels of the main (non-study) learner runs of `task`, in first-seen
/// order.
pub fn main_labels(records: &[JobRecord], task: Task) -> Vec<String> {
    let mut labels: Vec<String> = Vec::new();
    for r in records {
        if r.job.task == task
            && r.job.study.is_none()
            && matches!(r.job.policy, JobPolicy::Learner { .. })
            && !labels.contains(&r.job.label)
        {
            labels.push(r.job.label.clone());
        }
    }
    labels
}

/// The studies of `task`, in first-seen order: `(name, parameter)`.
pub fn studies(records: &[JobRecord], task: Task) -> Vec<(String, String)> {
    let mut out: Vec<(String, String)> = Vec::new();
    for r in records.iter().filter(|r| r.job.task == task) {
        if let Some(s) = &r.job.study
            && !out.iter().any(|(n, _)| n == &s.name)
        {
            out.push((s.name.clone(), s.parameter.clone()));
        }
    }
    out
}

/// The tasks present in `records`, in [`TASKS`] order, then any other.
pub fn tasks_of(records: &[JobRecord]) -> Vec<Task> {
    let mut tasks: Vec<Task> = TASKS
        .into_iter()
        .filter(|t| records.iter().any(|r| r.job.task == *t))
        .collect();
    for r in records {
        if !tasks.contains(&r.job.task) {
            tasks.push(r.job.task);
        }
    }
    tasks
}

/// The labels of the runs of `study` on `task`, in first-seen order.
pub fn study_labels<'a>(records: &'a [JobRecord], task: Task, study: &str) -> Vec<&'a str> {
    let mut labels: Vec<&str> = Vec::new();
    for r in records {
        if r.job.task == task
            && r.job.study.as_ref().is_some_and(|s| s.name == study)
            && !labels.contains(&r.job.label.as_str())
        {
            labels.push(&r.job.label);
        }
    }
    labels
}

/// One number of a run over its unseen environments (the panel).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PanelStat {
    /// The mean over the panel of the environments' mean returns.
    Mean,
    /// The lowest environment mean return.
    Worst,
    /// The share of panel environments at or above [`SOLVED_SHARE_AT`]
    /// normalized score (needs the references).
    SolvedShare,
    /// The mean return in one environment, if it is in the panel.
    Env(u32),
}

/// The expert and random means of `task` as normalization references, if
/// the sweep has both (and they differ).
pub fn references(records: &[JobRecord], task: Task) -> Option<References> {
    let expert = reference(records, task, &JobPolicy::Expert)?;
    let random = reference(records, task, &JobPolicy::Random)?;
    References::new(expert, random, "the sweep's expert and random jobs")
}

/// A run's [`PanelSummary`] over its unseen environments, if it has any.
pub fn run_panel(record: &JobRecord, refs: Option<References>) -> Option<PanelSummary> {
    let means: Vec<(u32, f64)> = record
        .outcome
        .scores
        .iter()
        .filter(|s| s.role == EnvRole::Unseen)
        .filter_map(|s| s.env_index.map(|e| (e, s.mean)))
        .collect();
    PanelSummary::from_means(&means, refs, SOLVED_SHARE_AT).ok()
}

/// A run's `stat` over its panel.
pub fn panel_stat(record: &JobRecord, stat: PanelStat, refs: Option<&References>) -> Option<f64> {
    let panel = run_panel(record, refs.cloned())?;
    match stat {
        PanelStat::Mean => Some(panel.mean),
        PanelStat::Worst => Some(panel.worst.mean),
        PanelStat::SolvedShare => panel.share_at_threshold,
        PanelStat::Env(e) => panel.envs.iter().find(|p| p.env_index == e).map(|p| p.mean),
    }
}

/// The points of a series (as [`series`]; the role is ignored) of the
/// runs' `stat` over their panels.
pub fn panel_series(
    records: &[JobRecord],
    key: &SeriesKey<'_>,
    stat: PanelStat,
    refs: Option<&References>,
) -> Vec<Point> {
    points_by(records, |r| panel_stat(r, stat, refs), |job| series_x(job, key))
}

/// Whether the learner runs of `task` were scored on a panel (more than
/// one unseen environment, or the panel protocol's settings).
pub fn is_panel(records: &[JobRecord], task: Task) -> bool {
    records.iter().any(|r| {
        r.job.task == task && matches!(r.job.policy, JobPolicy::Learner { plain: false, .. }) && r.job.env.is_panel()
    })
}

/// Per panel environment, the mean over seeds of the main runs of `label`
/// on `task` at N = `n` (environment index, mean), in panel order.
pub fn per_env_means(records: &[JobRecord], task: Task, label: &str, n: usize) -> Vec<(u32, f64)> {
    let mut by_env: Vec<(u32, Vec<f64>)> = Vec::new();
    let runs = records
        .iter()
        .filter(|r| r.job.task == task && r.job.label == label && r.job.study.is_none() && r.job.trajectories == n);
    for r in runs {
        for s in r.outcome.scores.iter().filter(|s| s.role == EnvRole::Unseen) {
            let Some(e) = s.env_index else { continue };
            match by_env.iter_mut().find(|(x, _)| *x == e) {
                Some((_, v)) => v.push(s.mean),
                None => by_env.push((e, vec![s.mean])),
            }
        }
    }
    by_env.into_iter().map(|(e, v)| (e, mean_std(&v).0)).collect()
}

/// The N of `task`'s main runs, ascending.
pub fn main_counts(records: &[JobRecord], task: Task) -> Vec<usize> {
    let mut ns: Vec<usize> = records
        .iter()
        .filter(|r| r.job.task == task && r.job.study.is_none() && matches!(r.job.policy, JobPolicy::Learner { .. }))
        .map(|r| r.job.trajectories)
        .collect();
    ns.sort_unstable();
    ns.dedup();
    ns
}

/// [`study_series`] of the runs' `stat` over their panels (no
/// normalization: [`PanelStat::SolvedShare`] gives no points).
pub fn study_panel_series(records: &[JobRecord], task: Task, study: &str, stat: PanelStat) -> Vec<Point> {
    points_by(
        records,
        |r| panel_stat(r, stat, None),
        |job| match &job.study {
            Some(s) if job.task == task && s.name == study => Some(s.value),
            _ => None,
        },
    )
}
