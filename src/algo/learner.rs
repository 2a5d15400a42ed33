//! The learner seam: what one agent's learner is ([`AgentLearner`]), what an update hands it
//! ([`Update`]) and gives back ([`UpdateStats`]: named losses), and what every update shares
//! (its one upload's blocks, the non-finite guard, the profile, Adam as openai/maddpg).

use burn::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::tensor::{Device, Tensor};

use crate::algo::critic::CriticInput;
use crate::algo::settings::AlgoConfig;
use crate::data::buffer::Layout;
use crate::env::ActionHead;
use crate::nets::{Mlp, head_action};
use crate::rng::Pcg64;

/// What a learner's constructor gets: agent `i`'s shapes and its learner settings.
pub struct NewAgent<'a> {
    pub cfg: &'a AlgoConfig,
    pub obs_dim: usize,
    pub act_dim: usize,
    /// The columns its critic reads.
    pub critic_width: usize,
    /// Adam learning rate of its learner.
    pub lr: f64,
    /// Plain device (targets, acting).
    pub device: &'a Device,
    /// Autodiff device (online networks).
    pub train_device: &'a Device,
}

/// One agent's learning rule: its networks, optimisers and update.
pub trait AgentLearner: Send {
    /// The losses [`AgentLearner::update`] reports, in column order (`metrics.csv`).
    fn loss_names(&self) -> &'static [&'static str];

    /// Noise columns per sample its update needs besides the Gumbel noise that every update
    /// draws (MATD3: its target smoothing noise); drawn by [`AgentLearner::draw_noise`].
    fn extra_noise(&self, _act_dim: usize) -> usize {
        0
    }

    /// Fill `out` with the extra noise, from `rng`, after the Gumbel noise.
    fn draw_noise(&self, _rng: &mut Pcg64, _out: &mut [f32]) {}

    /// The agent's action for one observation row `obs` (`[1, obs_dim]`, plain device) as a
    /// `[1, act_dim]` tensor: exploring with the learner's own noise, drawn from `rng`, or
    /// greedy (exploration off: what evaluation acts with).
    fn act(
        &self,
        obs: Tensor<2>,
        head: &ActionHead,
        greedy: bool,
        rng: &mut Pcg64,
        cfg: &AlgoConfig,
    ) -> Tensor<2>;

    /// Its target actor (the other agents' updates read it for their target actions).
    fn target_actor(&self) -> &Mlp;

    /// The online steps of one update (its target networks stay as they are).
    fn update(
        &mut self,
        u: Update<'_>,
        prof: &mut Option<Profile>,
    ) -> Result<UpdateStats, NonFinite>;

    /// The soft target update that follows an update (a learner with delayed targets applies
    /// it only after the updates that earned it).
    fn soft_update(&mut self, tau: f64);

    /// Its networks by checkpoint name (online first, then targets).
    fn nets(&self) -> Vec<(&'static str, &Mlp)>;
    fn nets_mut(&mut self) -> Vec<(&'static str, &mut Mlp)>;
    /// Its optimisers by checkpoint name.
    fn optims(&self) -> Vec<(&'static str, &ModuleOptimizer)>;
    fn optims_mut(&mut self) -> Vec<(&'static str, &mut ModuleOptimizer)>;

    /// After its networks were loaded: refresh what is derived from them (the acting copy).
    fn loaded(&mut self);

    /// Its Adam learning rate.
    fn lr(&self) -> f64;

    /// The learner as `Any`, for fast paths written for one learner type (the stacked update
    /// downcasts to MADDPG's).
    fn as_any(&self) -> &dyn std::any::Any;
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any;
}

/// One update of agent `agent`, as [`Learners`] hands it to the agent's learner.
pub struct Update<'a> {
    pub agent: usize,
    pub cfg: &'a AlgoConfig,
    pub layout: &'a Layout,
    /// The columns the agent's critic reads.
    pub input: &'a CriticInput,
    pub device: &'a Device,
    pub batch: usize,
    /// Updates this agent did before this one (MATD3's policy delay counts them).
    pub step: u64,
    /// Return |δ| per sample (PER priorities).
    pub want_td: bool,
    pub inputs: UpdateInputs<2>,
    /// Every other agent's target actor (`None` at `agent`: the learner has its own).
    pub targets: Vec<Option<&'a Mlp>>,
}

impl Update<'_> {
    /// Agent j's target action `a'_j = softmax(μ'_j(o'_j) + g'_j)` per action segment, from
    /// the update's Gumbel noise (`tanh μ'_j(o'_j)` for a bounded head); `own` is the updated
    /// agent's target actor, `smooth` extra noise (MATD3): added to the logits of a soft head,
    /// to the action of a bounded one (clipped back to [−1, 1], as TD3).
    pub fn target_action(&self, j: usize, own: &Mlp, smooth: Option<Tensor<2>>) -> Tensor<2> {
        let (l, b) = (self.layout, self.batch);
        let (o, d) = (l.obs_offsets[j], l.obs_dims[j]);
        let (a, k) = (l.act_offsets[j], l.act_dims[j]);
        let net = self.targets[j].unwrap_or(own);
        let logits = net.forward(self.inputs.next.clone().slice([0..b, o..o + d]));
        let gumbel = self.inputs.noise.clone().slice([0..b, a..a + k]);
        let head = &l.act_heads[j];
        match (smooth, head) {
            (Some(s), ActionHead::Tanh) => head_action(logits, gumbel, self.cfg.temperature, head)
                .add(s)
                .clamp(-1.0, 1.0),
            (Some(s), ActionHead::Soft(_) | ActionHead::Hard(_)) => {
                head_action(logits.add(s), gumbel, self.cfg.temperature, head)
            }
            (None, _) => head_action(logits, gumbel, self.cfg.temperature, head),
        }
    }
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
/// makes a profiled update slower than an unprofiled one there; not on the CPU devices).
#[derive(Clone, Debug, Default)]
pub struct Profile {
    /// Phase name and total seconds, in the order phases first ran.
    pub phases: Vec<(&'static str, f64)>,
    last: Option<std::time::Instant>,
}

impl Profile {
    /// Charge the time since the last mark to `phase` (`None`: start the clock).
    pub fn mark(&mut self, phase: Option<&'static str>, device: &Device) {
        let _ = device.sync();
        let now = std::time::Instant::now();
        if let (Some(p), Some(last)) = (phase, self.last) {
            let dt = (now - last).as_secs_f64();
            match self.phases.iter_mut().find(|(n, _)| *n == p) {
                Some((_, t)) => *t += dt,
                None => self.phases.push((p, dt)),
            }
        }
        self.last = Some(now);
    }
}

/// [`Profile::mark`] when profiling.
pub fn mark(prof: &mut Option<Profile>, phase: Option<&'static str>, device: &Device) {
    if let Some(p) = prof {
        p.mark(phase, device);
    }
}

/// An update's inputs, cut from its one upload in the order both updates write them: next
/// observations, critic input rows (on the autodiff device), rewards, 1 − done, the target
/// actors' Gumbel noise, the actor's, the learner's extra noise where it draws any, and the PER
/// weights where there are any. `block(k)` takes the next block of k columns (`[b, k]` agent by
/// agent, `[m, b, k]` stacked).
pub struct UpdateInputs<const D: usize> {
    pub next: Tensor<D>,
    pub x: Tensor<D>,
    pub rew: Tensor<D>,
    pub not_done: Tensor<D>,
    pub noise: Tensor<D>,
    pub g: Tensor<D>,
    pub extra: Option<Tensor<D>>,
    pub w: Option<Tensor<D>>,
}

impl<const D: usize> UpdateInputs<D> {
    /// The column counts: all observations, the critic input, all actions, this agent's
    /// action, the extra noise (0: none).
    pub fn cut(
        mut block: impl FnMut(usize) -> Tensor<D>,
        [to, width, ta, ad, extra]: [usize; 5],
        weighted: bool,
    ) -> Self {
        Self {
            next: block(to),
            x: Tensor::from_inner(block(width)),
            rew: block(1),
            not_done: block(1),
            noise: block(ta),
            g: block(ad),
            extra: (extra > 0).then(|| block(extra)),
            w: weighted.then(|| block(1)),
        }
    }
}

/// Adam with TensorFlow's epsilon and per-tensor gradient-norm clipping, as openai/maddpg.
pub fn adam(cfg: &AlgoConfig) -> ModuleOptimizer {
    AdamConfig::new()
        .with_epsilon(cfg.adam_eps as f32)
        .with_grad_clipping(Some(GradientClippingConfig::Norm(cfg.grad_clip as f32)))
        .init()
}
