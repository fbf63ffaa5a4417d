//! The shipped experts reach their targets (`docs/experts.md`; LunarLander:
//! its measured score, below the paper's) greedily on the evaluation seeds,
//! in every environment, and the plain f32 network that runs them picks the
//! same actions as the burn network.

use burn::tensor::{Tensor, TensorData};
use ibc_agent::envs::{Action, EnvSpec, ResetOptions, Task, make};
use ibc_agent::experts::shipped;
use ibc_agent::nn::{self, Mlp, argmax};
use ibc_agent::policy::Policy;
use ibc_agent::policy::{EVAL_SEED, evaluate};

fn eval(task: Task, env_index: Option<u32>, episodes: usize) -> ibc_agent::policy::EvalSummary {
    let mut spec = EnvSpec::new(task);
    spec.env_index = env_index;
    let mut env = make(&spec).unwrap();
    let mut policy = shipped::load(task).unwrap().policy();
    evaluate(&mut env, &mut policy, episodes, EVAL_SEED).unwrap()
}

#[test]
fn cartpole_expert_scores_500_on_every_evaluation_episode() {
    let s = eval(Task::CartPole, None, 100);
    println!("CartPole expert: {:.2} ± {:.2}", s.mean, s.std);
    assert!(s.returns().iter().all(|&r| r == 500.0), "{:?}", s.returns());
}

#[test]
fn acrobot_expert_reaches_the_paper_score() {
    // All 100 evaluation episodes: an Acrobot episode is ~80 steps, so this
    // is cheap. Target: mean >= -87 (paper Table 1: -87.32 ± 12.02).
    let s = eval(Task::Acrobot, None, 100);
    println!("Acrobot expert: {:.2} ± {:.2}", s.mean, s.std);
    assert!(s.mean >= -87.0, "{:.2} ± {:.2}", s.mean, s.std);
}

#[test]
fn lunarlander_expert_reaches_the_target() {
    // All 100 evaluation episodes (seeds 0-99, ~30k steps, ~1.5 s in the
    // test profile). Measured for the shipped file (recipe: Double DQN,
    // gamma 0.995, seed 1, 4000 episodes) with `ibc expert eval --task
    // lunarlander`: 272.51 ± 17.66, worst 237.4, all 100 >= 200 (README,
    // "Experts") on the lander before its soft leg joint limits; on them (this test, test
    // profile): 278.52 ± 18.66, all 100 >= 200. The mean threshold is the experts' target (paper 271.71 ±
    // 17.88); the episodes are deterministic, so it fails only if the env,
    // the file or inference changes.
    let s = eval(Task::LunarLander, None, 100);
    let returns = s.returns();
    let solved = returns.iter().filter(|&&r| r >= 200.0).count();
    println!(
        "LunarLander expert: {:.2} ± {:.2}, {solved} of 100 >= 200",
        s.mean, s.std
    );
    assert!(s.mean >= 272.0, "{:.2} ± {:.2}", s.mean, s.std);
    assert_eq!(solved, 100, "{solved} of 100 episodes >= 200");
}

#[test]
fn experts_act_on_the_true_state_in_every_environment() {
    // The injection leaves s bit-identical, so the expert's episodes are the
    // same in training and unseen environments as in the plain task.
    for task in shipped_tasks() {
        let plain = eval(task, None, 10).returns();
        for e in [0, 1, 3, 7] {
            assert_eq!(eval(task, Some(e), 10).returns(), plain, "{task} env {e}");
        }
    }
}

