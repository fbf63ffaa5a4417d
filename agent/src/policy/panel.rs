//! A policy measured over a panel of environments: the lists of
//! environment indices a panel is written as (`2..21`, `0,1,2..21`) and
//! the aggregate of its per-environment evaluations ([`PanelSummary`]).
//!
//! One unseen environment's fixed mixing signs can decide a ranking on
//! their own; a panel of K unseen environments reports the mean and spread
//! over them, the worst one, and how many a policy solves (the share at or
//! above a normalized score, [`SOLVED_SHARE_AT`] by default).

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::rollout::EvalSummary;

/// The most environments a list may name.
pub const MAX_PANEL_ENVS: usize = 10_000;

/// The normalized score at or above which an environment counts as solved
/// in [`PanelSummary::share_at_threshold`] unless told otherwise.
pub const SOLVED_SHARE_AT: f64 = 0.9;

/// Why a list of environment indices is refused.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum EnvListError {
    /// An empty item (`""`, `0,,1`, `0,`).
    #[error("empty item in environment list {0:?}")]
    Empty(String),
    /// An item that is not an index or a range of indices.
    #[error("{0:?} is not an environment index (0 to {max}) or a range A..B", max = u32::MAX)]
    NotANumber(String),
    /// A range whose start is above its end (`5..2`).
    #[error("range {0:?} is reversed: its start is above its end")]
    Reversed(String),
    /// An environment named twice.
    #[error("environment {0} is listed twice")]
    Duplicate(u32),
    /// More environments than [`MAX_PANEL_ENVS`].
    #[error("the list names more than {MAX_PANEL_ENVS} environments")]
    TooMany,
}

/// An index: ASCII digits only (no sign, no spaces inside), fitting a u32.
fn parse_index(item: &str, s: &str) -> Result<u32, EnvListError> {
    let not_a_number = || EnvListError::NotANumber(item.to_string());
    if s.is_empty() || !s.bytes().all(|b| b.is_ascii_digit()) {
        return Err(not_a_number());
    }
    s.parse().map_err(|_| not_a_number())
}

/// One item of a list as its inclusive bounds: `N` is `(N, N)`, `A..B` and
/// `A..=B` are `(A, B)`.
fn parse_item(item: &str) -> Result<(u32, u32), EnvListError> {
    let Some((start, end)) = item.split_once("..") else {
        let e = parse_index(item, item)?;
        return Ok((e, e));
    };
    let end = end.strip_prefix('=').unwrap_or(end);
    let (start, end) = (parse_index(item, start)?, parse_index(item, end)?);
    if start > end {
        return Err(EnvListError::Reversed(item.to_string()));
    }
    Ok((start, end))
}

/// Parses a list of environment indices: comma-separated items, each an
/// index (`3`) or an inclusive range (`2..21` is the 20 environments 2 to
/// 21, as the docs write panels; `2..=21` is the same). Items may be
/// surrounded by spaces. The indices come back in the order written.
///
/// Refused: an empty item, a non-number, a reversed range (`5..2`), an
/// environment listed twice, more than [`MAX_PANEL_ENVS`] environments
/// (checked before any range is expanded).
pub fn parse_env_list(s: &str) -> Result<Vec<u32>, EnvListError> {
    let mut bounds = Vec::new();
    let mut count: u64 = 0;
    for item in s.split(',').map(str::trim) {
        if item.is_empty() {
            return Err(EnvListError::Empty(s.to_string()));
        }
        let (start, end) = parse_item(item)?;
        count += u64::from(end - start) + 1;
        if count > MAX_PANEL_ENVS as u64 {
            return Err(EnvListError::TooMany);
        }
        bounds.push((start, end));
    }
    let envs: Vec<u32> = bounds.into_iter().flat_map(|(a, b)| a..=b).collect();
    first_duplicate(&envs).map_or(Ok(envs), |e| Err(EnvListError::Duplicate(e)))
}

/// The first index of `envs` that an earlier one repeats.
fn first_duplicate(envs: &[u32]) -> Option<u32> {
    let mut seen = std::collections::HashSet::with_capacity(envs.len());
    envs.iter().copied().find(|&e| !seen.insert(e))
}

