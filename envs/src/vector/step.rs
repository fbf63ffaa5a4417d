//! One step of every copy, the pipeline of
//! [`VectorEnv::step_into`](super::VectorEnv::step_into): the
//! dynamics of a run of copies in a tight loop, then per copy the time
//! limit, the autoreset and the observation (with the injection), on the
//! calling thread or in runs of [`PAR_CHUNK`] copies on rayon's.

use rayon::prelude::*;

use super::{AutoresetMode, BatchAction, Slot};
use crate::env::{Action, Dynamics, ResetOptions, Transition};
use crate::spurious::SpuriousInjection;

/// Copies per parallel task.
const PAR_CHUNK: usize = 64;

/// Estimated work per call (ns) below which the batch steps on one thread.
pub(super) const PAR_MIN_WORK_NS: u64 = 100_000;

/// What every copy of one step shares.
pub(super) struct Params<'a> {
    pub(super) actions: BatchAction<'a>,
    pub(super) act_dim: usize,
    pub(super) mode: AutoresetMode,
    pub(super) shared: bool,
    pub(super) max_steps: u32,
    pub(super) inj: Option<&'a SpuriousInjection>,
}

/// The output buffers of a run of consecutive copies.
pub(super) struct Batch<'a> {
    pub(super) obs: &'a mut [f32],
    pub(super) rewards: &'a mut [f64],
    pub(super) terminations: &'a mut [bool],
    pub(super) truncations: &'a mut [bool],
    pub(super) final_obs: &'a mut [f32],
    pub(super) final_mask: &'a mut [bool],
    pub(super) trans: &'a mut [Option<Transition>],
}

/// Steps the copies `slots` (global indices from `start`) in two passes:
/// first the dynamics of every copy in a tight loop, so the processor
/// overlaps the long floating-point chains of independent copies, then the
/// bookkeeping (time limits, autoreset, observations).
#[inline]
pub(super) fn process_chunk<D: Dynamics>(
    slots: &mut [Slot<D>],
    start: usize,
    b: Batch<'_>,
    p: &Params<'_>,
    dim: usize,
) {
    let next_step = p.mode == AutoresetMode::NextStep;
    let copycat = p.inj.and_then(|inj| inj.copycat.as_ref());
    match p.actions {
        BatchAction::Discrete(a) => {
            let a = &a[start..start + slots.len()];
            for ((slot, t), &ai) in slots.iter_mut().zip(b.trans.iter_mut()).zip(a) {
                *t = if next_step && slot.done {
                    None
                } else {
                    let act = Action::Discrete(ai);
                    let tr = slot.dynamics.step_valid(act, &mut slot.rng);
                    if let Some(c) = copycat {
                        c.record(act, &mut slot.prev);
                    }
                    Some(tr)
                };
            }
        }
        BatchAction::Continuous(a) => {
            let d = p.act_dim;
            for (k, (slot, t)) in slots.iter_mut().zip(b.trans.iter_mut()).enumerate() {
                let i = start + k;
                *t = if next_step && slot.done {
                    None
                } else {
                    let act = Action::Continuous(&a[i * d..(i + 1) * d]);
                    let tr = slot.dynamics.step_valid(act, &mut slot.rng);
                    if let Some(c) = copycat {
                        c.record(act, &mut slot.prev);
                    }
                    Some(tr)
                };
            }
        }
    }
    for (k, slot) in slots.iter_mut().enumerate() {
        let row = k * dim..(k + 1) * dim;
        let out = Out {
            obs: &mut b.obs[row.clone()],
            reward: &mut b.rewards[k],
            terminated: &mut b.terminations[k],
            truncated: &mut b.truncations[k],
            final_obs: &mut b.final_obs[row],
            final_flag: &mut b.final_mask[k],
        };
        finish_slot(slot, b.trans[k], out, p.mode, p.shared, p.max_steps, p.inj);
    }
}

