//! MADDPG with parameter sharing (`share_params = "actor"` or `"all"`): the m agents
//! j_0 … j_{m−1} of one homogeneous group share one actor μ (and with `"all"` one critic Q),
//! each network reading the agent's one-hot index e_k among the m after its own inputs, and
//! the group trains in **one** update on **one** minibatch, all its agents' rows at once (m·b
//! rows per network), as BenchMARL's and EPyMARL's shared networks do. The minibatch
//! (o, a, r_{j_k}, o', d_{j_k}) is sampled once for the group, with every agent's own reward
//! and terminated flag:
//!
//! ```text
//! 1. target:  a'_j = softmax(μ'(o'_j ⊕ e_k) + g_j) for the group's agent j = j_k, the other
//!             agents' offered next actions — computed once, for every k;
//!             y_k = r_{j_k} + γ(1 − d_{j_k})·Q'(o', a' ⊕ e_k)                 (Q'_k(o', a'): "actor")
//! 2. critic:  L_Q = mean over k and samples of w·(Q(o, a ⊕ e_k) − y_k)²    → one Adam step
//!             ("actor": each agent's own critic Q_k(o, a), the sum of their MADDPG losses)
//! 3. actor:   â_k = softmax(μ(o_{j_k} ⊕ e_k) + g_k) in agent j_k's action slot (the replay's
//!             elsewhere), L_π = −mean over k and samples of Q(o, a_{…â_k…} ⊕ e_k)
//!             + p_reg·mean over k of μ(o_{j_k} ⊕ e_k)²                    → one Adam step
//! 4. targets: μ' ← (1−τ)μ' + τμ, then the critic(s) likewise.
//! ```
//!
//! So one update of a shared group is one Adam step of each of its networks on the m agents'
//! rows, and E extra updates (EA) are E more such group updates on shuffled minibatches: per
//! interval the group does 1 + E updates where m unshared agents do m·(1 + E). The shuffle σ
//! permutes the group's agents inside the sampled transition (observations, actions, rewards
//! and flags together); the index e_k is the slot's, so the agent σ puts at slot k is agent k
//! of the relabelled transition, and the shared critic sees the permuted agents with the
//! slots' indices. PER samples the group's minibatch from its first agent's priorities and
//! sets each sample's priority to the largest |δ| among the group's m rows of it.
//!
//! MATD3 (`kind = "matd3"`) shares the same way with its three changes ([`crate::algo::matd3`])
//! made group-wide: a second set of critics Q₂ beside Q (shared or per agent as Q), each step
//! 2 on the same y; in step 1 critic k's target reads agent j_k's own target action smoothed,
//! `softmax(μ'(o'_{j_k} ⊕ e_k) + clip(σε_k, −c, c) + g_{j_k})` (the other members' unsmoothed,
//! as an unshared MATD3 agent sees its peers'), and `min(Q'₁, Q'₂)`; steps 3 and 4 only on
//! every `policy_delay`-th update of the group. PER's |δ| are critic 1's.

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};

use crate::algo::critic::{CriticInput, Piece, assemble};
use crate::algo::learner::{
    AgentLearner, NewAgent, NonFinite, Offer, Product, ProductsOf, Profile, Saved, Update,
    UpdateStats, adam, critic_products, forward_products, mark, smoothed_action,
};
use crate::algo::settings::{AlgoConfig, Matd3Config, ShareParams};
use crate::algo::steps::{ACTOR, CRITIC, CRITIC2, adam_step, deterministic_act, read_back};
use crate::data::buffer::Layout;
use crate::env::ActionHead;
use crate::nets::{Mlp, head_action, normal_noise, with_index};
use crate::rng::Pcg64;

/// The group's critics: one shared (`"all"`), or one per agent (`"actor"`). One module, so one
/// optimiser steps them on one loss (each agent's critic gets its own loss's gradient: the
/// same Adam step, per-tensor clipping included, as one optimiser each).
#[derive(Module, Debug)]
pub struct Critics {
    pub nets: Vec<Mlp>,
}

crate::saved_module!(Critics);

impl Critics {
    pub(crate) fn polyak_from(self, online: &Critics, tau: f64) -> Critics {
        let nets = self
            .nets
            .into_iter()
            .zip(&online.nets)
            .map(|(t, o)| t.polyak_from(o, tau))
            .collect();
        Critics { nets }
    }

