//! BC training throughput on synthetic data: Adam updates per second of
//! `bc::train` for a given network, printed as one JSON line. The PyTorch
//! side of the comparison is `bench/bc_torch.py`, which runs this.
//!
//! ```text
//! cargo run --release -p ibc-agent --example bc_throughput -- [UPDATES] [HIDDEN] [REPEATS]
//! ```
//! HIDDEN is `64,64` (an MLP with those hidden widths, ReLU) or `reference`
//! (the paper's encoder-head network, `docs/reproduce.md`).

use ibc_agent::data::Demonstrations;
use ibc_agent::envs::Pcg64;
use ibc_agent::methods::bc::{self, BcConfig};
use ibc_agent::nn::Activation;
use ibc_agent::nn::PolicyNetConfig;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let updates: usize = args.first().and_then(|s| s.parse().ok()).unwrap_or(5000);
    let hidden = args.get(1).map_or("64,64", String::as_str);
    let repeats: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3);
    let net = if hidden == "reference" {
        PolicyNetConfig::default()
    } else {
        let widths: Vec<usize> = hidden
            .split(',')
            .map(|w| w.parse().expect("HIDDEN: widths like 64,64"))
            .collect();
        PolicyNetConfig::mlp(&widths, Activation::Relu).expect("HIDDEN needs at least one width")
    };
    // CartPole-sized rows: 8 dims (4 true, 3 spurious, indicator), 2 actions.
    let (n, dim) = (10_000, 8);
    let mut rng = Pcg64::from_seed(0);
    let obs: Vec<f32> = (0..n * dim).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
    let actions: Vec<i64> = (0..n).map(|i| i64::from(obs[i * dim] > 0.0)).collect();
    let envs = (0..n as u32).map(|i| i % 2).collect();
    let demos = Demonstrations::from_parts(dim, 2, obs, actions, envs).expect("synthetic rows");
    let config = BcConfig {
        net,
        updates,
        log_every: updates,
        ..BcConfig::default()
    };
    let mut best = 0.0f64;
    for _ in 0..repeats {
        let fitted = bc::train(&demos, &config).expect("training");
        best = best.max(updates as f64 / fitted.report.wall_seconds);
    }
    println!(
        "{{\"impl\": \"ibc (burn 0.22, flex)\", \"hidden\": \"{hidden}\", \"batch\": {}, \"updates\": {updates}, \"updates_per_s\": {best:.1}}}",
        config.batch_size
    );
}
