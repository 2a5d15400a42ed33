//! MADDPG and DDPG, exactly as openai/maddpg trains them (`mpe-spec.md` §7), as burn steps.
//!
//! Per agent i: an actor μ_i(o_i) → logits, a critic Q_i, their target copies (initialised
//! independently, pulled in only by polyak averaging), and two Adam optimisers with per-tensor
//! gradient clipping. One update of agent i on a minibatch (o, a, r_i, o', d_i):
//!
//! ```text
//! 1. target:  a'_j = softmax(μ'_j(o'_j) + g_j) for every agent j,
//!             y = r_i + γ·(1 − d_i)·Q'_i(o', a')
//! 2. critic:  L_Q = mean (Q_i(o, a) − y)²                       → Adam step on Q_i
//! 3. actor:   â_i = softmax(μ_i(o_i) + g),
//!             L_π = −mean Q_i(o, a_0..â_i..a_{N−1}) + p_reg·mean(μ_i(o_i)²) → Adam step on μ_i
//! 4. targets: μ'_i ← (1−τ)μ'_i + τμ_i, then Q'_i likewise.
//! ```
//!
//! DDPG is the same with a local critic Q_i(o_i, a_i): which columns of the joint
//! `[o_0..o_{N−1} | a_0..a_{N−1}]` layout a critic reads is data ([`CriticInput`]), fixed per
//! agent at start-up from its learner (its team's `kind`), so the update never branches on the
//! algorithm. The update only sees a [`Minibatch`]: whoever gathers it (plain sampling, the
//! shuffle trick, PER) does not change the math.

use std::ops::Range;
use std::path::Path;

use burn::grad_clipping::GradientClippingConfig;
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};

use crate::buffer::{Layout, Minibatch};
use crate::config::{AlgoConfig, AlgoKind, Learner};
use crate::nets::{Blocks, Mlp, gumbel_noise, gumbel_softmax_segments, upload};
use crate::rng::Pcg64;

/// A piece of a critic's input row.
#[derive(Clone, Debug, PartialEq)]
pub enum Piece {
    /// Columns of the replay row `[obs | act]` (next observations for the target).
    Replay(Range<usize>),
    /// Agent j's action (a target action for the target critic; the replay one otherwise).
    Action(usize),
}

/// The columns agent i's critic reads, in order (MADDPG: all observations then all actions;
/// DDPG: its own observation and action), as the pieces each of the update's three critic
/// inputs is assembled from. Fixed per agent at start-up.
#[derive(Clone, Debug, PartialEq)]
pub struct CriticInput {
    /// Columns the critic reads.
    pub width: usize,
    /// The target critic's input: next observations, every action a fresh target action.
    pub(crate) target: Vec<Piece>,
    /// The online critic's input: replay columns only.
    pub(crate) replay: Vec<Piece>,
    /// The actor step's input: agent i's action fresh, everything else from the replay.
    pub(crate) actor: Vec<Piece>,
}

impl CriticInput {
    pub fn of(kind: AlgoKind, layout: &Layout, i: usize) -> Self {
        let (obs, actions): (Range<usize>, Vec<usize>) = match kind {
            AlgoKind::Maddpg => (0..layout.total_obs, (0..layout.n_agents()).collect()),
            AlgoKind::Ddpg => {
                let o = layout.obs_offsets[i];
                (o..o + layout.obs_dims[i], vec![i])
            }
        };
        let pieces = |fresh: &dyn Fn(usize) -> bool| pieces(&obs, &actions, layout, fresh);
        Self {
            width: obs.len() + actions.iter().map(|&j| layout.act_dims[j]).sum::<usize>(),
            target: pieces(&|_| true),
            replay: pieces(&|_| false),
            actor: pieces(&|j| j == i),
        }
    }
}

/// The pieces of a critic row reading columns `obs` and the `actions` of those agents: the
/// actions of agents `fresh(j)` are left to the caller, the other columns are replay slices,
/// neighbours merged into one.
fn pieces(
    obs: &Range<usize>,
    actions: &[usize],
    layout: &Layout,
    fresh: &dyn Fn(usize) -> bool,
) -> Vec<Piece> {
    let mut out = vec![Piece::Replay(obs.clone())];
    for &j in actions {
        if fresh(j) {
            out.push(Piece::Action(j));
            continue;
        }
        let o = layout.total_obs + layout.act_offsets[j];
        let cols = o..o + layout.act_dims[j];
        match out.last_mut() {
            Some(Piece::Replay(last)) if last.end == cols.start => last.end = cols.end,
            _ => out.push(Piece::Replay(cols)),
        }
    }
    out
}