#[test]
fn plain_and_burn_networks_pick_the_same_actions() {
    let device = nn::cpu();
    for task in shipped_tasks() {
        let expert = shipped::load(task).unwrap();
        let mut policy = expert.policy();
        let burn_net = Mlp::from_dense(&expert.q_net, &device).unwrap();
        // The states the expert visits on 20 evaluation episodes.
        let mut env = make(&EnvSpec::new(task)).unwrap();
        let mut states: Vec<f32> = Vec::new();
        let mut actions: Vec<usize> = Vec::new();
        for i in 0..20 {
            let mut obs = env
                .reset(Some(EVAL_SEED + i), &ResetOptions::default())
                .unwrap()
                .0
                .to_vec();
            loop {
                let a = match policy.act(&obs) {
                    Action::Discrete(a) => a,
                    Action::Continuous(_) => unreachable!("DQN experts are discrete"),
                };
                states.extend_from_slice(&obs);
                actions.push(a as usize);
                let step = env.step(Action::Discrete(a)).unwrap();
                obs.copy_from_slice(step.obs);
                if step.terminated || step.truncated {
                    break;
                }
            }
        }
        let dim = env.observation_space().dim();
        let n = actions.len();
        let q = burn_net
            .forward(Tensor::<2>::from_data(
                TensorData::new(states.clone(), [n, dim]),
                &device,
            ))
            .into_data()
            .try_into_vec::<f32>()
            .unwrap();
        let k = q.len() / n;
        // The two nets sum in different orders (gemm blocks against a plain
        // dot product), so their Q-values agree only to float rounding, and
        // their greedy actions may differ only where that rounding can flip
        // the order of the two actions: dense[a] - dense[b] <= |dense[a] -
        // burn[a]| + |dense[b] - burn[b]|. LunarLander's gamma-0.995 expert
        // visits one such state of 5065.
        let mut scratch = expert.q_net.scratch();
        let (mut worst, mut flips) = (0.0f32, 0);
        for i in 0..n {
            let dense = expert.q_net.forward(&states[i * dim..(i + 1) * dim], &mut scratch);
            let row = &q[i * k..(i + 1) * k];
            for (a, b) in dense.iter().zip(row) {
                worst = worst.max((a - b).abs() / a.abs().max(1.0));
            }
            let (a, b) = (actions[i], argmax(row));
            if a != b {
                flips += 1;
                let rounding = (dense[a] - row[a]).abs() + (dense[b] - row[b]).abs();
                assert!(
                    dense[a] - dense[b] <= rounding,
                    "{task}: state {i}: actions {a} and {b} differ by {} in Q, more than rounding ({rounding})",
                    dense[a] - dense[b]
                );
            }
        }
        println!("{task}: {n} states, {flips} rounding flips, largest relative Q difference {worst:.2e}");
        assert!(worst <= 1e-5, "{task}: Q-values differ by {worst}");
    }
}

#[test]
fn shipped_files_carry_their_recipe_and_record() {
    for task in shipped_tasks() {
        let e = shipped::load(task).unwrap();
        assert_eq!(
            e.config,
            ibc_agent::experts::recipe(task),
            "{task}: the file was trained with the recipe"
        );
        let t = &e.training;
        assert_eq!(
            t.command,
            format!(
                "ibc expert train --task {} --quiet",
                task.id().split('-').next().unwrap().to_lowercase()
            )
        );
        assert_eq!(t.returns.len(), t.episodes);
        let sel = t.selected.as_ref().expect("selection ran");
        assert!(t.checkpoints.contains(sel));
        assert!(t.checkpoints.iter().all(|c| c.mean <= sel.mean));
        let ev = t.evaluation.as_ref().expect("evaluation recorded");
        assert_eq!((ev.episodes, ev.seed), (100, EVAL_SEED));
        if task == Task::LunarLander {
            // Recorded by the training run on the lander before its soft leg
            // joint limits, which changed every LunarLander trajectory: the
            // record stays what that run measured (272.51), and the file's
            // score on today's lander (278.52) is checked by
            // `lunarlander_expert_reaches_the_target`.
            assert_eq!(ev.mean, 272.5131859535168, "{task}: the training run's record");
            continue;
        }
        assert_eq!(
            ev.mean,
            eval(task, None, 100).mean,
            "{task}: recorded evaluation reproduces"
        );
    }
}

/// The tasks with a shipped expert.
fn shipped_tasks() -> impl Iterator<Item = Task> {
    Task::ALL
        .into_iter()
        .filter(|&t| ibc_agent::tasks::info(t).shipped_expert.is_some())
}
