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
//! DDPG is the same with a local critic Q_i(o_i, a_i): which columns a critic reads is data
//! ([`CriticInput`](crate::algo::critic::CriticInput)), fixed per agent at start-up from its
//! learner (its team's `kind`). The update only sees a minibatch: whoever gathers it (plain
//! sampling, the shuffle trick, PER) does not change the math. The steps written here (the
//! critic's loss, an Adam step, the actor's loss, the read-back) are MATD3's too.

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};

use crate::algo::critic::assemble;
use crate::algo::learner::{
    AgentLearner, NewAgent, NonFinite, Profile, Update, UpdateStats, adam, finite, mark,
};
use crate::algo::settings::AlgoConfig;
use crate::algo::steps::deterministic_act;
use crate::env::ActionHead;
use crate::nets::{Mlp, head_action};
use crate::rng::Pcg64;

/// One MADDPG agent's networks and optimisers.
pub struct MaddpgAgent {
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

impl MaddpgAgent {
    /// Fresh networks drawn from `rng`: actor, critic, target actor, target critic.
    pub fn new(a: &NewAgent<'_>, rng: &mut Pcg64) -> Self {
        let (h, td, d) = (a.cfg.hidden, a.train_device, a.device);
        let actor = Mlp::new(&[a.obs_dim, h, h, a.act_dim], rng, td);
        let critic = Mlp::new(&[a.critic_width, h, h, 1], rng, td);
        let target_actor = Mlp::new(&[a.obs_dim, h, h, a.act_dim], rng, d);
        let target_critic = Mlp::new(&[a.critic_width, h, h, 1], rng, d);
        Self {
            acting: actor.valid(),
            actor,
            critic,
            target_actor,
            target_critic,
            actor_optim: adam(a.cfg),
            critic_optim: adam(a.cfg),
            lr: a.lr,
        }
    }
}

/// The names of one network's checks in the read-back and of its loss column.
pub(crate) struct Role {
    pub column: &'static str,
    pub loss: &'static str,
    pub grad: &'static str,
    pub params: &'static str,
}

pub(crate) const CRITIC: Role = Role {
    column: "critic_loss",
    loss: "critic loss",
    grad: "critic gradient norm",
    params: "critic parameters",
};
pub(crate) const ACTOR: Role = Role {
    column: "actor_loss",
    loss: "actor loss",
    grad: "actor gradient norm",
    params: "actor parameters",
};

/// Step 1's target `y = r + γ(1 − d)·q_next`, on the plain device.
pub(crate) fn target_y(u: &Update<'_>, q_next: Tensor<2>) -> Tensor<2> {
    let i = &u.inputs;
    i.rew
        .clone()
        .add(i.not_done.clone().mul(q_next).mul_scalar(u.cfg.gamma))
}

/// Step 2's loss `L_Q = mean w·(Q(o, a) − y)²` (w = 1 without PER) of `critic` on the replay
/// columns, and |δ| per sample when the update wants them.
pub(crate) fn critic_loss(
    u: &Update<'_>,
    critic: &Mlp,
    y: Tensor<2>,
) -> (Tensor<1>, Option<Tensor<1>>) {
    let x = assemble(&u.input.replay, &u.inputs.x, |_| {
        unreachable!("replay pieces only")
    });
    let td = critic.forward(x).sub(Tensor::from_inner(y));
    let td_abs = u
        .want_td
        .then(|| td.clone().inner().abs().reshape([u.batch]));
    let sq = td.square();
    let loss = match &u.inputs.w {
        Some(w) => sq.mul(Tensor::from_inner(w.clone())).mean(),
        None => sq.mean(),
    };
    (loss, td_abs)
}

/// Step 3's loss: `â_i = softmax(μ_i(o_i) + g)` (`tanh μ_i(o_i)` for a bounded head) in agent i's action slot (replay actions
/// elsewhere) through `critic` with its parameters frozen,
/// `L_π = −mean Q(o, a_0..â_i..a_{N−1}) + p_reg·mean μ_i(o_i)²`.
pub(crate) fn actor_loss(u: &Update<'_>, actor: &Mlp, critic: &Mlp) -> Tensor<1> {
    let (l, i, b) = (u.layout, u.agent, u.batch);
    let (oo, od) = (l.obs_offsets[i], l.obs_dims[i]);
    let x = &u.inputs.x;
    let logits = actor.forward(x.clone().slice([0..b, oo..oo + od]));
    let g = Tensor::from_inner(u.inputs.g.clone());
    let a_hat = head_action(logits.clone(), g, u.cfg.temperature, &l.act_heads[i]);
    let q_in = assemble(&u.input.actor, x, |_| a_hat.clone());
    let q = critic.clone().no_grad().forward(q_in);
    let p_reg = logits.square().mean().mul_scalar(u.cfg.p_reg);
    q.mean().neg().add(p_reg)
}

/// An Adam step of `net` on `loss` (gradients of `net` only), the two halves charged to the
/// profile's `phases`. Returns `[loss, squared gradient norm, parameter sum]`, the checks the
/// read-back looks at.
#[allow(clippy::too_many_arguments)]
pub(crate) fn adam_step(
    net: &mut Mlp,
    optim: &mut ModuleOptimizer,
    lr: f64,
    loss: Tensor<1>,
    prof: &mut Option<Profile>,
    device: &Device,
    phases: [&'static str; 3],
) -> [Tensor<1>; 3] {
    let value = loss.clone().inner();
    mark(prof, Some(phases[0]), device);
    let grads = GradientsParams::from_grads(loss.backward(), &*net);
    let grad_sq = net.grad_sq_norm(&grads);
    mark(prof, Some(phases[1]), device);
    *net = optim.step(lr, net.clone(), grads);
    let sum = net.param_sum();
    mark(prof, Some(phases[2]), device);
    [value, grad_sq, sum]
}

/// The update's one read-back: every role's checks (in the order the values arose), then |δ|.
/// `Err` names the first non-finite value; otherwise the losses by column name.
pub(crate) fn read_back(
    u: &Update<'_>,
    roles: Vec<(&Role, [Tensor<1>; 3])>,
    td_abs: Option<Tensor<1>>,
    prof: &mut Option<Profile>,
) -> Result<UpdateStats, NonFinite> {
    let names: Vec<&Role> = roles.iter().map(|r| r.0).collect();
    let mut parts: Vec<Tensor<1>> = roles.into_iter().flat_map(|r| r.1).collect();
    parts.extend(td_abs);
    let back = Tensor::cat(parts, 0).into_data();
    let v = back.as_slice::<f32>().expect("f32 read-back");
    mark(prof, Some("read-back"), u.device);
    let i = u.agent;
    let mut losses = Vec::with_capacity(names.len());
    for (k, r) in names.iter().enumerate() {
        losses.push((r.column, finite(i, r.loss, v[3 * k])?));
        finite(i, r.grad, v[3 * k + 1].sqrt())?;
        finite(i, r.params, v[3 * k + 2])?;
    }
    Ok(UpdateStats {
        losses,
        td_abs: v[3 * names.len()..].to_vec(),
    })
}

impl AgentLearner for MaddpgAgent {
    fn loss_names(&self) -> &'static [&'static str] {
        &[CRITIC.column, ACTOR.column]
    }

    fn act(
        &self,
        obs: Tensor<2>,
        head: &ActionHead,
        greedy: bool,
        rng: &mut Pcg64,
        cfg: &AlgoConfig,
    ) -> Tensor<2> {
        deterministic_act(&self.acting, obs, head, greedy, rng, cfg)
    }

    fn target_actor(&self) -> &Mlp {
        &self.target_actor
    }

    fn update(
        &mut self,
        u: Update<'_>,
        prof: &mut Option<Profile>,
    ) -> Result<UpdateStats, NonFinite> {
        let dev = u.device;
        // --- 1. target y = r + γ(1 − d)·Q'_i(o', a'), all on the plain device
        let q_next_in = assemble(&u.input.target, &u.inputs.next, |j| {
            u.target_action(j, &self.target_actor, None)
        });
        mark(prof, Some("target actions"), dev);
        let y = target_y(&u, self.target_critic.forward(q_next_in));
        mark(prof, Some("target Q"), dev);

        // --- 2. critic step: L_Q = mean w·(Q_i(o, a) − y)²
        let (loss, td_abs) = critic_loss(&u, &self.critic, y);
        let critic = adam_step(
            &mut self.critic,
            &mut self.critic_optim,
            self.lr,
            loss,
            prof,
            dev,
            ["critic forward", "critic backward", "critic step"],
        );

        // --- 3. actor step through the updated critic (its parameters take no gradient)
        let loss = actor_loss(&u, &self.actor, &self.critic);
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

        read_back(&u, vec![(&CRITIC, critic), (&ACTOR, actor)], td_abs, prof)
    }

    /// Step 4: μ'_i ← (1−τ)μ'_i + τμ_i, then Q'_i likewise.
    fn soft_update(&mut self, tau: f64) {
        self.target_actor = self.target_actor.clone().polyak_from(&self.actor, tau);
        self.target_critic = self.target_critic.clone().polyak_from(&self.critic, tau);
    }

    fn nets(&self) -> Vec<(&'static str, &Mlp)> {
        vec![
            ("actor", &self.actor),
            ("critic", &self.critic),
            ("target_actor", &self.target_actor),
            ("target_critic", &self.target_critic),
        ]
    }

    fn nets_mut(&mut self) -> Vec<(&'static str, &mut Mlp)> {
        vec![
            ("actor", &mut self.actor),
            ("critic", &mut self.critic),
            ("target_actor", &mut self.target_actor),
            ("target_critic", &mut self.target_critic),
        ]
    }

    fn optims(&self) -> Vec<(&'static str, &ModuleOptimizer)> {
        vec![
            ("actor_optim", &self.actor_optim),
            ("critic_optim", &self.critic_optim),
        ]
    }

    fn optims_mut(&mut self) -> Vec<(&'static str, &mut ModuleOptimizer)> {
        vec![
            ("actor_optim", &mut self.actor_optim),
            ("critic_optim", &mut self.critic_optim),
        ]
    }

    fn loaded(&mut self) {
        self.acting = self.actor.valid();
    }

    fn lr(&self) -> f64 {
        self.lr
    }

    fn as_any(&self) -> &dyn std::any::Any {
        self
    }

    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}
