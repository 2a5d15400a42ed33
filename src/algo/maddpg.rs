//! MADDPG, DDPG and MATD3 for a group of m ≥ 1 agents, as openai/maddpg trains MADDPG
//! (`mpe-spec.md` §7) and Ackermann et al. 2019 ("Reducing Overestimation Bias in Multi-Agent
//! Domains Using Double Centralized Critics") change it — one update, written once.
//!
//! The group j_0 … j_{m−1} is one agent (m = 1: every agent its own learner) or a homogeneous
//! group sharing its networks (`share_params`): one actor μ and, with `"all"`, one critic,
//! each reading member k's one-hot index e_k after its inputs (`"actor"`: member k has its own
//! critic Q_k; m = 1: no index). The group trains in one update on one minibatch, its members'
//! rows at once (m·b rows per network), each member with its own reward r_k and flag d_k:
//!
//! ```text
//! 1. target:  a'_j = softmax(μ'(o'_j ⊕ e_j) + g_j) for the members, the other agents' offered
//!             next actions (their target actors');
//!             y_k = r_k + γ(1 − d_k)·Q'_k(o', a')
//! 2. critic:  L_Q = mean over k and samples of w·(Q_k(o, a) − y_k)²     → one Adam step
//! 3. actor:   â_k = softmax(μ(o_{j_k} ⊕ e_k) + g_k) in member k's action slot (the replay's
//!             elsewhere), L_π = −mean over k, samples of Q_k(o, a_{..â_k..})
//!             + p_reg·mean μ(o_{j_k} ⊕ e_k)²                                  → one Adam step
//! 4. targets: μ' ← (1−τ)μ' + τμ, then Q' likewise.
//! ```
//!
//! For m = 1 this is openai/maddpg's update of agent i exactly. DDPG is the same with a local
//! critic Q_i(o_i, a_i) (which columns a critic reads is its [`CriticInput`]). MATD3 is TD3's
//! three changes, as data of the same update ([`Td3`]):
//!
//! ```text
//! 1. a'_{j_k} in member k's target row is smoothed, softmax(μ'(o'_{j_k} ⊕ e_k)
//!    + clip(σ·ε_k, −c, c) + g), ε ~ N(0, 1) (the other members' unsmoothed, as an unshared
//!    MATD3 agent sees its peers'); y_k = r_k + γ(1 − d_k)·min(Q'_k1, Q'_k2)(o', a')
//! 2. both critics regress to the same y                              → an Adam step each
//! 3, 4. the actor step (through critic 1) and every soft target update only on every
//!    `policy_delay`-th update of the group.
//! ```
//!
//! Smoothing for a Gumbel-softmax actor: TD3 adds clipped Gaussian noise to the continuous
//! target action so that the target value is an average over a small neighbourhood of it; our
//! actions are points on a simplex, where additive noise would leave it, so the noise is added
//! to μ'_i's logits before the softmax (a bounded head's to its action, clipped to [−1, 1]).
//!
//! The critic is a part the learner is given ([`Critic`]): the MLP on the joint row
//! ([`crate::algo::mlp_critic`]) or another kind. E extra updates (EA) are E more such group
//! updates on shuffled minibatches: the shuffle σ permutes the group's agents inside the
//! sampled transition, and e_k is the slot's, so the agent σ puts at slot k is agent k of the
//! relabelled transition. PER samples a group's minibatch with its first agent's priorities
//! and gives a sample the largest |δ| of its m rows (critic 1's).
//!
//! [`CriticInput`]: crate::algo::critic::CriticInput

use burn::optim::ModuleOptimizer;
use burn::tensor::Tensor;

use crate::algo::critic::{Critic, CriticSpec};
use crate::algo::group::{Actor, Group};
use crate::algo::learner::{
    Acting, AgentLearner, NewAgent, Noises, NonFinite, Offer, Product, Update, UpdateStats,
    backward_products, forward_products,
};
use crate::algo::saved::adam;
use crate::algo::settings::Matd3Config;
use crate::algo::steps::{
    ACTOR, CRITIC, CRITIC2, adam_step, critic_step, deterministic_act, read_back, smoothed_action,
};
use crate::data::buffer::Layout;
use crate::env::ActionHead;
use crate::nets::{Mlp, head_action, with_index};
use crate::rng::Pcg64;

/// A group's MADDPG (DDPG, MATD3) learner with critics of kind `C`.
pub struct Maddpg<C: Critic> {
    pub group: Group,
    /// The members' action head and width (a group is homogeneous).
    head: ActionHead,
    act_dim: usize,
    /// μ, on the autodiff device, and its acting copy.
    pub actor: Actor,
    pub critic: C,
    /// μ' and Q', on the plain device.
    pub target_actor: Mlp,
    pub target_critic: C,
    pub actor_optim: ModuleOptimizer,
    pub critic_optim: ModuleOptimizer,
    lr: f64,
    /// Gumbel-softmax temperature; σ of a bounded head's exploration noise.
    temperature: f64,
    action_noise: f64,
    /// MATD3's changes (`None`: MADDPG, DDPG).
    pub td3: Option<Td3<C>>,
}

