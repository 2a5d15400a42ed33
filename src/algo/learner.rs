//! The learner seam: what a learner is ([`AgentLearner`]: a group's of m ≥ 1 agents, or a
//! team's), what acting hands it ([`Acting`]), what an update hands it ([`Update`]) and gives
//! back ([`UpdateStats`]: named losses), what it offers other agents' critics ([`Offer`]: its
//! next action), which noise its update draws ([`Noises`]), and the non-finite guard and the
//! profile every update shares. What a learner saves is in [`crate::algo::saved`].

use std::cell::RefCell;

use burn::tensor::{Device, Tensor};

use crate::algo::saved::Saved;
use crate::algo::settings::AlgoConfig;
use crate::data::buffer::Layout;
use crate::nets::Noise;
use crate::rng::Pcg64;

/// What a learner's constructor gets: the agents it learns for, their shapes and its settings.
pub struct NewAgent<'a> {
    pub cfg: &'a AlgoConfig,
    /// Every agent it learns for, in agent order: `[i]`, a group sharing its networks, or a
    /// team learner's team. The first one leads (its updates are the learner's).
    pub members: &'a [usize],
    pub layout: &'a Layout,
    /// Adam learning rate of its learner.
    pub lr: f64,
    /// Which networks the agents of each of `shared` share (`share_params`).
    pub share: crate::algo::settings::ShareParams,
    /// Its team's homogeneous groups of two or more agents.
    pub shared: &'a [Vec<usize>],
    /// Its team's agents, and the scenario's homogeneous groups (a graph critic's nodes).
    pub team: &'a [usize],
    pub groups: &'a [Vec<usize>],
    /// Plain device (targets, acting).
    pub device: &'a Device,
    /// Autodiff device (online networks).
    pub train_device: &'a Device,
}

impl NewAgent<'_> {
    /// The leading agent.
    pub fn lead(&self) -> usize {
        self.members[0]
    }

    /// Its members' one-hot index width when they share networks (m > 1), else 0.
    pub fn index_width(&self) -> usize {
        if self.members.len() > 1 {
            self.members.len()
        } else {
            0
        }
    }
}

