//! The update schedule: one description for every row of the paper's experiments
//! (`paper-spec.md` §1.3–§1.4).
//!
//! Every `train_every` environment steps (once the buffer is warm), each agent i in index
//! order does `updates_per_interval` ordinary MADDPG updates (each on a fresh minibatch, or all
//! on one when `repeat_minibatch`), then `ea.times` (E) extra updates on shuffled minibatches:
//! fresh samples (or the agent's own minibatch) in which each sample (or the whole batch) gets a
//! σ drawn from the feasible permutations without the identity. Every update is a full
//! update of the agent's learner with its soft target update.
//!
//! | config       | train_every | updates | repeat | E  |
//! |--------------|-------------|---------|--------|----|
//! | maddpg       | 100         | 1       | no     | 0  |
//! | t25          | 25          | 1       | no     | 0  |
//! | fresh4       | 100         | 4       | no     | 0  |
//! | repeat4      | 100         | 4       | yes    | 0  |
//! | eaE          | 100         | 1       | no     | E  |

use crate::algo::learner::{NonFinite, UpdateStats};
use crate::algo::settings::{EaConfig, EaMinibatch, UpdateOrder};
use crate::algo::{Learners, Slot};
use crate::data::augment::{Groups, sample_slots};
use crate::data::buffer::{Minibatch, ReplayBuffer};
use crate::data::per::Prioritized;
use crate::rng::Pcg64;