/// [`process_chunk`] over runs of [`PAR_CHUNK`] copies on rayon's threads
/// (of the pool the caller installed).
pub(super) fn process_parallel<D: Dynamics>(slots: &mut [Slot<D>], b: Batch<'_>, p: &Params<'_>, dim: usize) {
    let Batch {
        obs,
        rewards,
        terminations,
        truncations,
        final_obs,
        final_mask,
        trans,
    } = b;
    slots
        .par_chunks_mut(PAR_CHUNK)
        .zip(obs.par_chunks_mut(PAR_CHUNK * dim))
        .zip(rewards.par_chunks_mut(PAR_CHUNK))
        .zip(terminations.par_chunks_mut(PAR_CHUNK))
        .zip(truncations.par_chunks_mut(PAR_CHUNK))
        .zip(final_obs.par_chunks_mut(PAR_CHUNK * dim))
        .zip(final_mask.par_chunks_mut(PAR_CHUNK))
        .zip(trans.par_chunks_mut(PAR_CHUNK))
        .enumerate()
        .for_each(
            |(c, (((((((sl, obs), rewards), terminations), truncations), final_obs), final_mask), trans))| {
                let part = Batch {
                    obs,
                    rewards,
                    terminations,
                    truncations,
                    final_obs,
                    final_mask,
                    trans,
                };
                process_chunk(sl, c * PAR_CHUNK, part, p, dim);
            },
        );
}

/// Per-copy outputs of one step, borrowed from the batch buffers.
struct Out<'a> {
    obs: &'a mut [f32],
    reward: &'a mut f64,
    terminated: &'a mut bool,
    truncated: &'a mut bool,
    final_obs: &'a mut [f32],
    final_flag: &'a mut bool,
}

#[inline(always)]
pub(super) fn observe<D: Dynamics>(slot: &mut Slot<D>, inj: Option<&SpuriousInjection>, row: &mut [f32]) {
    match inj {
        Some(inj) => {
            slot.dynamics.observe(&mut slot.base);
            inj.inject_with_prev_into(&slot.base, &slot.prev, &mut slot.noise, &mut slot.scratch, row);
        }
        None => slot.dynamics.observe(row),
    }
}

/// Resets one copy from its own generator with the default options, as
/// `SyncVectorEnv` does (`env.reset()` without options).
#[inline]
fn reset_own<D: Dynamics>(slot: &mut Slot<D>, inj: Option<&SpuriousInjection>) {
    // The default options are always valid; an error cannot occur here.
    let _ = slot.dynamics.reset(&mut slot.rng, &ResetOptions::default());
    if let Some(inj) = inj {
        inj.clear_prev(&mut slot.prev);
    }
    slot.steps = 0;
}

#[inline(always)]
fn finish_slot<D: Dynamics>(
    slot: &mut Slot<D>,
    t: Option<Transition>,
    out: Out<'_>,
    mode: AutoresetMode,
    shared: bool,
    max_steps: u32,
    inj: Option<&SpuriousInjection>,
) {
    *out.final_flag = false;
    let Some(t) = t else {
        // NextStep: this copy ended last step and resets now.
        *out.reward = 0.0;
        *out.terminated = false;
        *out.truncated = false;
        if shared {
            slot.pending_reset = true;
        } else {
            reset_own(slot, inj);
            slot.done = false;
            observe(slot, inj, out.obs);
        }
        return;
    };
    slot.steps = slot.steps.saturating_add(1);
    let truncated = slot.steps >= max_steps;
    *out.reward = t.reward;
    *out.terminated = t.terminated;
    *out.truncated = truncated;
    let ended = t.terminated || truncated;
    match mode {
        AutoresetMode::NextStep => {
            observe(slot, inj, out.obs);
            slot.done = ended;
        }
        AutoresetMode::SameStep => {
            if ended {
                observe(slot, inj, out.final_obs);
                *out.final_flag = true;
                if shared {
                    slot.pending_reset = true;
                } else {
                    reset_own(slot, inj);
                    observe(slot, inj, out.obs);
                }
            } else {
                observe(slot, inj, out.obs);
            }
            slot.done = false;
        }
    }
}
