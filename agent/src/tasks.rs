//! What the agent needs to know about each task, in one table: adding a
//! task to the agent is one arm here once `ibc_envs::Task` has the variant.

use ibc_envs::Task;

/// Per-task facts of the agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskInfo {
    /// Short lower-case name, used for file names (`experts/<name>.json`).
    pub name: &'static str,
    /// The DQN stop target of the moving-average return.
    pub target_return: f64,
    /// gymnasium's `metadata["render_fps"]`.
    pub render_fps: u32,
    /// The shipped expert file (compiled in), if one is trained yet.
    pub shipped_expert: Option<&'static str>,
}

/// The facts of `task`.
///
/// Targets: CartPole 495 and LunarLander 270 are the paper's DQN stop
/// targets (`docs/experts.md`). Acrobot has
/// none in the reference; -90 is ours, a little above gymnasium's
/// registered threshold of -100, because training returns include
/// epsilon-greedy exploration and the greedy expert should land near the
/// paper's -87.32.
pub fn info(task: Task) -> TaskInfo {
    match task {
        Task::CartPole => TaskInfo {
            name: "cartpole",
            target_return: 495.0,
            render_fps: 50,
            shipped_expert: Some(include_str!("../../experts/cartpole.json")),
        },
        Task::Acrobot => TaskInfo {
            name: "acrobot",
            target_return: -90.0,
            render_fps: 15,
            shipped_expert: Some(include_str!("../../experts/acrobot.json")),
        },
        Task::LunarLander => TaskInfo {
            name: "lunarlander",
            target_return: 270.0,
            render_fps: 50,
            shipped_expert: Some(include_str!("../../experts/lunarlander.json")),
        },
        // DQN needs discrete actions: this task has no DQN expert.
        Task::LunarLanderContinuous => TaskInfo {
            name: "lunarlandercontinuous",
            target_return: 270.0,
            render_fps: 50,
            shipped_expert: None,
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back_to_their_task() {
        for task in Task::ALL {
            assert_eq!(info(task).name.parse::<Task>().unwrap(), task);
        }
    }
}
