//! ICP's search on the panel protocol's demonstrations, seed by seed: the
//! invariance test's false-positive rate on the true state's dims (a set
//! the environments cannot change: the expert acts on the true state) and
//! which dims the search chooses. One JSON line per (task, N, seed), then a
//! summary line per (task, N).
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
use ibc_agent::methods::icp::{self, IcpConfig};
use ibc_agent::progress::Silent;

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
                let report = icp::train(&demos, &config, true, &Silent).expect("search").report;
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
                     \"accepted\": {accepted}, \"candidates\": {}, \"chosen\": {:?}, \"rows\": {}}}",
                    report.level,
                    report.candidates.len(),
                    report.dims,
                    report.rows
                );
            }
            println!(
                "{{\"task\": \"{task}\", \"n\": {n}, \"seeds\": {seeds}, \"true_set_rejected_at_0.05\": {rejected_05}, \
                 \"true_set_rejected_at_level\": {rejected_level}, \"chosen_exactly_true\": {exact}, \
                 \"chosen_within_true\": {within_truth}}}"
            );
        }
    }
}