/// MATD3's second critic, its target and optimiser, the smoothing and delay settings, and
/// whether the last update stepped the actor (so that the soft target update is due).
pub struct Td3<C: Critic> {
    pub critic: C,
    pub target_critic: C,
    pub optim: ModuleOptimizer,
    pub settings: Matd3Config,
    due: bool,
}

impl<C: Critic> Maddpg<C> {
    /// Fresh networks drawn from `rng`, in openai/maddpg's order: actor, critic, (MATD3:
    /// critic 2,) target actor, target critic (, target critic 2). `centralised`: the critic
    /// reads every agent's observation and action (DDPG: the agent's own); `td3`: MATD3.
    pub fn new(a: &NewAgent<'_>, centralised: bool, td3: bool, rng: &mut Pcg64) -> Self {
        let (h, td, d, l) = (a.cfg.hidden, a.train_device, a.device, a.layout);
        let group = Group::new(a.members);
        let lead = a.lead();
        let actor_dims = [
            l.obs_dims[lead] + group.index_width(),
            h,
            h,
            l.act_dims[lead],
        ];
        let spec = CriticSpec::of(a, &group, centralised);
        let actor = Actor::new(&actor_dims, rng, td);
        let critic = C::new(&spec, rng, td);
        let critic2 = td3.then(|| C::new(&spec, rng, td));
        let target_actor = Mlp::new(&actor_dims, rng, d);
        let target_critic = C::new(&spec, rng, d);
        let td3 = critic2.map(|critic| Td3 {
            critic,
            target_critic: C::new(&spec, rng, d),
            optim: adam(a.cfg),
            settings: a.cfg.matd3.clone(),
            due: false,
        });
        Self {
            head: l.act_heads[lead].clone(),
            act_dim: l.act_dims[lead],
            group,
            actor,
            critic,
            target_actor,
            target_critic,
            actor_optim: adam(a.cfg),
            critic_optim: adam(a.cfg),
            lr: a.lr,
            temperature: a.cfg.temperature,
            action_noise: a.cfg.action_noise,
            td3,
        }
    }
}

/// A target actor offers agent j's target action `softmax(μ'(o'_j ⊕ e_j) + g)` per segment
/// (`tanh μ'(o'_j)` for a bounded head).
struct TargetAction {
    net: Mlp,
    index: Option<(usize, usize)>,
    head: ActionHead,
    temperature: f64,
}

impl Offer for TargetAction {
    fn next_action(&self, obs: Tensor<2>, noise: Tensor<2>) -> Tensor<2> {
        let logits = self.net.forward(with_index(obs, self.index));
        head_action(logits, noise, self.temperature, &self.head)
    }
}

