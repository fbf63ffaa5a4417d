//! Steps per second of the Rust-native environments on one core.
//!
//! `cargo bench -p ibc-envs --bench envs`. Each iteration steps with a
//! precomputed action sequence; episodes reset when they end, so the
//! numbers include resets at their natural rate.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use ibc_envs::vector::{BatchAction, RngMode, VectorConfig, VectorEnv};
use ibc_envs::{Acrobot, Action, CartPole, Dynamics, Env, LunarLander, Pcg64, ResetOptions, TaskEnv};

const STEPS: usize = 10_000;

fn actions(n: usize, k: i64) -> Vec<i64> {
    let mut rng = Pcg64::from_seed(0);
    (0..n).map(|_| rng.integers(0, k)).collect()
}

fn bench_single<D: Dynamics + 'static>(c: &mut Criterion, name: &str, d: D, k: i64) {
    let acts = actions(STEPS, k);
    let mut env = TaskEnv::new(d);
    env.reset(Some(0), &ResetOptions::default()).unwrap();
    let mut g = c.benchmark_group(format!("{name}/single"));
    g.throughput(Throughput::Elements(STEPS as u64));
    g.bench_function("step", |b| {
        b.iter(|| {
            for &a in &acts {
                let s = env.step(Action::Discrete(a)).unwrap();
                if s.terminated {
                    env.reset(None, &ResetOptions::default()).unwrap();
                }
            }
            black_box(env.obs()[0])
        })
    });
    g.finish();
}

fn bench_vector<D: Dynamics + 'static>(c: &mut Criterion, name: &str, d: D, k: i64, mode: RngMode) {
    for n in [16usize, 256] {
        let rounds = (STEPS / n).max(1);
        let acts = actions(n * rounds, k);
        let config = VectorConfig {
            num_envs: n,
            rng_mode: mode,
            ..VectorConfig::default()
        };
        let mut env = VectorEnv::new(d.clone(), config, None).unwrap();
        env.reset(Some(0), &ResetOptions::default()).unwrap();
        let mut g = c.benchmark_group(format!("{name}/vector"));
        g.throughput(Throughput::Elements((n * rounds) as u64));
        g.bench_function(format!("{n}"), |b| {
            b.iter(|| {
                for r in 0..rounds {
                    env.step(BatchAction::Discrete(&acts[r * n..(r + 1) * n])).unwrap();
                }
                black_box(env.obs()[0])
            })
        });
        g.finish();
    }
}

/// The floor: gymnasium's CartPole arithmetic alone over 256 states, no
/// env bookkeeping. What the vector env costs above this is overhead.
fn bench_physics_floor(c: &mut Criterion) {
    let n = 256;
    let acts = actions(n, 2);
    let mut states = vec![[0.01f64, 0.0, 0.02, 0.0]; n];
    let mut g = c.benchmark_group("CartPole-v1/physics-floor");
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("256", |b| {
        b.iter(|| {
            for (s, &a) in states.iter_mut().zip(&acts) {
                let next = CartPole::physics(*s, a == 1);
                *s = if CartPole::is_terminal(&next) {
                    [0.01, 0.0, 0.02, 0.0]
                } else {
                    next
                };
            }
            black_box(states[0][0])
        })
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    bench_physics_floor(c);
    bench_single(c, "CartPole-v1", CartPole::default(), 2);
    bench_single(c, "Acrobot-v1", Acrobot::default(), 3);
    bench_vector(c, "CartPole-v1", CartPole::default(), 2, RngMode::Shared);
    bench_vector(c, "Acrobot-v1", Acrobot::default(), 3, RngMode::PerEnv);
    // Random actions keep the lander awake until it crashes (about 100
    // steps), so resets (building the world) are included at that rate.
    bench_single(c, "LunarLander-v3", LunarLander::default(), 4);
    bench_vector(c, "LunarLander-v3", LunarLander::default(), 4, RngMode::PerEnv);
}

criterion_group! {
    name = envs;
    config = Criterion::default().sample_size(30).warm_up_time(std::time::Duration::from_millis(500)).measurement_time(std::time::Duration::from_secs(2));
    targets = benches
}
criterion_main!(envs);
