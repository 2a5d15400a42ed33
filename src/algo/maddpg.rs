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
//! sampling, the shuffle trick, PER) does not change the math. Its steps (the critic's loss,
//! an Adam step, the actor's loss, the read-back) are written once in
//! [`crate::algo::steps`], where MATD3 and MASAC call them too.

use burn::module::Module;
use burn::optim::ModuleOptimizer;
use burn::tensor::Tensor;

use crate::algo::critic::assemble;
use crate::algo::learner::{
    AgentLearner, NewAgent, NonFinite, Offer, Product, ProductsOf, Profile, Update, UpdateStats,
    adam, backward_products, critic_products, forward_products, mark,
};
use crate::algo::settings::AlgoConfig;
use crate::algo::steps::{
    ACTOR, CRITIC, actor_loss, adam_step, critic_loss, deterministic_act, read_back, target_y,
};
use crate::env::ActionHead;
use crate::nets::Mlp;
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

impl AgentLearner for MaddpgAgent {
    fn loss_names(&self) -> &'static [&'static str] {
        &[CRITIC.column, ACTOR.column]
    }

    fn act(
        &self,
        _agent: usize,
        obs: Tensor<2>,
        head: &ActionHead,
        greedy: bool,
        rng: &mut Pcg64,
        cfg: &AlgoConfig,
    ) -> Tensor<2> {
        deterministic_act(&self.acting, obs, head, greedy, rng, cfg)
    }

    /// Its target actor's action (the snapshot shares the parameters).
    fn offer(&self, _agent: usize) -> Box<dyn Offer> {
        Box::new(self.target_actor.clone())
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

    crate::records!(
        "actor" => actor,
        "critic" => critic,
        "target_actor" => target_actor,
        "target_critic" => target_critic,
        "actor_optim" => actor_optim,
        "critic_optim" => critic_optim,
    );

    fn loaded(&mut self) {
        self.acting = self.actor.valid();
    }

    fn lr(&self) -> f64 {
        self.lr
    }

    /// Per update, on b rows: the target actors its critic reads and its target critic
    /// (forward), its critic (forward, then weight and hidden-input gradients), its actor
    /// through the frozen critic (forward, the critic's input gradients all the way to the
    /// action, the actor's weight and hidden-input gradients).
    fn products(&self, of: &ProductsOf<'_>) -> Option<Vec<Product>> {
        let (b, l) = (of.batch, of.layout);
        let (actor, critic) = (self.actor.widths(), self.critic.widths());
        let h = actor[1];
        let mut p = Vec::new();
        for j in of.input.target_agents() {
            p.extend(forward_products(b, &[l.obs_dims[j], h, h, l.act_dims[j]]));
        }
        p.extend(critic_products(b, &critic));
        p.extend(forward_products(b, &actor));
        p.extend(backward_products(b, &actor, true, 1));
        Some(p)
    }

    crate::learner_as_any!();
}