    /// Q of every agent's rows `ins[k]` (`[b, width]` each) stacked `[m·b, 1]`: the shared
    /// critic on them all with their indices, or agent k's critic on its rows.
    pub(crate) fn forward(&self, ins: Vec<Tensor<2>>) -> Tensor<2> {
        match self.nets.as_slice() {
            [shared] => shared.forward_indexed(ins),
            nets => Tensor::cat(nets.iter().zip(ins).map(|(q, x)| q.forward(x)).collect(), 0),
        }
    }

    /// [`Critics::forward`] where every agent's rows are the same `x`.
    pub(crate) fn forward_same(&self, x: Tensor<2>, m: usize) -> Tensor<2> {
        match self.nets.as_slice() {
            [shared] => shared.forward_indexed_same(x, m),
            _ => self.forward(vec![x; m]),
        }
    }
}

/// MATD3's additions to a shared group: the second critics, their targets and optimiser, the
/// smoothing and delay settings, and whether the last update stepped the actor.
pub struct Twin {
    pub critics: Critics,
    pub target_critics: Critics,
    pub optim: ModuleOptimizer,
    pub settings: Matd3Config,
    due: bool,
}

impl Critics {
    /// Fresh critics: `n` networks of shape `dims`, drawn from `rng` in order.
    pub(crate) fn new(n: usize, dims: &[usize], rng: &mut Pcg64, device: &Device) -> Self {
        Critics {
            nets: (0..n).map(|_| Mlp::new(dims, rng, device)).collect(),
        }
    }

    /// Q of each agent's critic input with its own action fresh, `[m·b, 1]`: the shared
    /// critic on the replay row `x` with member k's action columns replaced by `fresh[k]`
    /// (and its index), or member k's critic on its input assembled from `pieces[k]`.
    pub(crate) fn forward_fresh(
        &self,
        x: &Tensor<2>,
        fresh: Vec<Tensor<2>>,
        g: &Group<'_>,
        l: &Layout,
        pieces: &[Vec<Piece>],
    ) -> Tensor<2> {
        match self.nets.as_slice() {
            // the shared critic: agent k's action columns of the replay row replaced
            [shared] => {
                let cols = g.members.iter().map(|&j| l.total_obs + l.act_offsets[j]);
                shared.forward_indexed_replacing(x.clone(), cols.zip(fresh).collect())
            }
            _ => {
                let ins = fresh.into_iter().enumerate();
                self.forward(
                    ins.map(|(k, a)| assemble(&pieces[k], x, |_| a.clone()))
                        .collect(),
                )
            }
        }
    }
}

/// A group's m agents' rows of a minibatch of b samples, stacked agent-major (member k's b
/// rows at k·b): how a shared network sees the group.
pub(crate) struct Group<'a> {
    pub members: &'a [usize],
    pub b: usize,
}

/// Agent `agent`'s one-hot index in a group of `members`, as (position, group size).
pub(crate) fn member_index(members: &[usize], agent: usize) -> (usize, usize) {
    let k = members.iter().position(|&j| j == agent);
    (k.expect("an agent of the group"), members.len())
}

impl Group<'_> {
    /// Agent j's position among the members, if it is one.
    pub fn member(&self, j: usize) -> Option<usize> {
        self.members.iter().position(|&g| g == j)
    }

    /// Every agent's next action that `u`'s target critic input reads (`None` for the
    /// others): member k's block of the group's `sample` (`[m·b, act]`), any other agent's
    /// offer.
    pub fn next_actions(&self, u: &Update<'_>, sample: &Tensor<2>) -> Vec<Option<Tensor<2>>> {
        let targets = u.input.target_agents();
        (0..u.layout.n_agents())
            .map(|j| {
                targets.contains(&j).then(|| match self.member(j) {
                    Some(k) => self.block(sample, k),
                    None => u.offered(j),
                })
            })
            .collect()
    }

    /// The members' columns of `t` (`[b, ·]`; `cols(j)`: agent j's offset and width) as one
    /// block of m·b rows.
    pub fn rows(&self, t: &Tensor<2>, cols: impl Fn(usize) -> (usize, usize)) -> Tensor<2> {
        let b = self.b;
        let parts = self.members.iter().map(|&j| {
            let (o, d) = cols(j);
            t.clone().slice([0..b, o..o + d])
        });
        Tensor::cat(parts.collect(), 0)
    }

    /// Member k's b rows of an `[m·b, ·]` block.
    pub fn block(&self, t: &Tensor<2>, k: usize) -> Tensor<2> {
        let (b, w) = (self.b, t.dims()[1]);
        t.clone().slice([k * b..(k + 1) * b, 0..w])
    }

    /// Columns k·w..(k+1)·w of a `[b, m·w]` block (member k's, e.g. its noise) stacked as
    /// `[m·b, w]`; w = 1 stacks a `[b, m]` block of rewards or flags into one column.
    pub fn split(&self, t: &Tensor<2>, w: usize) -> Tensor<2> {
        let (b, m) = (self.b, self.members.len());
        Tensor::cat(
            (0..m)
                .map(|k| t.clone().slice([0..b, k * w..(k + 1) * w]))
                .collect(),
            0,
        )
    }
}