impl CriticInput {
    /// The agents whose target actions the target critic reads.
    pub fn target_agents(&self) -> Vec<usize> {
        self.target
            .iter()
            .filter_map(|p| match p {
                Piece::Action(j) => Some(*j),
                Piece::Replay(_) => None,
            })
            .collect()
    }
}

/// Concatenate the pieces of a critic input along the last dimension: replay columns sliced
/// from `x`, actions from `action(j)`. One piece spanning all of `x` is `x` itself.
pub(crate) fn assemble<const D: usize>(
    pieces: &[Piece],
    x: &Tensor<D>,
    mut action: impl FnMut(usize) -> Tensor<D>,
) -> Tensor<D> {
    let w = x.dims()[D - 1];
    if let [Piece::Replay(r)] = pieces
        && *r == (0..w)
    {
        return x.clone();
    }
    let parts = pieces
        .iter()
        .map(|p| match p {
            Piece::Replay(r) => x.clone().narrow(D - 1, r.start, r.len()),
            Piece::Action(j) => action(*j),
        })
        .collect();
    Tensor::cat(parts, D - 1)
}

/// One agent's networks and optimisers.
pub struct AgentNets {
    /// Online actor, on the autodiff device.
    pub actor: Mlp,
    /// Online critic, on the autodiff device.
    pub critic: Mlp,
    /// Target actor, on the plain device.
    pub target_actor: Mlp,
    /// Target critic, on the plain device.
    pub target_critic: Mlp,
    /// A plain-device copy of the actor for acting, refreshed after each actor step.
    pub acting: Mlp,
    pub actor_optim: ModuleOptimizer,
    pub critic_optim: ModuleOptimizer,
    /// Adam learning rate of this agent's learner.
    pub lr: f64,
}

