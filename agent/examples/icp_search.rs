//! ICP's search on the panel protocol's demonstrations, seed by seed: the
//! invariance test's false-positive rate on the true state's dims (a set
//! the environments cannot change: the expert acts on the true state) and
//! which dims the search chooses; then the per-dim mechanism test
//! (`x_j _||_ e | a`) with row-level and with trajectory-level splits: how
//! often it flags a true state dim (a false positive: the expert's state
//! distribution given the action is the same in every environment) and a
//! spurious one, what the search chooses when it leaves the flagged dims
//! out, and the false-positive rate that trajectory-level label
//! permutations measure; and how the choice rule's tie-break (the
//! smallest accepted set within k standard errors of the best accuracy,
//! k = 0, 0.5, 1, 2) fares against the truth. One JSON line per (task, N,
//! seed), then a summary line per (task, N).
//!
//! ```text
//! cargo run --release -p ibc-agent --example icp_search -- [SEEDS] [N,...]
//! ```
//! Demonstrations are the panel protocol's (distinct per training
//! environment, `distinct_demo_seed(seed, position)`), so the numbers are
//! those of `ibc reproduce --protocol panel --methods icp`'s searches.

use ibc_agent::data::{Dataset, DemoMode, Demonstrations};
use ibc_agent::envs::{EnvSpec, Task};
use ibc_agent::experiments::distinct_demo_seed;
use ibc_agent::experts::shipped;
use ibc_agent::methods::demonstrations;
use ibc_agent::methods::icp::{self, IcpConfig, MechanismRule, Splits};
use ibc_agent::progress::Silent;

/// Trajectory-level label permutations per search.
const CALIBRATION: usize = 20;
/// Label permutations behind each permutation p-value (the smallest p-value,
/// 1/200, is below the Sidak level of 9 dims, 0.0057).
const MECHANISM_PERMUTATIONS: usize = 199;

/// The mechanism test's counts over the seeds of one (task, N).
#[derive(Default)]
struct MechanismCounts {
    /// True state dims flagged, row-level splits.
    rows_true: usize,
    /// Spurious dims flagged, row-level splits.
    rows_spurious: usize,
    /// True state dims flagged, trajectory-level splits.
    traj_true: usize,
    /// Spurious dims flagged, trajectory-level splits.
    traj_spurious: usize,
    /// The search without the flagged dims chose exactly the true state.
    exact: usize,
    /// ... chose only true state dims (no fallback).
    within: usize,
    /// Permuted-label mechanism tests of the true dims, and their rejections.
    permuted_tests: usize,
    permuted_at_alpha: usize,
    permuted_at_level: usize,
    /// True and spurious dims flagged by permutation p-values.
    perm_true: usize,
    perm_spurious: usize,
    /// The search without those dims chose exactly / only true state dims.
    perm_exact: usize,
    perm_within: usize,
}

impl MechanismCounts {
    fn json(&self) -> String {
        format!(
            "{{\"true_flagged_row_splits\": {}, \"spurious_flagged_row_splits\": {}, \
             \"true_flagged_trajectory_splits\": {}, \"spurious_flagged_trajectory_splits\": {}, \
             \"chosen_exactly_true_without_flagged\": {}, \"chosen_within_true_without_flagged\": {}, \
             \"permuted_true_dim_tests\": {}, \"permuted_rejected_at_0.05\": {}, \"permuted_rejected_at_level\": {}, \
             \"true_flagged_by_permutation\": {}, \"spurious_flagged_by_permutation\": {}, \
             \"chosen_exactly_true_without_permutation_flagged\": {}, \"chosen_within_true_without_permutation_flagged\": {}}}",
            self.rows_true,
            self.rows_spurious,
            self.traj_true,
            self.traj_spurious,
            self.exact,
            self.within,
            self.permuted_tests,
            self.permuted_at_alpha,
            self.permuted_at_level,
            self.perm_true,
            self.perm_spurious,
            self.perm_exact,
            self.perm_within
        )
    }
}