/// A learning rule for a group of m ≥ 1 agents that share (or, m = 1, do not share) its
/// networks — MADDPG, DDPG, MATD3, MASAC — or for a team (QMIX, VDN: one joint update for all
/// the team's agents), with its networks, optimisers, noise, acting and update.
///
/// The noise of an update is drawn at staging, in this order, from the run's RNG: the noise of
/// every agent's offered next action, row by row (each agent's learner's [`Noises::next`]),
/// then the updated learner's actor noise, then its extra noise ([`Noises`]).
pub trait AgentLearner: Send {
    /// The losses [`AgentLearner::update`] reports, in column order (`metrics.csv`).
    fn loss_names(&self) -> &'static [&'static str];

    /// The noise its updates and its offered next actions read.
    fn noises(&self) -> Noises;

    /// Agent `agent`'s action (one of the agents it learns for) for one observation row `obs`
    /// (`[1, obs_dim]`, plain device) as a `[1, act_dim]` tensor: exploring with the learner's
    /// own noise, drawn from `how.rng`, or greedy (exploration off: what evaluation acts with).
    fn act(&self, agent: usize, obs: Tensor<2>, how: &mut Acting<'_>) -> Tensor<2>;

    /// The next action agent `agent` offers the other agents' critics (MADDPG: its target
    /// actor's; MASAC: a sample of its current policy; QMIX: its target Q's greedy action), as
    /// an owned snapshot that the slot's updates read while this learner is updated.
    fn offer(&self, agent: usize) -> Box<dyn Offer>;

    /// The online steps of one update (its target networks stay as they are).
    fn update(&mut self, u: Update<'_>) -> Result<UpdateStats, NonFinite>;

    /// The soft target update that follows an update (a learner with delayed targets applies
    /// it only after the updates that earned it).
    fn soft_update(&mut self, tau: f64);

    /// Everything it saves in a checkpoint, by name: its modules (networks, mixers, scalars
    /// such as log α), then its optimisers. A checkpoint loads into these same objects, so
    /// optimisers resume as the learner built them and an acting copy refreshes itself.
    fn records(&self) -> Vec<(&'static str, &dyn Saved)>;
    fn records_mut(&mut self) -> Vec<(&'static str, &mut dyn Saved)>;

    /// Every matrix product of one of its updates on minibatches of `batch` rows, forward and
    /// backward, as `(m, k, n)` for `[m, k] × [k, n]`: what `eamarl bench --profile` prices as
    /// the floor of an update round. `None` (the default): its update is not modelled.
    fn products(&self, _batch: usize, _layout: &Layout) -> Option<Vec<Product>> {
        None
    }
}

/// The noise a learner's updates draw, per sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Noises {
    /// The noise of its agents' offered next actions, one value per action column.
    pub next: Noise,
    /// The noise of its actor step's fresh actions.
    pub actor: Noise,
    /// Columns of actor noise: one action's, or each of a group's m agents' (their fresh
    /// actions in one step).
    pub actor_cols: usize,
    /// Columns of standard normal noise besides (MATD3's target smoothing), drawn in pairs.
    pub extra: usize,
}

impl Noises {
    /// Gumbel noise for the next and the fresh actions of `actor_cols` columns, nothing else.
    pub fn gumbel(actor_cols: usize) -> Self {
        Self {
            next: Noise::Gumbel,
            actor: Noise::Gumbel,
            actor_cols,
            extra: 0,
        }
    }
}

/// How to act now: exploring with noise from `rng` or `greedy`, after `env_steps`
/// environment steps of training (an exploration schedule reads them: QMIX's ε).
pub struct Acting<'a> {
    pub greedy: bool,
    pub rng: &'a mut Pcg64,
    pub env_steps: u64,
}

/// A matrix product `[m, k] × [k, n]` as `(m, k, n)`.
pub type Product = (usize, usize, usize);

/// The forward products of a network of layer widths `widths` on `rows` rows.
pub fn forward_products(rows: usize, widths: &[usize]) -> Vec<Product> {
    widths.windows(2).map(|w| (rows, w[0], w[1])).collect()
}

/// Its backward products: the weight gradients `X^T·dY` (with `weights`) and the input
/// gradients `dY·W^T` of layer `from` on (layer 0's only where its input takes a gradient).
pub fn backward_products(
    rows: usize,
    widths: &[usize],
    weights: bool,
    from: usize,
) -> Vec<Product> {
    let mut v = Vec::new();
    for (k, w) in widths.windows(2).enumerate() {
        if weights {
            v.push((w[0], rows, w[1]));
        }
        if k >= from {
            v.push((rows, w[1], w[0]));
        }
    }
    v
}

/// One update of a learner, led by agent `agent`, as [`Learners`](crate::algo::Learners) hands
/// it over: the minibatch's tensors, every other agent's offered next action, the update's
/// index and, when measuring, the profile.
pub struct Update<'a> {
    pub agent: usize,
    pub cfg: &'a AlgoConfig,
    pub layout: &'a Layout,
    pub device: &'a Device,
    pub batch: usize,
    /// Updates this learner did before this one (MATD3's policy delay counts them).
    pub step: u64,
    /// Return |δ| per sample (PER priorities).
    pub want_td: bool,
    pub inputs: UpdateInputs,
    /// The next action every other agent offers ([`AgentLearner::offer`]; `None` at
    /// `agent`: the learner computes its own).
    pub targets: Vec<Option<&'a dyn Offer>>,
    /// Time per phase, when measuring (`eamarl bench --profile`).
    pub prof: Option<&'a Profile>,
    /// What the learner's learning rates are multiplied by now (`lr_decay_episodes`: falls
    /// linearly from 1 to 0 over the run; 1 when constant).
    pub lr_scale: f64,
}

impl Update<'_> {
    /// Agent j's next observations `o'_j` (`[batch, obs_dim_j]`).
    pub fn next_obs(&self, j: usize) -> Tensor<2> {
        let (l, b) = (self.layout, self.batch);
        let (o, d) = (l.obs_offsets[j], l.obs_dims[j]);
        self.inputs.next.clone().slice([0..b, o..o + d])
    }

    /// The noise drawn for agent j's next action (its columns of the noise block).
    pub fn next_noise(&self, j: usize) -> Tensor<2> {
        let (l, b) = (self.layout, self.batch);
        let (a, k) = (l.act_offsets[j], l.act_dims[j]);
        self.inputs.noise.clone().slice([0..b, a..a + k])
    }

    /// The next action agent j (not the updated learner's) offers, from the update's noise.
    pub fn offered(&self, j: usize) -> Tensor<2> {
        let offer = self.targets[j].expect("the updated learner computes its own next action");
        offer.next_action(self.next_obs(j), self.next_noise(j))
    }

    /// When profiling, charge the time since the last mark to `phase`.
    pub fn mark(&self, phase: &'static str) {
        if let Some(p) = self.prof {
            p.mark(Some(phase), self.device);
        }
    }
}