/// A task's reference scores, the two ends of the normalized score: the
/// expert's mean return (1) and a uniform random policy's (0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct References {
    /// The expert's mean return.
    pub expert: f64,
    /// The random policy's mean return.
    pub random: f64,
    /// Where the two scores come from, in words.
    pub source: String,
}

impl References {
    /// The references, or `None` unless both are finite and the expert
    /// scores above random (else the normalized score means nothing).
    pub fn new(expert: f64, random: f64, source: impl Into<String>) -> Option<Self> {
        (expert.is_finite() && random.is_finite() && expert > random).then(|| Self {
            expert,
            random,
            source: source.into(),
        })
    }

    /// `(ret - random) / (expert - random)`: 0 for random, 1 for the expert.
    pub fn normalize(&self, ret: f64) -> f64 {
        (ret - self.random) / (self.expert - self.random)
    }
}

/// One environment of a panel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PanelEnv {
    /// The environment index.
    pub env_index: u32,
    /// The mean return over its episodes.
    pub mean: f64,
    /// Its normalized score ([`References::normalize`]), when the panel has
    /// references.
    pub normalized: Option<f64>,
}

/// The environment of a panel with the lowest mean return.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WorstEnv {
    /// Its index (the lowest index among equal means).
    pub env_index: u32,
    /// Its mean return.
    pub mean: f64,
}

/// Why a panel cannot be summarized.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum PanelError {
    /// No environment.
    #[error("a panel needs at least one environment")]
    Empty,
    /// An environment given twice.
    #[error("environment {0} is in the panel twice")]
    Duplicate(u32),
}

/// A policy over a panel of environments, from each one's evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PanelSummary {
    /// Every environment's mean return, in the order given.
    pub envs: Vec<PanelEnv>,
    /// The mean over environments of their mean returns.
    pub mean: f64,
    /// The standard deviation (ddof 0) over environments of their mean
    /// returns.
    pub std: f64,
    /// The environment with the lowest mean return.
    pub worst: WorstEnv,
    /// The normalized score [`Self::share_at_threshold`] counts from.
    pub threshold: f64,
    /// The share of environments whose normalized score is at or above
    /// [`Self::threshold`]; `None` without references.
    pub share_at_threshold: Option<f64>,
    /// The reference scores of the normalization, if any.
    pub references: Option<References>,
}

impl PanelSummary {
    /// Summarizes the evaluations `envs` (environment index, its summary),
    /// normalizing with `references` and counting the environments at or
    /// above `threshold`.
    pub fn new(
        envs: &[(u32, &EvalSummary)],
        references: Option<References>,
        threshold: f64,
    ) -> Result<Self, PanelError> {
        let means: Vec<(u32, f64)> = envs.iter().map(|&(e, s)| (e, s.mean)).collect();
        Self::from_means(&means, references, threshold)
    }

    /// [`PanelSummary::new`] from each environment's mean return
    /// (environment index, mean), as a sweep's job records hold them.
    pub fn from_means(envs: &[(u32, f64)], references: Option<References>, threshold: f64) -> Result<Self, PanelError> {
        let indices: Vec<u32> = envs.iter().map(|&(e, _)| e).collect();
        if let Some(e) = first_duplicate(&indices) {
            return Err(PanelError::Duplicate(e));
        }
        let envs: Vec<PanelEnv> = envs
            .iter()
            .map(|&(env_index, mean)| PanelEnv {
                env_index,
                mean,
                normalized: references.as_ref().map(|r| r.normalize(mean)),
            })
            .collect();
        let worst = worst(&envs).ok_or(PanelError::Empty)?;
        let (mean, std) = mean_std(envs.iter().map(|e| e.mean));
        let share_at_threshold = references.as_ref().map(|_| share_at(&envs, threshold));
        Ok(Self {
            envs,
            mean,
            std,
            worst,
            threshold,
            share_at_threshold,
            references,
        })
    }

    /// How many environments are at or above the threshold (`None` without
    /// references).
    pub fn count_at_threshold(&self) -> Option<usize> {
        self.share_at_threshold
            .map(|_| self.envs.iter().filter(|e| at_or_above(e, self.threshold)).count())
    }
}