impl AgentNets {
    /// The four networks with their checkpoint names.
    pub fn nets(&self) -> [(&'static str, &Mlp); 4] {
        [
            ("actor", &self.actor),
            ("critic", &self.critic),
            ("target_actor", &self.target_actor),
            ("target_critic", &self.target_critic),
        ]
    }

    fn nets_mut(&mut self) -> [(&'static str, &mut Mlp); 4] {
        [
            ("actor", &mut self.actor),
            ("critic", &mut self.critic),
            ("target_actor", &mut self.target_actor),
            ("target_critic", &mut self.target_critic),
        ]
    }
}

/// Losses of one update.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UpdateStats {
    pub critic_loss: f32,
    pub actor_loss: f32,
    /// |Q_i(o, a) − y| per sample, when asked for (PER priorities).
    pub td_abs: Vec<f32>,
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
pub(crate) fn finite(agent: usize, quantity: &'static str, value: f32) -> Result<f32, NonFinite> {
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

/// All agents' learners.
pub struct Maddpg {
    pub cfg: AlgoConfig,
    pub layout: Layout,
    /// Plain device (targets, acting).
    pub device: Device,
    /// Autodiff device (online networks).
    pub train_device: Device,
    pub agents: Vec<AgentNets>,
    /// Per agent: the columns its critic reads (from its learner's kind).
    pub critic_inputs: Vec<CriticInput>,
    /// Scratch for Gumbel noise.
    noise: Vec<f32>,
    /// Scratch for the one upload of an update.
    pub(crate) upload: Vec<f32>,
    /// Time per phase of the updates, when measuring (`eamarl bench --profile`).
    pub profile: Option<Profile>,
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

/// An update's inputs, cut from its one upload in the order both updates write them: next
/// observations, critic input rows (on the autodiff device), rewards, 1 − done, the target
/// actors' Gumbel noise, the actor's, and the PER weights where there are any. `block(k)` takes
/// the next block of k columns (`[b, k]` agent by agent, `[m, b, k]` stacked).
pub(crate) struct UpdateInputs<const D: usize> {
    pub next: Tensor<D>,
    pub x: Tensor<D>,
    pub rew: Tensor<D>,
    pub not_done: Tensor<D>,
    pub noise: Tensor<D>,
    pub g: Tensor<D>,
    pub w: Option<Tensor<D>>,
}

impl<const D: usize> UpdateInputs<D> {
    /// The column counts: all observations, the critic input, all actions, this agent's action.
    pub fn cut(
        mut block: impl FnMut(usize) -> Tensor<D>,
        [to, width, ta, ad]: [usize; 4],
        weighted: bool,
    ) -> Self {
        Self {
            next: block(to),
            x: Tensor::from_inner(block(width)),
            rew: block(1),
            not_done: block(1),
            noise: block(ta),
            g: block(ad),
            w: weighted.then(|| block(1)),
        }
    }
}

/// [`Profile::mark`] when profiling.
pub(crate) fn mark(prof: &mut Option<Profile>, phase: Option<&'static str>, device: &Device) {
    if let Some(p) = prof {
        p.mark(phase, device);
    }
}

/// Adam with TensorFlow's epsilon and per-tensor gradient-norm clipping, as openai/maddpg.
pub fn adam(cfg: &AlgoConfig) -> ModuleOptimizer {
    AdamConfig::new()
        .with_epsilon(cfg.adam_eps as f32)
        .with_grad_clipping(Some(GradientClippingConfig::Norm(cfg.grad_clip as f32)))
        .init()
}

impl Maddpg {
    /// Fresh networks for every agent, drawn from `rng` in agent order
    /// (actor, critic, target actor, target critic).
    pub fn new(
        cfg: &AlgoConfig,
        learners: &[Learner],
        layout: Layout,
        device: &Device,
        rng: &mut Pcg64,
    ) -> Self {
        let device = device.clone().inner();
        let train_device = device.clone().autodiff();
        let h = cfg.hidden;
        let critic_inputs: Vec<CriticInput> = (0..layout.n_agents())
            .map(|i| CriticInput::of(learners[i].kind, &layout, i))
            .collect();
        let agents = (0..layout.n_agents())
            .map(|i| {
                let (od, ad) = (layout.obs_dims[i], layout.act_dims[i]);
                let cin = critic_inputs[i].width;
                let actor = Mlp::new(&[od, h, h, ad], rng, &train_device);
                let critic = Mlp::new(&[cin, h, h, 1], rng, &train_device);
                let target_actor = Mlp::new(&[od, h, h, ad], rng, &device);
                let target_critic = Mlp::new(&[cin, h, h, 1], rng, &device);
                AgentNets {
                    acting: actor.valid(),
                    actor,
                    critic,
                    target_actor,
                    target_critic,
                    actor_optim: adam(cfg),
                    critic_optim: adam(cfg),
                    lr: learners[i].lr,
                }
            })
            .collect();
        Self {
            cfg: cfg.clone(),
            layout,
            device,
            train_device,
            agents,
            critic_inputs,
            noise: Vec::new(),
            upload: Vec::new(),
            profile: None,
        }
    }

    /// When profiling, charge the time since the last mark to `phase` (`None`: start the clock).
    pub fn profile_mark(&mut self, phase: Option<&'static str>) {
        mark(&mut self.profile, phase, &self.device);
    }

    /// Soft actions for every agent from the flat observation `obs`: a fresh Gumbel-softmax
    /// sample (as the reference acts), or the softmax mode when `greedy`. Writes the flat
    /// action vector into `out`.
    pub fn act(&mut self, obs: &[f64], greedy: bool, rng: &mut Pcg64, out: &mut [f32]) {
        let l = &self.layout;
        let mut parts = Vec::with_capacity(l.n_agents());
        for (i, agent) in self.agents.iter().enumerate() {
            let (oo, od, ad) = (l.obs_offsets[i], l.obs_dims[i], l.act_dims[i]);
            let o: Vec<f32> = obs[oo..oo + od].iter().map(|&x| x as f32).collect();
            let logits = agent.acting.forward(upload(o, 1, od, &self.device));
            self.noise.resize(ad, 0.0);
            if greedy {
                self.noise.iter_mut().for_each(|g| *g = 0.0);
            } else {
                gumbel_noise(rng, &mut self.noise);
            }
            let g = upload(self.noise.clone(), 1, ad, &self.device);
            parts.push(gumbel_softmax_segments(
                logits,
                g,
                self.cfg.temperature,
                &l.act_segments[i],
            ));
        }
        let all = Tensor::cat(parts, 1).into_data();
        out.copy_from_slice(all.as_slice::<f32>().expect("f32 actions"));
    }

    /// One full update of agent `i` on `mb` (critic step, actor step, soft target updates).
    /// Gumbel noise is drawn from `rng`: first the targets' (all agents), then the actor's.
    /// Non-empty `mb.weights` weight the critic loss (PER); `want_td` returns |δ| per sample.
    ///
    /// Host↔device traffic is one upload (the minibatch and its noise, as one buffer) and one
    /// read-back (losses, checks and |δ|), so a GPU syncs once per update. A non-finite loss,
    /// gradient norm or parameter is an `Err`, found in that read-back before the target
    /// networks are touched (polyak averaging of finite values stays finite); the online
    /// networks of an update that failed are not to be trained on (training stops).
    pub fn update(
        &mut self,
        i: usize,
        mb: &Minibatch,
        want_td: bool,
        rng: &mut Pcg64,
    ) -> Result<UpdateStats, NonFinite> {
        let stats = self.update_online(i, mb, want_td, rng)?;
        self.polyak(i);
        Ok(stats)
    }

    /// Steps 4 of [`Maddpg::update`] alone: agent i's soft target updates, actor first.
    pub fn polyak(&mut self, i: usize) {
        mark(&mut self.profile, None, &self.device);
        let tau = self.cfg.tau;
        let agent = &mut self.agents[i];
        agent.target_actor = agent.target_actor.clone().polyak_from(&agent.actor, tau);
        agent.target_critic = agent.target_critic.clone().polyak_from(&agent.critic, tau);
        mark(&mut self.profile, Some("polyak"), &self.device);
    }

    /// Steps 1–3 of [`Maddpg::update`]: the critic and actor steps, the target networks left
    /// as they are (the simultaneous update order averages them after every agent's step).
    pub fn update_online(
        &mut self,
        i: usize,
        mb: &Minibatch,
        want_td: bool,
        rng: &mut Pcg64,
    ) -> Result<UpdateStats, NonFinite> {
        let mut prof = self.profile.take();
        mark(&mut prof, None, &self.device);
        let l = &self.layout;
        let cfg = &self.cfg;
        let b = mb.batch;
        let (to, ta) = (l.total_obs, l.total_act);
        let (oo, od, ad) = (l.obs_offsets[i], l.obs_dims[i], l.act_dims[i]);
        let width = l.critic_width();
        let input = &self.critic_inputs[i];

        // --- 0. one upload: next observations, replay rows, rewards, 1 − done, the targets'
        // Gumbel noise (every agent's, even where the critic reads only some: the same stream
        // whatever the critic), the actor's noise, and the PER weights, as blocks of one buffer
        let host = &mut self.upload;
        host.clear();
        host.extend_from_slice(&mb.next_obs);
        host.extend_from_slice(&mb.critic_in);
        host.extend_from_slice(&mb.rew);
        host.extend(mb.done.iter().map(|d| 1.0 - d));
        let noise_at = host.len();
        host.resize(noise_at + b * (ta + ad), 0.0);
        gumbel_noise(rng, &mut host[noise_at..]);
        host.extend_from_slice(&mb.weights);
        let mut up = Blocks::upload(host, &self.device);
        let UpdateInputs {
            next,
            x,
            rew,
            not_done,
            noise,
            g,
            w,
        } = UpdateInputs::cut(
            |k| up.take([b, k]),
            [to, width, ta, ad],
            !mb.weights.is_empty(),
        );
        mark(&mut prof, Some("upload"), &self.device);

        // --- 1. target y = r + γ(1 − d)·Q'_i(o', a'), all on the plain device
        let target_act = |j: usize| {
            let (o, d) = (l.obs_offsets[j], l.obs_dims[j]);
            let (a, k) = (l.act_offsets[j], l.act_dims[j]);
            let logits = self.agents[j]
                .target_actor
                .forward(next.clone().slice([0..b, o..o + d]));
            gumbel_softmax_segments(
                logits,
                noise.clone().slice([0..b, a..a + k]),
                cfg.temperature,
                &l.act_segments[j],
            )
        };
        let q_next_in = assemble(&input.target, &next, target_act);
        mark(&mut prof, Some("target actions"), &self.device);
        let q_next = self.agents[i].target_critic.forward(q_next_in);
        let y = rew.add(not_done.mul(q_next).mul_scalar(cfg.gamma));
        mark(&mut prof, Some("target Q"), &self.device);

        // --- 2. critic step: L_Q = mean w·(Q_i(o, a) − y)²  (w = 1 without PER)
        let critic_x = assemble(&input.replay, &x, |_| unreachable!("replay pieces only"));
        let agent = &mut self.agents[i];
        let q = agent.critic.forward(critic_x);
        let td = q.sub(Tensor::from_inner(y));
        let td_abs = want_td.then(|| td.clone().inner().abs().reshape([b]));
        let sq = td.square();
        let critic_loss = match w {
            Some(w) => sq.mul(Tensor::from_inner(w)).mean(),
            None => sq.mean(),
        };
        let critic_loss_value = critic_loss.clone().inner();
        mark(&mut prof, Some("critic forward"), &self.device);
        let grads = GradientsParams::from_grads(critic_loss.backward(), &agent.critic);
        let critic_grad_sq = agent.critic.grad_sq_norm(&grads);
        mark(&mut prof, Some("critic backward"), &self.device);
        agent.critic = agent
            .critic_optim
            .step(agent.lr, agent.critic.clone(), grads);
        let critic_sum = agent.critic.param_sum();
        mark(&mut prof, Some("critic step"), &self.device);

        // --- 3. actor step through the updated critic (its parameters take no gradient), with
        // â_i in agent i's action slot and the replay actions elsewhere
        let logits = agent.actor.forward(x.clone().slice([0..b, oo..oo + od]));
        let g = Tensor::from_inner(g);
        let a_hat = gumbel_softmax_segments(logits.clone(), g, cfg.temperature, &l.act_segments[i]);
        let q_in = assemble(&input.actor, &x, |_| a_hat.clone());
        let frozen_critic = agent.critic.clone().no_grad();
        let q = frozen_critic.forward(q_in);
        let p_reg = logits.square().mean().mul_scalar(cfg.p_reg);
        let actor_loss = q.mean().neg().add(p_reg);
        let actor_loss_value = actor_loss.clone().inner();
        mark(&mut prof, Some("actor forward"), &self.device);
        let grads = GradientsParams::from_grads(actor_loss.backward(), &agent.actor);
        let actor_grad_sq = agent.actor.grad_sq_norm(&grads);
        mark(&mut prof, Some("actor backward"), &self.device);
        agent.actor = agent.actor_optim.step(agent.lr, agent.actor.clone(), grads);
        agent.acting = agent.actor.valid();
        let actor_sum = agent.actor.param_sum();
        mark(&mut prof, Some("actor step"), &self.device);

        // --- one read-back: losses, checks (in the order the values arose) and |δ|
        let mut parts = vec![
            critic_loss_value,
            critic_grad_sq,
            critic_sum,
            actor_loss_value,
            actor_grad_sq,
            actor_sum,
        ];
        parts.extend(td_abs);
        let back = Tensor::cat(parts, 0).into_data();
        let v = back.as_slice::<f32>().expect("f32 read-back");
        mark(&mut prof, Some("read-back"), &self.device);
        self.profile = prof;
        let critic_loss = finite(i, "critic loss", v[0])?;
        finite(i, "critic gradient norm", v[1].sqrt())?;
        finite(i, "critic parameters", v[2])?;
        let actor_loss = finite(i, "actor loss", v[3])?;
        finite(i, "actor gradient norm", v[4].sqrt())?;
        finite(i, "actor parameters", v[5])?;
        let td_abs = v[6..].to_vec();

        Ok(UpdateStats {
            critic_loss,
            actor_loss,
            td_abs,
        })
    }

    /// The files [`Maddpg::save`] writes, in order.
    pub fn file_names(&self) -> Vec<String> {
        (0..self.agents.len())
            .flat_map(|i| {
                [
                    "actor",
                    "critic",
                    "target_actor",
                    "target_critic",
                    "actor_optim",
                    "critic_optim",
                ]
                .map(|n| format!("agent{i}_{n}.bpk"))
            })
            .collect()
    }

    /// Write every network and optimiser of every agent as burnpack files into `dir`
    /// (`agent{i}_{actor,critic,target_actor,target_critic}.bpk` and `agent{i}_*_optim.bpk`).
    pub fn save(&self, dir: &Path) -> Result<(), burn::store::RecordError> {
        for (i, a) in self.agents.iter().enumerate() {
            let file = |name: &str| dir.join(format!("agent{i}_{name}.bpk"));
            for (name, net) in a.nets() {
                net.clone().save_file(file(name))?;
            }
            a.actor_optim.save(file("actor_optim"))?;
            a.critic_optim.save(file("critic_optim"))?;
        }
        Ok(())
    }

    /// Load what [`Maddpg::save`] wrote, into networks of the same shapes. The error names the
    /// file that failed.
    pub fn load(&mut self, dir: &Path) -> Result<(), (String, burn::store::RecordError)> {
        for (i, a) in self.agents.iter_mut().enumerate() {
            let file = |name: &str| dir.join(format!("agent{i}_{name}.bpk"));
            let named = |name: &str| {
                let p = file(name).display().to_string();
                move |e| (p, e)
            };
            for (name, net) in a.nets_mut() {
                *net = net.clone().try_load_file(file(name)).map_err(named(name))?;
            }
            a.actor_optim = adam(&self.cfg)
                .load(file("actor_optim"))
                .map_err(named("actor_optim"))?;
            a.critic_optim = adam(&self.cfg)
                .load(file("critic_optim"))
                .map_err(named("critic_optim"))?;
            a.acting = a.actor.valid();
        }
        Ok(())
    }
}
