//! MATD3 (Ackermann et al. 2019, "Reducing Overestimation Bias in Multi-Agent Domains Using
//! Double Centralized Critics"): TD3's three changes to MADDPG, per agent i.
//!
//! ```text
//! 1. target:  a'_j = softmax(μ'_j(o'_j) + g_j) for the other agents (as MADDPG),
//!             a'_i = softmax(μ'_i(o'_i) + clip(σ·ε, −c, c) + g_i),  ε ~ N(0, 1)   (smoothing)
//!             y = r_i + γ·(1 − d_i)·min(Q'_i1, Q'_i2)(o', a')                    (twin critics)
//! 2. critics: L_Qk = mean w·(Q_ik(o, a) − y)², k = 1, 2        → an Adam step on each
//! 3. actor, every `policy_delay`-th update of the agent only:
//!             L_π = −mean Q_i1(o, a_0..â_i..a_{N−1}) + p_reg·mean(μ_i(o_i)²) → Adam step on μ_i
//! 4. targets, after those same updates only: μ'_i, Q'_i1, Q'_i2 ← (1−τ)·target + τ·online.
//! ```
//!
//! Smoothing for a Gumbel-softmax actor: TD3 adds clipped Gaussian noise to the continuous
//! target action so that the target value is an average over a small neighbourhood of it and
//! the critic cannot exploit a sharp peak. Our actions are points on a simplex (soft
//! categoricals), where additive noise would leave the simplex; the same neighbourhood is
//! reached through the logits: the noise is added to μ'_i's logits before the softmax, so
//! the smoothed action stays a valid soft action, and the clip keeps it near the policy's
//! own. The Gumbel noise of MADDPG's target stays (it is part of what the policy is).
//!
//! Everything else is MADDPG's (the steps are shared, in [`crate::algo::steps`]); EA needs
//! nothing here: it shuffles the minibatch before the update sees it.

use crate::algo::critic::assemble;
use crate::algo::learner::{
    AgentLearner, NewAgent, NonFinite, Offer, Profile, Update, UpdateStats, adam, mark,
};
use crate::algo::settings::AlgoConfig;
use crate::algo::settings::Matd3Config;
use crate::algo::steps::{
    ACTOR, CRITIC, CRITIC2, actor_loss, adam_step, deterministic_act, read_back, target_y,
    twin_critic_steps,
};
use crate::env::ActionHead;
use crate::nets::{Mlp, normal_noise};
use crate::rng::Pcg64;
use burn::module::Module;
use burn::optim::ModuleOptimizer;
use burn::tensor::Tensor;

/// One MATD3 agent's networks and optimisers.
pub struct Matd3Agent {
    pub actor: Mlp,
    /// Q_i1: the actor's critic.
    pub critic: Mlp,
    /// Q_i2.
    pub critic2: Mlp,
    pub target_actor: Mlp,
    pub target_critic: Mlp,
    pub target_critic2: Mlp,
    /// A plain-device copy of the actor for acting, refreshed after each actor step.
    pub acting: Mlp,
    pub actor_optim: ModuleOptimizer,
    pub critic_optim: ModuleOptimizer,
    pub critic2_optim: ModuleOptimizer,
    pub lr: f64,
    pub settings: Matd3Config,
    /// The last update stepped the actor, so the soft target update is due.
    due: bool,
}

impl Matd3Agent {
    /// Fresh networks drawn from `rng`: actor, critic 1, critic 2, then their targets.
    pub fn new(a: &NewAgent<'_>, rng: &mut Pcg64) -> Self {
        let (h, td, d) = (a.cfg.hidden, a.train_device, a.device);
        let (actor, critic) = ([a.obs_dim, h, h, a.act_dim], [a.critic_width, h, h, 1]);
        let online = Mlp::new(&actor, rng, td);
        let critic1 = Mlp::new(&critic, rng, td);
        let critic2 = Mlp::new(&critic, rng, td);
        Self {
            acting: online.valid(),
            actor: online,
            critic: critic1,
            critic2,
            target_actor: Mlp::new(&actor, rng, d),
            target_critic: Mlp::new(&critic, rng, d),
            target_critic2: Mlp::new(&critic, rng, d),
            actor_optim: adam(a.cfg),
            critic_optim: adam(a.cfg),
            critic2_optim: adam(a.cfg),
            lr: a.lr,
            settings: a.cfg.matd3.clone(),
            due: false,
        }
    }
}

impl AgentLearner for Matd3Agent {
    fn loss_names(&self) -> &'static [&'static str] {
        &[CRITIC.column, CRITIC2.column, ACTOR.column]
    }

    /// ε for the smoothing of its own target action: one per action column.
    fn extra_noise(&self, act_dim: usize) -> usize {
        act_dim
    }

    fn draw_noise(&self, rng: &mut Pcg64, out: &mut [f32]) {
        normal_noise(rng, out);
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
        let (dev, s) = (u.device, &self.settings);
        // --- 1. target y = r + γ(1 − d)·min(Q'_1, Q'_2)(o', a'), a'_i smoothed
        let eps = u
            .inputs
            .extra
            .clone()
            .expect("MATD3 draws its smoothing noise");
        let smooth = eps
            .mul_scalar(s.target_noise)
            .clamp(-s.noise_clip, s.noise_clip);
        let q_next_in = assemble(&u.input.target, &u.inputs.next, |j| {
            let own = (j == u.agent).then(|| smooth.clone());
            u.target_action(j, &self.target_actor, own)
        });
        mark(prof, Some("target actions"), dev);
        let q1 = self.target_critic.forward(q_next_in.clone());
        let q2 = self.target_critic2.forward(q_next_in);
        let y = target_y(&u, q1.min_pair(q2));
        mark(prof, Some("target Q"), dev);

        // --- 2. both critics regress to the same y
        let ([c1, c2], td_abs) = twin_critic_steps(
            &u,
            [&mut self.critic, &mut self.critic2],
            [&mut self.critic_optim, &mut self.critic2_optim],
            self.lr,
            y,
            prof,
        );
        let mut roles = vec![(&CRITIC, c1), (&CRITIC2, c2)];

        // --- 3. the delayed actor step, through the updated critic 1
        self.due = s.due(u.step);
        if self.due {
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
            roles.push((&ACTOR, actor));
        }
        read_back(&u, roles, td_abs, prof)
    }

    /// Step 4, after the updates that stepped the actor only.
    fn soft_update(&mut self, tau: f64) {
        if !std::mem::take(&mut self.due) {
            return;
        }
        self.target_actor = self.target_actor.clone().polyak_from(&self.actor, tau);
        self.target_critic = self.target_critic.clone().polyak_from(&self.critic, tau);
        self.target_critic2 = self.target_critic2.clone().polyak_from(&self.critic2, tau);
    }

    crate::records!(
        "actor" => actor,
        "critic" => critic,
        "critic2" => critic2,
        "target_actor" => target_actor,
        "target_critic" => target_critic,
        "target_critic2" => target_critic2,
        "actor_optim" => actor_optim,
        "critic_optim" => critic_optim,
        "critic2_optim" => critic2_optim,
    );

    fn loaded(&mut self) {
        self.acting = self.actor.valid();
    }

    fn lr(&self) -> f64 {
        self.lr
    }

    crate::learner_as_any!();
}