/// The per-interval update plan, with its scratch buffers. Every agent has its own EA
/// settings, groups and PER switch (its team's learner); the ordinary updates are common.
pub struct Schedule {
    pub updates_per_interval: usize,
    pub repeat_minibatch: bool,
    /// Per agent: EA settings, the groups its σ permute, and whether it samples with PER.
    pub agents: Vec<(EaConfig, Groups, bool)>,
    pub batch: usize,
    pub order: UpdateOrder,
    /// Per agent: whether it runs updates ([`Learners::leads`]; all do unless a team learner
    /// trains some through another's update). Set from the learners when they are built.
    pub leads: Vec<bool>,
    /// The staged updates of the slot being run.
    slot: Slot,
    /// Per agent: its minibatch indices, σ slots and gathered minibatch, kept across its
    /// updates of an interval (a repeated or reused minibatch is the agent's own).
    scratch: Vec<Scratch>,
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
        order: UpdateOrder,
    ) -> Self {
        let scratch = agents.iter().map(|_| Scratch::default()).collect();
        Self {
            leads: vec![true; agents.len()],
            updates_per_interval,
            repeat_minibatch,
            agents,
            batch,
            order,
            slot: Slot::default(),
            scratch,
        }
    }

    /// Updates of agent `i` per interval (none for the agents a team learner trains through
    /// its first agent's update: [`Schedule::leads`]).
    pub fn updates_per_agent(&self, i: usize) -> usize {
        if !self.leads[i] {
            return 0;
        }
        self.updates_per_interval + self.agents[i].0.times
    }

    /// One interval for every agent. `betas[i]` is agent i's PER exponent now, `lr_scale` what
    /// the learning rates are multiplied by now. A non-finite update stops the interval at
    /// once: `Err` carries how many updates of it had succeeded.
    ///
    /// `reference`: agent 0 does all its updates (each with its soft target update), then
    /// agent 1, …. `simultaneous`: update k of every agent, then every agent's soft target
    /// update, then update k + 1: every agent's targets come from the same target networks.
    pub fn interval(
        &mut self,
        algo: &mut Learners,
        buffer: &ReplayBuffer,
        mut per: Option<&mut Prioritized>,
        betas: &[f64],
        lr_scale: f64,
        rng: &mut Pcg64,
    ) -> Result<Vec<UpdateStats>, (usize, NonFinite)> {
        let n = buffer.layout().n_agents();
        let mut stats = Vec::with_capacity((0..n).map(|i| self.updates_per_agent(i)).sum());
        // the slots in order, each (k, the agents doing their update k in it)
        let slots: Vec<(usize, Vec<usize>)> = match self.order {
            UpdateOrder::Reference => (0..n)
                .flat_map(|i| (0..self.updates_per_agent(i)).map(move |k| (k, vec![i])))
                .collect(),
            UpdateOrder::Simultaneous => {
                let most = (0..n).map(|i| self.updates_per_agent(i)).max().unwrap_or(0);
                (0..most)
                    .map(|k| {
                        (
                            k,
                            (0..n).filter(|&i| k < self.updates_per_agent(i)).collect(),
                        )
                    })
                    .collect()
            }
        };
        for (k, agents) in slots {
            let mut wanted = Vec::with_capacity(agents.len());
            for &i in &agents {
                let want_td = self.prepare(k, i, algo, buffer, per.as_deref(), betas[i], rng);
                algo.stage(&mut self.slot, i, &self.scratch[i].mb, want_td, rng);
                wanted.push(want_td);
            }
            let done = algo
                .update_slot(&mut self.slot, lr_scale)
                .map_err(|(s, e)| (stats.len() + s, e))?;
            for ((&i, u), want_td) in agents.iter().zip(done).zip(wanted) {
                if let (true, Some(p)) = (want_td, per.as_deref_mut()) {
                    // config::resolve let PER on only for kinds declaring gives_td
                    assert!(
                        !u.td_abs.is_empty(),
                        "agent {i}'s learner was asked for |δ| and returned none: its kind must \
                         not declare gives_td"
                    );
                    p.update(i, &self.scratch[i].idx, &u.td_abs);
                }
                stats.push(u);
            }
            for &i in &agents {
                algo.polyak(i);
            }
        }
        Ok(stats)
    }

    /// Gather the minibatch of update `k` of agent `i` into its scratch: ordinary updates first
    /// (a fresh minibatch each, or the first one again when `repeat_minibatch`), then the E
    /// shuffled ones (fresh samples, or the agent's own minibatch, each sample or the whole
    /// batch under a σ drawn from the feasible permutations). Returns whether the update's
    /// |δ| are the samples' new priorities (ordinary updates of a PER agent: shuffled samples
    /// are other transitions than the ones drawn, they leave priorities alone).
    #[allow(clippy::too_many_arguments)]
    fn prepare(
        &mut self,
        k: usize,
        i: usize,
        algo: &mut Learners,
        buffer: &ReplayBuffer,
        per: Option<&Prioritized>,
        beta: f64,
        rng: &mut Pcg64,
    ) -> bool {
        let (ea, groups, uses_per) = &self.agents[i];
        let sc = &mut self.scratch[i];
        let prio = if *uses_per { per } else { None };
        algo.profile_mark(None);
        if k < self.updates_per_interval {
            if k == 0 || !self.repeat_minibatch {
                sc.sample(self.batch, i, buffer, prio, beta, rng);
            }
            gather(algo, i, buffer, &sc.idx, None, &mut sc.mb);
            algo.profile_mark(Some("sample + gather"));
            return *uses_per;
        }
        if ea.minibatch == EaMinibatch::Fresh || self.updates_per_interval == 0 {
            sc.sample(self.batch, i, buffer, prio, beta, rng);
        }
        sample_slots(
            groups,
            ea.permutation,
            ea.include_identity,
            sc.idx.len(),
            rng,
            &mut sc.slots,
        );
        gather(algo, i, buffer, &sc.idx, Some(&sc.slots), &mut sc.mb);
        algo.profile_mark(Some("sample + shuffle + gather"));
        false
    }
}

/// Agent i's minibatch rows: its learner's summed reward (one agent's is its own), or each
/// agent's of a group sharing networks.
fn gather(
    algo: &Learners,
    i: usize,
    buffer: &ReplayBuffer,
    idx: &[usize],
    slots: Option<&[usize]>,
    mb: &mut Minibatch,
) {
    let members = algo.rewarded(i);
    if algo.summed(i) || members.len() == 1 {
        buffer.gather_team(members, idx, slots, mb);
    } else {
        buffer.gather_each(members, idx, slots, mb);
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
