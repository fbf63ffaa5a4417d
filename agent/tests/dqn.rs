//! DQN learns from scratch, deterministically.

use std::time::Instant;

use ibc_agent::envs::{EnvSpec, Task};
use ibc_agent::experts::dqn::{DqnConfig, StopReason, evaluate_greedy, train};
use ibc_agent::experts::{recipe, shipped};
use ibc_agent::policy::EVAL_SEED;

fn bits(net: &ibc_agent::nn::DenseMlp) -> Vec<u32> {
    net.parameters().map(f32::to_bits).collect()
}

/// CartPole from scratch with the shipped recipe and seed 0 (the paper's
/// DQN of `docs/experts.md` +
/// checkpoint selection on the selection seeds): the greedy policy must
/// average >= 475 over the 100 evaluation episodes, which the selection
/// never saw. Measured: 1390 episodes, 142,834 steps, ~22 s in the test
/// profile on the 2-core CI machine; greedy 500.00 ± 0.00.
#[test]
fn dqn_learns_cartpole_from_scratch() {
    let start = Instant::now();
    let config = recipe(Task::CartPole);
    let trained = train(Task::CartPole, &config).unwrap();
    let r = &trained.report;
    let eval = evaluate_greedy(&EnvSpec::new(Task::CartPole), &trained.q_net, 100, EVAL_SEED).unwrap();
    println!(
        "{} episodes, {} steps, {} updates in {:.1} s; greedy {:.2} ± {:.2}",
        r.episodes,
        r.steps,
        r.updates,
        start.elapsed().as_secs_f64(),
        eval.mean,
        eval.std
    );
    assert_eq!(
        r.stop,
        StopReason::GoodEnough,
        "a checkpoint scored 500 on every selection episode"
    );
    assert!(eval.mean >= 475.0, "greedy {:.2} ± {:.2}", eval.mean, eval.std);

    // The shipped expert is this run. Bit-identity holds on one machine
    // (and was checked across the dev, test and release profiles), but the
    // matrix kernels pick instructions by CPU features, so another CPU may
    // round differently: checked only when asked for.
    let same = bits(&trained.q_net) == bits(&shipped::load(Task::CartPole).unwrap().q_net);
    println!("reproduces the shipped CartPole expert bit for bit: {same}");
    if std::env::var_os("IBC_STRICT_REPRO").is_some() {
        assert!(same, "the shipped expert was not reproduced");
    }
}

/// A short run (about 200 updates) twice with one seed gives identical
/// weights and returns; another seed gives others; Double DQN differs too.
#[test]
fn training_is_deterministic_for_a_seed() {
    let config = DqnConfig {
        max_episodes: 40,
        ..DqnConfig::default()
    };
    let run = |c: &DqnConfig| train(Task::CartPole, c).unwrap();
    let a = run(&config);
    let b = run(&config);
    assert!(a.report.updates > 100, "{} updates", a.report.updates);
    assert_eq!(bits(&a.q_net), bits(&b.q_net));
    assert_eq!(a.report.returns, b.report.returns);
    let c = run(&DqnConfig {
        seed: 1,
        ..config.clone()
    });
    assert_ne!(bits(&a.q_net), bits(&c.q_net));
    assert_ne!(a.report.returns, c.report.returns);
    let d = run(&DqnConfig {
        double_dqn: true,
        ..config.clone()
    });
    assert_ne!(bits(&a.q_net), bits(&d.q_net));
    // Same environment and exploration streams until the nets diverge.
    assert_eq!(a.report.returns[0], d.report.returns[0]);
}