/// The next action an agent offers other agents' critics, as a snapshot of the networks it
/// reads (cheap: parameters are shared, not copied).
pub trait Offer: Send + Sync {
    /// The action for next-observation rows `obs` (`[batch, obs_dim]`, plain device) with the
    /// noise drawn for it (`[batch, act_dim]`, of the kind its learner's [`Noises::next`] gives).
    fn next_action(&self, obs: Tensor<2>, noise: Tensor<2>) -> Tensor<2>;
}

/// Losses of one update, by name, and |δ| when asked for.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UpdateStats {
    /// The losses this update computed (a delayed step leaves some out), in column order.
    pub losses: Vec<(&'static str, f32)>,
    /// |Q_i(o, a) − y| per sample, when asked for (PER priorities).
    pub td_abs: Vec<f32>,
}

impl UpdateStats {
    /// The loss called `name`, if this update computed it.
    pub fn loss(&self, name: &str) -> Option<f32> {
        self.losses.iter().find(|(n, _)| *n == name).map(|l| l.1)
    }
}

/// A non-finite value met during an update: training must stop before it spreads.
#[derive(Clone, Debug, PartialEq)]
pub struct NonFinite {
    pub agent: usize,
    /// `critic loss`, `critic gradient norm`, `critic parameters`, or the actor's.
    pub quantity: &'static str,
    pub value: f32,
}

/// `Err` naming `quantity` when `value` is NaN or infinite.
pub fn finite(agent: usize, quantity: &'static str, value: f32) -> Result<f32, NonFinite> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(NonFinite {
            agent,
            quantity,
            value,
        })
    }
}

/// Wall time per phase of the updates (`eamarl bench --profile`): the device is synchronised at
/// every phase boundary, so a GPU's queued work is charged to the phase that queued it (which
/// makes a profiled update slower than an unprofiled one there; not on the CPU devices). Marks
/// go through a shared reference, so an update reads it from its [`Update`].
#[derive(Debug, Default)]
pub struct Profile {
    /// Phase name and total seconds, in the order phases first ran.
    phases: RefCell<Vec<(&'static str, f64)>>,
    last: RefCell<Option<std::time::Instant>>,
}

impl Profile {
    /// Charge the time since the last mark to `phase` (`None`: start the clock).
    pub fn mark(&self, phase: Option<&'static str>, device: &Device) {
        let _ = device.sync();
        let now = std::time::Instant::now();
        let last = self.last.replace(Some(now));
        if let (Some(p), Some(last)) = (phase, last) {
            let dt = (now - last).as_secs_f64();
            let mut phases = self.phases.borrow_mut();
            match phases.iter_mut().find(|(n, _)| *n == p) {
                Some((_, t)) => *t += dt,
                None => phases.push((p, dt)),
            }
        }
    }

    /// Phase name and total seconds, in the order phases first ran.
    pub fn phases(&self) -> Vec<(&'static str, f64)> {
        self.phases.borrow().clone()
    }
}

/// An update's inputs, cut from its one upload in the order the staging writes them: next
/// observations, critic input rows (on the autodiff device), rewards, 1 − done, the next
/// actions' noise, the actor's, the learner's extra noise where it draws any, and the PER
/// weights where there are any.
pub struct UpdateInputs {
    pub next: Tensor<2>,
    pub x: Tensor<2>,
    pub rew: Tensor<2>,
    pub not_done: Tensor<2>,
    pub noise: Tensor<2>,
    pub g: Tensor<2>,
    pub extra: Option<Tensor<2>>,
    pub w: Option<Tensor<2>>,
}

impl UpdateInputs {
    /// The blocks of `b` rows, taken in order by `block`: all observations (`to` columns), the
    /// critic input (`width`), rewards and flags (`r`: 1, or a group's agents), all actions'
    /// noise (`ta`), the actor noise (`ad`), the extra noise (`extra`, 0: none).
    pub fn cut(
        mut block: impl FnMut(usize) -> Tensor<2>,
        [to, width, r, ta, ad, extra]: [usize; 6],
        weighted: bool,
    ) -> Self {
        Self {
            next: block(to),
            x: Tensor::from_inner(block(width)),
            rew: block(r),
            not_done: block(r),
            noise: block(ta),
            g: block(ad),
            extra: (extra > 0).then(|| block(extra)),
            w: weighted.then(|| block(1)),
        }
    }
}