/// A group's shared MADDPG learner (MATD3's with [`SharedMaddpg::twin`]).
pub struct SharedMaddpg {
    /// The group's agents, in agent order (`e_k` is member k's index).
    pub members: Vec<usize>,
    /// The shared actor μ(o ⊕ e), on the autodiff device.
    pub actor: Mlp,
    pub critics: Critics,
    pub target_actor: Mlp,
    pub target_critics: Critics,
    /// A plain-device copy of the actor for acting.
    pub acting: Mlp,
    pub actor_optim: ModuleOptimizer,
    pub critic_optim: ModuleOptimizer,
    pub lr: f64,
    /// MATD3's second critics and settings (`None`: MADDPG).
    pub twin: Option<Twin>,
    /// Per member: its critic input with its own action fresh (the actor step's).
    actor_pieces: Vec<Vec<Piece>>,
}

impl SharedMaddpg {
    /// Fresh networks drawn from `rng`, as MADDPG draws an agent's: actor, critic(s), target
    /// actor, target critic(s); with `twin` (MATD3) as MATD3 draws them: actor, critic(s) 1,
    /// critic(s) 2, then their targets in that order.
    pub fn new(a: &NewAgent<'_>, twin: bool, rng: &mut Pcg64) -> Self {
        let (h, td, d, l) = (a.cfg.hidden, a.train_device, a.device, a.layout);
        let m = a.members.len();
        let all = a.share == ShareParams::All;
        let (critics, width) = if all {
            (1, a.critic_width + m)
        } else {
            (m, a.critic_width)
        };
        let actor_dims = [a.obs_dim + m, h, h, a.act_dim];
        let actor = Mlp::new(&actor_dims, rng, td);
        let critic = |rng: &mut Pcg64, dev| Critics::new(critics, &[width, h, h, 1], rng, dev);
        let critics_online = critic(rng, td);
        let critics2 = twin.then(|| critic(rng, td));
        let target_actor = Mlp::new(&actor_dims, rng, d);
        let target_critics = critic(rng, d);
        let twin = critics2.map(|critics| Twin {
            critics,
            target_critics: critic(rng, d),
            optim: adam(a.cfg),
            settings: a.cfg.matd3.clone(),
            due: false,
        });
        Self {
            members: a.members.to_vec(),
            acting: actor.valid(),
            actor,
            critics: critics_online,
            target_actor,
            target_critics,
            actor_optim: adam(a.cfg),
            critic_optim: adam(a.cfg),
            lr: a.lr,
            twin,
            actor_pieces: a
                .members
                .iter()
                .map(|&j| CriticInput::of(true, l, j).actor)
                .collect(),
        }
    }

    /// Agent `agent`'s index in the group, as (position, group size).
    fn index(&self, agent: usize) -> (usize, usize) {
        member_index(&self.members, agent)
    }
}

/// The shared target actor offers agent k's target action `softmax(μ'(o' ⊕ e_k) + g)`.
struct Indexed(Mlp, (usize, usize));

impl Offer for Indexed {
    fn next_action(
        &self,
        obs: Tensor<2>,
        noise: Tensor<2>,
        head: &ActionHead,
        cfg: &AlgoConfig,
    ) -> Tensor<2> {
        head_action(
            self.0.forward(with_index(obs, Some(self.1))),
            noise,
            cfg.temperature,
            head,
        )
    }
}