/// The choice rules compared: the smallest accepted set whose accuracy is
/// within `k` standard errors (of the best set's fold accuracies) of the
/// best; `k = 0` is the most accurate set, 1 the search's own rule.
const TIE_BREAKS: [f64; 4] = [0.0, 0.5, 1.0, 2.0];

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let seeds: u64 = args.first().and_then(|s| s.parse().ok()).unwrap_or(10);
    let ns: Vec<usize> = args
        .get(1)
        .map_or("3,5", String::as_str)
        .split(',')
        .map(|n| n.parse().expect("N,...: trajectories like 3,5"))
        .collect();
    for task in [Task::CartPole, Task::Acrobot] {
        let family = EnvSpec::new(task);
        let truth: Vec<usize> = (0..task.obs_dim()).collect();
        for &n in &ns {
            let (mut rejected_05, mut rejected_level, mut exact, mut within_truth) = (0, 0, 0, 0);
            let mut mech = MechanismCounts::default();
            // Per rule of TIE_BREAKS: chosen exactly the true state, and
            // only true state dims.
            let mut tie_breaks = [(0usize, 0usize); TIE_BREAKS.len()];
            for seed in 0..seeds {
                let mut expert = shipped::load(task).expect("shipped expert").policy();
                let mut datasets: Vec<Dataset> = Vec::new();
                for (position, e) in [0u32, 1].into_iter().enumerate() {
                    let first = distinct_demo_seed(seed, position);
                    datasets.extend(
                        demonstrations(&family, &[e], n, first, DemoMode::Shared, &mut expert).expect("rollout"),
                    );
                }
                let refs: Vec<&Dataset> = datasets.iter().collect();
                let demos = Demonstrations::from_datasets(&refs, Some(n)).expect("demonstrations");
                let mut config = IcpConfig::default();
                config.set_seed(seed);
                config.bc.updates = 1;
                config.search.mechanisms = MechanismRule::Report;
                let report = icp::train(&demos, &config, true, &Silent).expect("search").report;
                for (counts, &k) in tie_breaks.iter_mut().zip(&TIE_BREAKS) {
                    let chosen = icp::choose(&report.candidates, k).unwrap_or_default();
                    counts.0 += usize::from(chosen == truth);
                    counts.1 += usize::from(!chosen.is_empty() && chosen.iter().all(|d| truth.contains(d)));
                }
                let flagged = |r: &icp::IcpReport| -> Vec<usize> {
                    r.mechanisms
                        .as_ref()
                        .map(|m| m.tests.iter().filter(|t| t.changes).map(|t| t.dim).collect())
                        .unwrap_or_default()
                };
                let mut by_trajectory = config.clone();
                by_trajectory.search.splits = Splits::Trajectories;
                by_trajectory.search.mechanisms = MechanismRule::Exclude;
                by_trajectory.search.calibration = CALIBRATION;
                let excluded = icp::train(&demos, &by_trajectory, true, &Silent)
                    .expect("search")
                    .report;
                let (rows_flagged, traj_flagged) = (flagged(&report), flagged(&excluded));
                let count = |f: &[usize], true_dims: bool| f.iter().filter(|d| truth.contains(d) == true_dims).count();
                mech.rows_true += count(&rows_flagged, true);
                mech.rows_spurious += count(&rows_flagged, false);
                mech.traj_true += count(&traj_flagged, true);
                mech.traj_spurious += count(&traj_flagged, false);
                mech.exact += usize::from(excluded.dims == truth);
                mech.within += usize::from(!excluded.fallback && excluded.dims.iter().all(|d| truth.contains(d)));
                let mut permuted = by_trajectory.clone();
                permuted.search.calibration = 0;
                permuted.search.mechanism_permutations = MECHANISM_PERMUTATIONS;
                let by_permutation = icp::train(&demos, &permuted, true, &Silent).expect("search").report;
                let perm_flagged = flagged(&by_permutation);
                mech.perm_true += count(&perm_flagged, true);
                mech.perm_spurious += count(&perm_flagged, false);
                mech.perm_exact += usize::from(by_permutation.dims == truth);
                mech.perm_within +=
                    usize::from(!by_permutation.fallback && by_permutation.dims.iter().all(|d| truth.contains(d)));
                let calibration = excluded.calibration.as_ref().expect("calibrated");
                for d in calibration
                    .mechanisms
                    .iter()
                    .flatten()
                    .filter(|d| truth.contains(&d.dim))
                {
                    mech.permuted_tests += d.rejections.tests;
                    mech.permuted_at_alpha += d.rejections.at_alpha;
                    mech.permuted_at_level += d.rejections.at_level;
                }
                let p = report
                    .candidates
                    .iter()
                    .find(|c| c.dims == truth)
                    .map_or(f64::NAN, |c| c.p_value);
                rejected_05 += usize::from(p < 0.05);
                rejected_level += usize::from(p < report.level);
                exact += usize::from(report.dims == truth);
                within_truth += usize::from(report.dims.iter().all(|d| truth.contains(d)));
                let accepted = report.candidates.iter().filter(|c| c.accepted).count();
                println!(
                    "{{\"task\": \"{task}\", \"n\": {n}, \"seed\": {seed}, \"true_set_p\": {p}, \"level\": {}, \
                     \"accepted\": {accepted}, \"candidates\": {}, \"chosen\": {:?}, \"rows\": {}, \
                     \"flagged_row_splits\": {rows_flagged:?}, \"flagged_trajectory_splits\": {traj_flagged:?}, \
                     \"chosen_without_flagged\": {:?}, \"fallback_without_flagged\": {}, \
                     \"flagged_by_permutation\": {perm_flagged:?}, \"chosen_without_permutation_flagged\": {:?}}}",
                    report.level,
                    report.candidates.len(),
                    report.dims,
                    report.rows,
                    excluded.dims,
                    excluded.fallback,
                    by_permutation.dims
                );
            }
            println!(
                "{{\"task\": \"{task}\", \"n\": {n}, \"seeds\": {seeds}, \"true_set_rejected_at_0.05\": {rejected_05}, \
                 \"true_set_rejected_at_level\": {rejected_level}, \"chosen_exactly_true\": {exact}, \
                 \"chosen_within_true\": {within_truth}, \"true_dims\": {}, \"spurious_dims\": {}, \
                 \"mechanism\": {}, \"tie_breaks\": [{}]}}",
                truth.len(),
                task.obs_dim() + 3 - truth.len(),
                mech.json(),
                TIE_BREAKS
                    .iter()
                    .zip(&tie_breaks)
                    .map(|(k, (exact, within))| format!(
                        "{{\"standard_errors\": {k}, \"exactly_true\": {exact}, \"within_true\": {within}}}"
                    ))
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
    }
}