impl<C: Critic> AgentLearner for Maddpg<C> {
    fn loss_names(&self) -> &'static [&'static str] {
        match self.td3 {
            None => &[CRITIC.column, ACTOR.column],
            Some(_) => &[CRITIC.column, CRITIC2.column, ACTOR.column],
        }
    }

    /// Gumbel noise for the members' fresh actions (m actions per sample); MATD3: ε for the
    /// smoothing of every member's own target action.
    fn noises(&self) -> Noises {
        let cols = self.act_dim * self.group.m();
        Noises {
            extra: if self.td3.is_some() { cols } else { 0 },
            ..Noises::gumbel(cols)
        }
    }

    fn act(&self, agent: usize, obs: Tensor<2>, how: &mut Acting<'_>) -> Tensor<2> {
        let logits = self.actor.acting_logits(obs, self.group.index(agent));
        deterministic_act(logits, &self.head, self.temperature, self.action_noise, how)
    }

    fn offer(&self, agent: usize) -> Box<dyn Offer> {
        Box::new(TargetAction {
            net: self.target_actor.clone(),
            index: self.group.index(agent),
            head: self.head.clone(),
            temperature: self.temperature,
        })
    }

    fn update(&mut self, u: Update<'_>) -> Result<UpdateStats, NonFinite> {
        let (l, cfg, g) = (u.layout, u.cfg, &self.group);
        let (m, head) = (g.m(), &self.head);
        let ad = l.act_dims[u.agent];
        let obs = |j: usize| (l.obs_offsets[j], l.obs_dims[j]);

        // --- 1. target y_k = r_k + γ(1 − d_k)·Q'_k(o', a'); the members' target actions once,
        // as one batch through the target actor
        let logits = g.forward(&self.target_actor, g.rows(&u.inputs.next, obs));
        let noise = g.rows(&u.inputs.noise, |j| (l.act_offsets[j], l.act_dims[j]));
        let next = head_action(logits.clone(), noise.clone(), cfg.temperature, head);
        let plain = g.next_actions(&u, &next, &self.critic.reads());
        let action = |j: usize| plain[j].clone().expect("a target agent's action");
        let q_next = match &self.td3 {
            None => {
                u.mark("target actions");
                self.target_critic
                    .target(&u.inputs.next, &|_, j| action(j), true)
            }
            Some(t) => {
                // MATD3: member k's row has its own target action smoothed with ε_k (the extra
                // noise's k-th action columns), the other members' as they are; a critic with
                // one value for the group reads one row, every member's smoothed
                let s = &t.settings;
                let eps = u
                    .inputs
                    .extra
                    .as_ref()
                    .expect("MATD3 draws its smoothing noise");
                let smooth = g
                    .split(eps, ad)
                    .mul_scalar(s.target_noise)
                    .clamp(-s.noise_clip, s.noise_clip);
                let smoothed = smoothed_action(logits, noise, Some(smooth), head, cfg.temperature);
                let joint = self.critic.joint();
                let own = |k: usize, j: usize| match g.member(j) {
                    Some(kj) if joint || kj == k => g.block(&smoothed, kj),
                    _ => action(j),
                };
                u.mark("target actions");
                let q2 = t.target_critic.target(&u.inputs.next, &own, joint);
                self.target_critic
                    .target(&u.inputs.next, &own, joint)
                    .min_pair(q2)
            }
        };
        let y = g.target_y(&u, q_next);
        u.mark("target Q");

        // --- 2. the critic (MATD3: both critics) regress to y on all m·b rows
        let lr = self.lr * u.lr_scale;
        let (c1, td_abs) = critic_step(
            &mut self.critic,
            &mut self.critic_optim,
            lr,
            &u,
            y.clone(),
            &CRITIC,
        );
        let mut roles = vec![(&CRITIC, c1)];
        if let Some(t) = &mut self.td3 {
            let (c2, _) = critic_step(&mut t.critic, &mut t.optim, lr, &u, y, &CRITIC2);
            roles.push((&CRITIC2, c2));
            // MATD3's delay: the actor (and the targets) every policy_delay-th update
            t.due = t.settings.due(u.step);
            if !t.due {
                return read_back(&u, roles, td_abs);
            }
        }

        // --- 3. actor step: every member's fresh action in its own slot (a joint critic: all of
        // them in one row), through the updated critic (its parameters take no gradient)
        let x = &u.inputs.x;
        let gumbel = g.split(&Tensor::from_inner(u.inputs.g.clone()), ad);
        let logits = g.forward(&self.actor.net, g.rows(x, obs));
        let a_hat = head_action(logits.clone(), gumbel, cfg.temperature, head);
        let fresh = (0..m).map(|k| g.block(&a_hat, k)).collect();
        let frozen = self.critic.clone().no_grad();
        let q = if frozen.joint() {
            frozen.fresh_all(x, fresh)
        } else {
            frozen.fresh(x, fresh)
        };
        let p_reg = logits.square().mean().mul_scalar(cfg.p_reg);
        let loss = q.mean().neg().add(p_reg);
        let actor = adam_step(
            &mut self.actor.net,
            &mut self.actor_optim,
            lr,
            loss,
            &u,
            &ACTOR,
        );
        self.actor.refresh();
        roles.push((&ACTOR, actor));
        read_back(&u, roles, td_abs)
    }

    /// Step 4: μ' ← (1−τ)μ' + τμ, then the critic(s) likewise (MATD3: only after the updates
    /// that stepped the actor).
    fn soft_update(&mut self, tau: f64) {
        if let Some(t) = &mut self.td3 {
            if !std::mem::take(&mut t.due) {
                return;
            }
            t.target_critic = t.target_critic.clone().polyak_from(&t.critic, tau);
        }
        self.target_actor = self.target_actor.clone().polyak_from(&self.actor.net, tau);
        self.target_critic = self.target_critic.clone().polyak_from(&self.critic, tau);
    }

    crate::records!(
        "actor" => actor,
        "critic" => critic,
        "target_actor" => target_actor,
        "target_critic" => target_critic,
        "actor_optim" => actor_optim,
        "critic_optim" => critic_optim;
        if let Some(t) = td3 {
            "critic2" => critic,
            "target_critic2" => target_critic,
            "critic2_optim" => optim,
        }
    );

    /// MADDPG's (MATD3's are not modelled), on the group's m·b rows: the other target agents'
    /// offers on b rows, the members' target actions, the critic's ([`Critic::products`]), the
    /// actor's forward and gradients (with the index's product when shared: its W_e takes a
    /// gradient).
    fn products(&self, b: usize, l: &Layout) -> Option<Vec<Product>> {
        if self.td3.is_some() {
            return None;
        }
        let g = &self.group;
        let (mb, e) = (g.m() * b, g.index_width());
        let widths = self.actor.net.widths();
        let actor = [widths[0] - e, widths[1], widths[2], widths[3]];
        let h = actor[1];
        let mut p = Vec::new();
        for j in self.critic.reads() {
            if g.member(j).is_none() {
                p.extend(forward_products(b, &[l.obs_dims[j], h, h, l.act_dims[j]]));
            }
        }
        p.extend(forward_products(mb, &actor));
        p.extend(self.critic.products(b));
        p.extend(forward_products(mb, &actor));
        p.extend(backward_products(mb, &actor, true, 1));
        if e > 0 {
            p.extend([(mb, e, h), (e, mb, h)]);
        }
        Some(p)
    }
}
