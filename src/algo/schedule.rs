//! The update schedule: one description for every row of the paper's experiments
//! (`paper-spec.md` §1.3–§1.4).
//!
//! Every `train_every` environment steps (once the buffer is warm), each agent i in index
//! order does `updates_per_interval` ordinary MADDPG updates (each on a fresh minibatch, or all
//! on one when `repeat_minibatch`), then `ea.times` (E) extra updates on shuffled minibatches:
//! fresh samples (or the agent's own minibatch) in which each sample (or the whole batch) gets a
//! σ drawn from the feasible permutations without the identity. Every update is a full
//! MADDPG update with its soft target update.
//!
//! | config       | train_every | updates | repeat | E  |
//! |--------------|-------------|---------|--------|----|
//! | maddpg       | 100         | 1       | no     | 0  |
//! | t25          | 25          | 1       | no     | 0  |
//! | fresh4       | 100         | 4       | no     | 0  |
//! | repeat4      | 100         | 4       | yes    | 0  |
//! | eaE          | 100         | 1       | no     | E  |

use crate::algo::maddpg::{Maddpg, NonFinite, UpdateStats};
use crate::algo::per::Prioritized;
use crate::augment::{Groups, sample_slots};
use crate::buffer::{Minibatch, ReplayBuffer};
use crate::config::{EaConfig, EaMinibatch};
use crate::rng::Pcg64;

/// The per-interval update plan, with its scratch buffers. Every agent has its own EA
/// settings, groups and PER switch (its team's learner); the ordinary updates are common.
pub struct Schedule {
    pub updates_per_interval: usize,
    pub repeat_minibatch: bool,
    /// Per agent: EA settings, the groups its σ permute, and whether it samples with PER.
    pub agents: Vec<(EaConfig, Groups, bool)>,
    pub batch: usize,
    scratch: Scratch,
}

/// Minibatch indices, σ slots and the gathered minibatch, reused across updates.
#[derive(Default)]
struct Scratch {
    idx: Vec<usize>,
    slots: Vec<usize>,
    mb: Minibatch,
}

impl Schedule {
    pub fn new(
        updates_per_interval: usize,
        repeat_minibatch: bool,
        agents: Vec<(EaConfig, Groups, bool)>,
        batch: usize,
    ) -> Self {
        Self {
            updates_per_interval,
            repeat_minibatch,
            agents,
            batch,
            scratch: Scratch::default(),
        }
    }

    /// Updates of agent `i` per interval.
    pub fn updates_per_agent(&self, i: usize) -> usize {
        self.updates_per_interval + self.agents[i].0.times
    }

    /// One interval for every agent, in index order. `betas[i]` is agent i's PER exponent
    /// now. A non-finite update stops the interval at once: `Err` carries how many updates
    /// of it had succeeded.
    pub fn interval(
        &mut self,
        algo: &mut Maddpg,
        buffer: &ReplayBuffer,
        mut per: Option<&mut Prioritized>,
        betas: &[f64],
        rng: &mut Pcg64,
    ) -> Result<Vec<UpdateStats>, (usize, NonFinite)> {
        let n = buffer.layout().n_agents();
        let mut stats = Vec::with_capacity((0..n).map(|i| self.updates_per_agent(i)).sum());
        for i in 0..n {
            let (ea, groups, uses_per) = &self.agents[i];
            let sc = &mut self.scratch;
            for u in 0..self.updates_per_interval {
                algo.profile_mark(None);
                if u == 0 || !self.repeat_minibatch {
                    let prio = if *uses_per { per.as_deref() } else { None };
                    sc.sample(self.batch, i, buffer, prio, betas[i], rng);
                }
                buffer.gather(i, &sc.idx, None, &mut sc.mb);
                algo.profile_mark(Some("sample + gather"));
                let s = algo
                    .update(i, &sc.mb, *uses_per, rng)
                    .map_err(|e| (stats.len(), e))?;
                if let (true, Some(p)) = (*uses_per, per.as_deref_mut()) {
                    p.update(i, &sc.idx, &s.td_abs);
                }
                stats.push(s);
            }
            for _ in 0..ea.times {
                algo.profile_mark(None);
                if ea.minibatch == EaMinibatch::Fresh || self.updates_per_interval == 0 {
                    let prio = if *uses_per { per.as_deref() } else { None };
                    sc.sample(self.batch, i, buffer, prio, betas[i], rng);
                }
                sample_slots(
                    groups,
                    ea.permutation,
                    ea.include_identity,
                    sc.idx.len(),
                    rng,
                    &mut sc.slots,
                );
                buffer.gather(i, &sc.idx, Some(&sc.slots), &mut sc.mb);
                algo.profile_mark(Some("sample + shuffle + gather"));
                // shuffled samples are other transitions than slot k's: they leave priorities alone
                let s = algo
                    .update(i, &sc.mb, false, rng)
                    .map_err(|e| (stats.len(), e))?;
                stats.push(s);
            }
        }
        Ok(stats)
    }
}

impl Scratch {
    /// Draw minibatch indices (uniform, or proportional with IS weights under PER). The weights
    /// go straight into the minibatch: [`ReplayBuffer::gather`] leaves them alone.
    fn sample(
        &mut self,
        batch: usize,
        agent: usize,
        buffer: &ReplayBuffer,
        per: Option<&Prioritized>,
        beta: f64,
        rng: &mut Pcg64,
    ) {
        match per {
            Some(p) => p.sample(
                agent,
                batch,
                buffer.len(),
                beta,
                rng,
                &mut self.idx,
                &mut self.mb.weights,
            ),
            None => {
                buffer.sample_indices(batch, rng, &mut self.idx);
                self.mb.weights.clear();
            }
        }
    }
}