/// Mean and population standard deviation (ddof 0) of `xs`.
fn mean_std(xs: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let n = xs.clone().count().max(1) as f64;
    let mean = xs.clone().sum::<f64>() / n;
    let var = xs.map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

/// The environment with the lowest mean, the lowest index among ties.
fn worst(envs: &[PanelEnv]) -> Option<WorstEnv> {
    envs.iter()
        .min_by(|a, b| a.mean.total_cmp(&b.mean).then(a.env_index.cmp(&b.env_index)))
        .map(|e| WorstEnv {
            env_index: e.env_index,
            mean: e.mean,
        })
}

fn at_or_above(env: &PanelEnv, threshold: f64) -> bool {
    env.normalized.is_some_and(|n| n >= threshold)
}

/// The share of `envs` whose normalized score is at or above `threshold`.
fn share_at(envs: &[PanelEnv], threshold: f64) -> f64 {
    let n = envs.iter().filter(|e| at_or_above(e, threshold)).count();
    n as f64 / envs.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy::Episode;

    fn summary(returns: &[f64]) -> EvalSummary {
        let eps = returns
            .iter()
            .map(|&ret| Episode {
                ret,
                length: 1,
                terminated: true,
            })
            .collect();
        EvalSummary::new(0, eps)
    }

    fn refs() -> Option<References> {
        References::new(100.0, 0.0, "test")
    }

    #[test]
    fn panel_mean_std_and_every_env() {
        // Env means 2, 4, 4, 4, 5, 5, 7, 9: mean 5, population std 2.
        let sums: Vec<EvalSummary> = [
            [1.0, 3.0],
            [4.0, 4.0],
            [3.0, 5.0],
            [4.0, 4.0],
            [5.0, 5.0],
            [4.0, 6.0],
            [7.0, 7.0],
            [8.0, 10.0],
        ]
        .iter()
        .map(|r| summary(r))
        .collect();
        let envs: Vec<(u32, &EvalSummary)> = sums.iter().enumerate().map(|(i, s)| (10 + i as u32, s)).collect();
        let p = PanelSummary::new(&envs, None, SOLVED_SHARE_AT).unwrap();
        assert_eq!((p.mean, p.std), (5.0, 2.0));
        let means: Vec<(u32, f64)> = p.envs.iter().map(|e| (e.env_index, e.mean)).collect();
        assert_eq!(
            means,
            vec![
                (10, 2.0),
                (11, 4.0),
                (12, 4.0),
                (13, 4.0),
                (14, 5.0),
                (15, 5.0),
                (16, 7.0),
                (17, 9.0)
            ]
        );
        assert_eq!(
            p.worst,
            WorstEnv {
                env_index: 10,
                mean: 2.0
            }
        );
        assert_eq!((p.share_at_threshold, p.count_at_threshold()), (None, None));
        assert!(p.envs.iter().all(|e| e.normalized.is_none()));
    }

    #[test]
    fn one_env_has_no_spread() {
        let s = summary(&[3.0, 9.0]);
        let p = PanelSummary::new(&[(4, &s)], refs(), 0.5).unwrap();
        assert_eq!((p.mean, p.std), (6.0, 0.0));
        assert_eq!(
            p.worst,
            WorstEnv {
                env_index: 4,
                mean: 6.0
            }
        );
        assert_eq!(p.share_at_threshold, Some(0.0));
    }

    #[test]
    fn worst_ties_go_to_the_lowest_index() {
        let (low, high) = (summary(&[1.0]), summary(&[8.0]));
        // Given out of order: 7 and 3 tie at the lowest mean.
        let envs = [(9, &high), (7, &low), (3, &low), (5, &high)];
        let p = PanelSummary::new(&envs, None, SOLVED_SHARE_AT).unwrap();
        assert_eq!(
            p.worst,
            WorstEnv {
                env_index: 3,
                mean: 1.0
            }
        );
        assert_eq!(p.envs[0].env_index, 9, "envs keep the order given");
    }

    #[test]
    fn share_counts_envs_at_the_threshold() {
        // Normalized 0.9 exactly (90 / 100), just below, above, and below 0.
        let sums = [
            summary(&[90.0]),
            summary(&[89.999]),
            summary(&[120.0]),
            summary(&[-10.0]),
        ];
        let envs: Vec<(u32, &EvalSummary)> = sums.iter().enumerate().map(|(i, s)| (i as u32, s)).collect();
        let p = PanelSummary::new(&envs, refs(), 0.9).unwrap();
        let norm: Vec<f64> = p.envs.iter().map(|e| e.normalized.unwrap()).collect();
        assert_eq!((norm[0], norm[2], norm[3]), (0.9, 1.2, -0.1));
        assert!(norm[1] < 0.9 && (norm[1] - 0.89999).abs() < 1e-12, "{}", norm[1]);
        assert_eq!(p.share_at_threshold, Some(0.5));
        assert_eq!(p.count_at_threshold(), Some(2));
        let strict = PanelSummary::new(&envs, refs(), 0.90001).unwrap();
        assert_eq!(strict.share_at_threshold, Some(0.25));
    }

    #[test]
    fn references_normalize_from_random_to_expert() {
        let r = References::new(-87.5, -437.5, "table").unwrap();
        assert_eq!(
            (r.normalize(-437.5), r.normalize(-87.5), r.normalize(-262.5)),
            (0.0, 1.0, 0.5)
        );
        assert_eq!(References::new(10.0, 10.0, "flat"), None);
        assert_eq!(References::new(5.0, 10.0, "upside down"), None);
        assert_eq!(References::new(f64::NAN, 0.0, "nan"), None);
    }

    #[test]
    fn empty_and_duplicate_panels_are_refused() {
        assert_eq!(PanelSummary::new(&[], None, 0.9), Err(PanelError::Empty));
        let s = summary(&[1.0]);
        assert_eq!(
            PanelSummary::new(&[(2, &s), (3, &s), (2, &s)], None, 0.9),
            Err(PanelError::Duplicate(2))
        );
    }

    #[test]
    fn panel_serializes_its_fields() {
        let s = summary(&[50.0]);
        let v = serde_json::to_value(PanelSummary::new(&[(2, &s)], refs(), 0.9).unwrap()).unwrap();
        for key in [
            "envs",
            "mean",
            "std",
            "worst",
            "threshold",
            "share_at_threshold",
            "references",
        ] {
            assert!(v.get(key).is_some(), "{key} missing from {v}");
        }
        assert_eq!(v["envs"][0]["normalized"], 0.5);
        assert_eq!(v["references"]["source"], "test");
    }

    #[test]
    fn lists_and_inclusive_ranges_parse() {
        let p = |s| parse_env_list(s).unwrap();
        assert_eq!(p("3"), vec![3]);
        assert_eq!(p("0,1,3"), vec![0, 1, 3]);
        assert_eq!(p("2..21"), (2..=21).collect::<Vec<u32>>());
        assert_eq!(p("2..21").len(), 20);
        assert_eq!(p("2..=21"), p("2..21"));
        assert_eq!(p("0,1,2..21"), (0..=21).collect::<Vec<u32>>());
        assert_eq!(p("7..7"), vec![7]);
        assert_eq!(p(" 4 , 0..1 "), vec![4, 0, 1]);
        assert_eq!(p("0..9999").len(), MAX_PANEL_ENVS);
        assert_eq!(p(&format!("{}", u32::MAX)), vec![u32::MAX]);
    }

    #[test]
    fn bad_lists_are_refused() {
        let e = |s| parse_env_list(s).unwrap_err();
        for s in ["", "0,,1", "0,", ",3", " "] {
            assert!(matches!(e(s), EnvListError::Empty(_)), "{s:?}");
        }
        for s in [
            "a",
            "1..x",
            "-1",
            "+1",
            "1.5",
            "1...3",
            "..3",
            "3..",
            "1..=",
            "4294967296",
            "1 2",
            "0..-3",
        ] {
            assert_eq!(e(s), EnvListError::NotANumber(s.trim().to_string()), "{s:?}");
        }
        assert_eq!(e("5..2"), EnvListError::Reversed("5..2".into()));
        assert_eq!(e("5..=2"), EnvListError::Reversed("5..=2".into()));
        assert_eq!(e("0,0"), EnvListError::Duplicate(0));
        assert_eq!(e("0,1,2..21,5"), EnvListError::Duplicate(5));
        assert_eq!(e("2..5,3..4"), EnvListError::Duplicate(3));
        assert_eq!(e("0..10000"), EnvListError::TooMany);
        assert_eq!(e("0..5000,5001..10001"), EnvListError::TooMany);
        // Checked before expanding: no 4-billion-entry vector.
        assert_eq!(e(&format!("0..{}", u32::MAX)), EnvListError::TooMany);
    }
}