/// Step 2 for one set of critics: `L_Q = mean over k and samples of w·(Q(o, a ⊕ e_k) − y_k)²`
/// on all m·b rows (per-agent critics: the sum of their MADDPG losses) and one Adam step.
/// Returns the checks the read-back looks at and, when `want_td`, each sample's largest |δ|
/// among its m rows (its PER priority).
#[allow(clippy::too_many_arguments)]
pub(crate) fn critic_step(
    critics: &mut Critics,
    optim: &mut ModuleOptimizer,
    u: &Update<'_>,
    y: Tensor<2>,
    m: usize,
    lr: f64,
    prof: &mut Option<Profile>,
    phases: [&'static str; 3],
) -> ([Tensor<1>; 3], Option<Tensor<1>>) {
    let (dev, b) = (u.device, u.batch);
    let td = critics
        .forward_same(u.inputs.x.clone(), m)
        .sub(Tensor::from_inner(y));
    let td_abs = u.want_td.then(|| {
        td.clone()
            .inner()
            .abs()
            .reshape([m, b])
            .max_dim(0)
            .reshape([b])
    });
    let mut sq = td.square();
    if let Some(w) = &u.inputs.w {
        sq = sq.mul(Tensor::from_inner(Tensor::cat(vec![w.clone(); m], 0)));
    }
    let mean = sq.mean();
    let value = mean.clone().inner();
    // one shared critic: the mean over every row; one critic per agent: the sum of each
    // one's MADDPG loss (the mean over its own rows)
    let loss = match critics.nets.len() {
        1 => mean,
        n => mean.mul_scalar(n as f64),
    };
    mark(prof, Some(phases[0]), dev);
    let grads = GradientsParams::from_grads(loss.backward(), &*critics);
    let sq_norms = critics.nets.iter().map(|n| n.grad_sq_norm(&grads));
    let grad_sq = Tensor::cat(sq_norms.collect(), 0).sum();
    mark(prof, Some(phases[1]), dev);
    *critics = optim.step(lr, critics.clone(), grads);
    let sums = critics.nets.iter().map(|n| n.param_sum());
    let checks = [value, grad_sq, Tensor::cat(sums.collect(), 0).sum()];
    mark(prof, Some(phases[2]), dev);
    (checks, td_abs)
}

impl AgentLearner for SharedMaddpg {
    fn loss_names(&self) -> &'static [&'static str] {
        match self.twin {
            None => &[CRITIC.column, ACTOR.column],
            Some(_) => &[CRITIC.column, CRITIC2.column, ACTOR.column],
        }
    }

    /// Every agent's fresh action in the actor step: m actions' noise per sample.
    fn actor_cols(&self, act_dim: usize) -> usize {
        act_dim * self.members.len()
    }

    /// MATD3: ε for the smoothing of every member's own target action, m actions' per sample.
    fn extra_noise(&self, act_dim: usize) -> usize {
        self.twin
            .as_ref()
            .map_or(0, |_| act_dim * self.members.len())
    }

    fn draw_noise(&self, rng: &mut Pcg64, out: &mut [f32]) {
        if self.twin.is_some() {
            normal_noise(rng, out);
        }
    }

    fn act(
        &self,
        agent: usize,
        obs: Tensor<2>,
        head: &ActionHead,
        greedy: bool,
        rng: &mut Pcg64,
        cfg: &AlgoConfig,
    ) -> Tensor<2> {
        let o = with_index(obs, Some(self.index(agent)));
        deterministic_act(&self.acting, o, head, greedy, rng, cfg)
    }

    fn offer(&self, agent: usize) -> Box<dyn Offer> {
        Box::new(Indexed(self.target_actor.clone(), self.index(agent)))
    }

    fn update(
        &mut self,
        u: Update<'_>,
        prof: &mut Option<Profile>,
    ) -> Result<UpdateStats, NonFinite> {
        let (dev, b, l, cfg) = (u.device, u.batch, u.layout, u.cfg);
        let m = self.members.len();
        let lead = u.agent;
        let grp = Group {
            members: &self.members,
            b,
        };
        let block = |t: &Tensor<2>, k| grp.block(t, k);
        let obs = |j: usize| (l.obs_offsets[j], l.obs_dims[j]);
        let head = &l.act_heads[lead];
        let ad = l.act_dims[lead];

        // --- 1. target y_k = r_k + γ(1 − d_k)·Q'(o', a' ⊕ e_k); the group's target actions
        // once, as one batch through the shared target actor
        let logits = self
            .target_actor
            .forward_stacked(grp.rows(&u.inputs.next, obs), m);
        let noise = grp.rows(&u.inputs.noise, |j| (l.act_offsets[j], l.act_dims[j]));
        let next = head_action(logits.clone(), noise.clone(), cfg.temperature, head);
        let plain = grp.next_actions(&u, &next);
        let target_action = |j: usize| plain[j].clone().expect("a target agent's action");
        let q_next = match &self.twin {
            None => {
                let q_next_in = assemble(&u.input.target, &u.inputs.next, target_action);
                mark(prof, Some("target actions"), dev);
                self.target_critics.forward_same(q_next_in, m)
            }
            Some(t) => {
                // MATD3: critic k's input has agent j_k's own target action smoothed, with
                // ε_k (the extra noise's k-th action columns), the other members' as they are
                let s = &t.settings;
                let eps = u
                    .inputs
                    .extra
                    .as_ref()
                    .expect("MATD3 draws its smoothing noise");
                let smooth = grp
                    .split(eps, ad)
                    .mul_scalar(s.target_noise)
                    .clamp(-s.noise_clip, s.noise_clip);
                let smoothed = smoothed_action(logits, noise, Some(smooth), head, cfg.temperature);
                let ins: Vec<Tensor<2>> = (0..m)
                    .map(|k| {
                        assemble(&u.input.target, &u.inputs.next, |j| match grp.member(j) {
                            Some(kj) if kj == k => block(&smoothed, k),
                            _ => target_action(j),
                        })
                    })
                    .collect();
                mark(prof, Some("target actions"), dev);
                let q2 = t.target_critics.forward(ins.clone());
                self.target_critics.forward(ins).min_pair(q2)
            }
        };
        let (rew, not_done) = (
            grp.split(&u.inputs.rew, 1),
            grp.split(&u.inputs.not_done, 1),
        );
        let y = rew.add(not_done.mul(q_next).mul_scalar(cfg.gamma));
        mark(prof, Some("target Q"), dev);

        // --- 2. critic step(s) on all m·b rows, each set to the same y
        let (critic, td_abs) = critic_step(
            &mut self.critics,
            &mut self.critic_optim,
            &u,
            y.clone(),
            m,
            self.lr,
            prof,
            ["critic forward", "critic backward", "critic step"],
        );
        let mut roles = vec![(&CRITIC, critic)];
        if let Some(t) = &mut self.twin {
            let phases = ["critic 2 forward", "critic 2 backward", "critic 2 step"];
            let (c2, _) = critic_step(
                &mut t.critics,
                &mut t.optim,
                &u,
                y,
                m,
                self.lr,
                prof,
                phases,
            );
            roles.push((&CRITIC2, c2));
            // MATD3's delay: the actor (and the targets) every policy_delay-th group update
            t.due = t.settings.due(u.step);
            if !t.due {
                return read_back(&u, roles, td_abs, prof);
            }
        }

        // --- 3. actor step: every agent's fresh action in its own slot, through the updated
        // critic(s) (their parameters take no gradient)
        let x = &u.inputs.x;
        let g = Tensor::from_inner(u.inputs.g.clone());
        // every agent's observation rows as one batch (the actor's input, with their indices)
        let logits = self.actor.forward_stacked(grp.rows(x, obs), m);
        let g = grp.split(&g, ad);
        let a_hat = head_action(logits.clone(), g, cfg.temperature, head);
        let fresh: Vec<Tensor<2>> = (0..m).map(|k| block(&a_hat, k)).collect();
        let frozen = self.critics.clone().no_grad();
        let q = frozen.forward_fresh(x, fresh, &grp, l, &self.actor_pieces);
        let p_reg = logits.square().mean().mul_scalar(cfg.p_reg);
        let loss = q.mean().neg().add(p_reg);
        let actor = adam_step(
            &mut self.actor,
            &mut self.actor_optim,
            self.lr,
            loss,
            prof,
            dev,
            ["actor forward", "actor backward", "actor step"],
        );
        self.acting = self.actor.valid();
        roles.push((&ACTOR, actor));

        read_back(&u, roles, td_abs, prof)
    }

    /// Step 4: μ' ← (1−τ)μ' + τμ, then the critic(s) likewise (MATD3: after the updates that
    /// stepped the actor only, critics 2 too).
    fn soft_update(&mut self, tau: f64) {
        if let Some(t) = &mut self.twin {
            if !std::mem::take(&mut t.due) {
                return;
            }
            t.target_critics = t.target_critics.clone().polyak_from(&t.critics, tau);
        }
        self.target_actor = self.target_actor.clone().polyak_from(&self.actor, tau);
        self.target_critics = self.target_critics.clone().polyak_from(&self.critics, tau);
    }

    fn records(&self) -> Vec<(&'static str, &dyn Saved)> {
        let mut out: Vec<(&'static str, &dyn Saved)> = vec![
            ("actor", &self.actor),
            ("critic", &self.critics),
            ("target_actor", &self.target_actor),
            ("target_critic", &self.target_critics),
            ("actor_optim", &self.actor_optim),
            ("critic_optim", &self.critic_optim),
        ];
        if let Some(t) = &self.twin {
            out.push(("critic2", &t.critics));
            out.push(("target_critic2", &t.target_critics));
            out.push(("critic2_optim", &t.optim));
        }
        out
    }

    fn records_mut(&mut self) -> Vec<(&'static str, &mut dyn Saved)> {
        let mut out: Vec<(&'static str, &mut dyn Saved)> = vec![
            ("actor", &mut self.actor),
            ("critic", &mut self.critics),
            ("target_actor", &mut self.target_actor),
            ("target_critic", &mut self.target_critics),
            ("actor_optim", &mut self.actor_optim),
            ("critic_optim", &mut self.critic_optim),
        ];
        if let Some(t) = &mut self.twin {
            out.push(("critic2", &mut t.critics));
            out.push(("target_critic2", &mut t.target_critics));
            out.push(("critic2_optim", &mut t.optim));
        }
        out
    }

    fn loaded(&mut self) {
        self.acting = self.actor.valid();
    }

    fn lr(&self) -> f64 {
        self.lr
    }

    /// MADDPG's (MATD3's are not modelled) on the group's m·b rows: the other target agents'
    /// offers on b rows; a replay row's first-layer product of the shared critic once per
    /// sample; the index's product (`[m·b, m] × [m, h]`) only in the online networks, whose
    /// W_e takes a gradient; with `"actor"` each member's own critic on b rows.
    fn products(&self, of: &ProductsOf<'_>) -> Option<Vec<Product>> {
        if self.twin.is_some() {
            return None;
        }
        let (b, m, l) = (of.batch, self.members.len(), of.layout);
        let mb = m * b;
        let actor = self.actor.widths();
        let (d_o, h, d_a) = (actor[0] - m, actor[1], actor[3]);
        let hidden = |out: usize| [(mb, h, h), (mb, h, out)];
        let hidden_bwd = |out: usize| [(h, mb, h), (h, mb, out), (mb, h, h), (mb, out, h)];
        let mut p = Vec::new();
        // 1. the other target agents' offers, the members' target actions
        for j in of.input.target_agents() {
            if !self.members.contains(&j) {
                p.extend(forward_products(b, &[l.obs_dims[j], h, h, l.act_dims[j]]));
            }
        }
        p.push((mb, d_o, h));
        p.extend(hidden(d_a));
        match self.critics.nets.as_slice() {
            [shared] => {
                let width = shared.widths()[0] - m;
                // target Q; the critic's forward and gradients; the frozen critic with each
                // member's fresh action and its input gradients down to the actions
                p.push((b, width, h));
                p.extend(hidden(1));
                p.extend([(b, width, h), (mb, m, h)]);
                p.extend(hidden(1));
                p.extend([(width, b, h), (m, mb, h)]);
                p.extend(hidden_bwd(1));
                p.push((b, width, h));
                p.extend((0..m).map(|_| (b, d_a, h)));
                p.extend(hidden(1));
                p.extend([(mb, 1, h), (mb, h, h)]);
                p.extend((0..m).map(|_| (b, h, d_a)));
            }
            nets => {
                for critic in nets {
                    p.extend(critic_products(b, &critic.widths()));
                }
            }
        }
        // 3. the actor step: forward with the index's product, its gradients
        p.extend([(mb, d_o, h), (mb, m, h)]);
        p.extend(hidden(d_a));
        p.extend([(d_o, mb, h), (m, mb, h)]);
        p.extend(hidden_bwd(d_a));
        Some(p)
    }

    crate::learner_as_any!();
}
