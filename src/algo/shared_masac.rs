//! MASAC with parameter sharing (`share_params = "actor"` or `"all"`): the m agents
//! j_0 … j_{m−1} of one homogeneous group share one policy π(·|o ⊕ e_k) (and with `"all"` one
//! pair of twin critics Q₁, Q₂(o, a ⊕ e_k)), and one temperature α; the group trains in **one**
//! update on **one** minibatch, all its agents' rows at once (m·b rows per network), as
//! [`crate::algo::shared`] does for MADDPG. With `"actor"` each agent keeps its own twin
//! critics (one optimiser per critic slot over the m of them, each its own loss's gradient).
//!
//! MASAC's steps ([`crate::algo::masac`]) for member k, with its own reward and flag:
//!
//! ```text
//! categorical heads (discrete SAC): a'_j = the one-hot of argmax(ℓ(o'_j ⊕ e_j) + g_j) for
//! every other agent (the group's from the shared current policy, computed once), then
//! 1. V'_k = Σ_c π(c|o'_{j_k} ⊕ e_k)·(min(Q'₁, Q'₂)(o', a'_{−j_k}, e_c ⊕ e_k) − α·log π(c|·))
//!    y_k = r_{j_k} + γ(1 − d_{j_k})·V'_k
//! 2. L_Qi = mean over k and samples of w·(Q_i(o, a ⊕ e_k) − y_k)², i = 1, 2  → an Adam step each
//! 3. L_π = mean over k, samples of Σ_c π(c|o_{j_k} ⊕ e_k)·(α log π(c|·) − min Q(o, a_{…e_c…} ⊕ e_k))
//! 4. L_α = −mean over k, samples of α·(Σ_c π log π + H̄)            → an Adam step on log α
//! bounded heads (tanh-Gaussian): a'_{j_k} = tanh(μ + σε) of the shared policy for every
//! member (one critic input for all k), V'_k = min Q'(o', a' ⊕ e_k) − α·log π(a'_{j_k}|·);
//! 3. â_k = tanh(μ + σε) in member k's slot, L_π = mean(α·log π(â_k|·) − min Q(o, a_{…â_k…} ⊕ e_k));
//! 5. targets: Q'_i ← (1 − τ)Q'_i + τQ_i.
//! ```
//!
//! So an update of the group is one Adam step of each network on the m agents' rows, and EA's
//! E extra updates are E more such group updates on shuffled minibatches, exactly as for
//! MADDPG. One α for the group: its agents share one policy, so one entropy to steer. PER's
//! priorities are critic 1's largest |δ| among a sample's m rows.

use burn::module::Module;
use burn::optim::ModuleOptimizer;
use burn::tensor::Tensor;
use burn::tensor::activation::{log_softmax, softmax};

use crate::algo::critic::{CriticInput, Piece, assemble};
use crate::algo::learner::{
    AgentLearner, NewAgent, NonFinite, Offer, Profile, Scalar, Update, UpdateStats, adam, mark,
};
use crate::algo::masac::{ALPHA, Policy, alpha_step, one_hot, tanh_gaussian, target_entropy};
use crate::algo::settings::{AlgoConfig, ShareParams};
use crate::algo::shared::{Critics, Group, critic_step, member_index};
use crate::algo::steps::{ACTOR, CRITIC, CRITIC2, read_back};
use crate::env::ActionHead;
use crate::nets::{Mlp, Noise, one_hot_of_max};
use crate::rng::Pcg64;

/// A group's shared MASAC learner.
pub struct SharedMasac {
    /// The group's agents, in agent order (`e_k` is member k's index).
    pub members: Vec<usize>,
    /// The shared policy π(·|o ⊕ e) on the autodiff device: logits or `[μ | log σ]`.
    pub actor: Mlp,
    pub critics: Critics,
    pub critics2: Critics,
    pub target_critics: Critics,
    pub target_critics2: Critics,
    /// The group's log α, on the autodiff device.
    pub log_alpha: Scalar,
    /// A plain-device copy of the policy for acting and offering.
    pub acting: Mlp,
    pub actor_optim: ModuleOptimizer,
    pub critic_optim: ModuleOptimizer,
    pub critic2_optim: ModuleOptimizer,
    pub alpha_optim: ModuleOptimizer,
    pub lr: f64,
    pub alpha_lr: f64,
    pub head: ActionHead,
    pub act_dim: usize,
    pub target_entropy: f64,
    /// Per member: its critic input with its own action fresh (the actor step's).
    actor_pieces: Vec<Vec<Piece>>,
}

impl SharedMasac {
    /// Fresh networks drawn from `rng`, as MASAC draws an agent's: the policy, critic(s) 1,
    /// critic(s) 2; the target critics start as copies.
    pub fn new(a: &NewAgent<'_>, rng: &mut Pcg64) -> Self {
        let (h, td, d) = (a.cfg.hidden, a.train_device, a.device);
        let m = a.members.len();
        let head = a.layout.act_heads[a.agent].clone();
        let ad = a.act_dim;
        let out = if head == ActionHead::Tanh { 2 * ad } else { ad };
        let actor = Mlp::new(&[a.obs_dim + m, h, h, out], rng, td);
        let (n, width) = match a.share {
            ShareParams::All => (1, a.critic_width + m),
            _ => (m, a.critic_width),
        };
        let shape = [width, h, h, 1];
        let critics = Critics::new(n, &shape, rng, td);
        let critics2 = Critics::new(n, &shape, rng, td);
        // a target starts equal to its critic (τ = 1), keeping parameter ids of its own
        let copy = |c: &Critics| {
            Critics::new(n, &shape, &mut Pcg64::from_seed_u64(0), d).polyak_from(c, 1.0)
        };
        let s = &a.cfg.masac;
        Self {
            members: a.members.to_vec(),
            acting: actor.valid(),
            target_critics: copy(&critics),
            target_critics2: copy(&critics2),
            actor,
            critics,
            critics2,
            log_alpha: Scalar::new(s.alpha_init.ln(), td),
            actor_optim: adam(a.cfg),
            critic_optim: adam(a.cfg),
            critic2_optim: adam(a.cfg),
            alpha_optim: adam(a.cfg),
            lr: a.lr,
            alpha_lr: s.alpha_lr.unwrap_or(a.lr),
            target_entropy: target_entropy(&head, ad, a.cfg),
            head,
            act_dim: ad,
            actor_pieces: a
                .members
                .iter()
                .map(|&j| CriticInput::of(true, a.layout, j).actor)
                .collect(),
        }
    }

    fn tanh(&self) -> bool {
        self.head == ActionHead::Tanh
    }

    /// Agent `agent`'s index in the group, as (position, group size).
    fn index(&self, agent: usize) -> (usize, usize) {
        member_index(&self.members, agent)
    }

    /// The acting copy as agent `agent`'s sampling policy.
    fn policy(&self, agent: usize) -> Policy {
        Policy {
            net: self.acting.clone(),
            tanh: self.tanh(),
            index: Some(self.index(agent)),
        }
    }
}

impl AgentLearner for SharedMasac {
    fn loss_names(&self) -> &'static [&'static str] {
        &[CRITIC.column, CRITIC2.column, ACTOR.column, ALPHA.column]
    }

    fn next_noise(&self, agent: usize) -> Noise {
        self.policy(agent).noise()
    }

    fn actor_noise(&self) -> Noise {
        self.policy(self.members[0]).noise()
    }

    /// Every member's fresh action in the actor step: m actions' noise per sample.
    fn actor_cols(&self, act_dim: usize) -> usize {
        act_dim * self.members.len()
    }

    /// A sample of the shared policy with the agent's index (greedy: the most likely choice,
    /// or `tanh μ`), as an unshared MASAC agent acts.
    fn act(
        &self,
        agent: usize,
        obs: Tensor<2>,
        _head: &ActionHead,
        greedy: bool,
        rng: &mut Pcg64,
        _cfg: &AlgoConfig,
    ) -> Tensor<2> {
        self.policy(agent).act(obs, self.act_dim, greedy, rng)
    }

    /// A sample of its current policy with the agent's index.
    fn offer(&self, agent: usize) -> Box<dyn Offer> {
        Box::new(self.policy(agent))
    }

    fn update(
        &mut self,
        u: Update<'_>,
        prof: &mut Option<Profile>,
    ) -> Result<UpdateStats, NonFinite> {
        let (dev, b, l, cfg) = (u.device, u.batch, u.layout, u.cfg);
        let (m, ad) = (self.members.len(), self.act_dim);
        let grp = Group {
            members: &self.members,
            b,
        };
        let obs = |j: usize| (l.obs_offsets[j], l.obs_dims[j]);
        let alpha = self.log_alpha.get().inner().exp(); // [1], plain device
        let alpha_rows = |w: usize| alpha.clone().unsqueeze_dim::<2>(0).expand([m * b, w]);
        // min(Q₁, Q₂) of member k's critic inputs `ins[k]`, stacked [m·b, 1]
        let min_q = |q1: &Critics, q2: &Critics, ins: Vec<Tensor<2>>| {
            q1.forward(ins.clone()).min_pair(q2.forward(ins))
        };

        // --- 1. target y_k = r_k + γ(1 − d_k)·V'_k, the group's next actions once from the
        // shared current policy
        let out = self
            .acting
            .forward_stacked(grp.rows(&u.inputs.next, obs), m);
        let noise = grp.rows(&u.inputs.noise, |j| (l.act_offsets[j], l.act_dims[j]));
        let v_next = if self.tanh() {
            let (a_next, logp) = tanh_gaussian(out, noise);
            let next = grp.next_actions(&u, &a_next);
            let q_in = assemble(&u.input.target, &u.inputs.next, |j| {
                next[j].clone().expect("a target agent's action")
            });
            let q = self
                .target_critics
                .forward_same(q_in.clone(), m)
                .min_pair(self.target_critics2.forward_same(q_in, m));
            q.sub(logp.mul(alpha_rows(1)))
        } else {
            let (p, logp) = (softmax(out.clone(), 1), log_softmax(out.clone(), 1));
            let next = grp.next_actions(&u, &one_hot_of_max(out.add(noise)));
            // column c: min Q' with member k's own next action e_c in critic k's input
            let q = Tensor::cat(
                (0..ad)
                    .map(|c| {
                        let e = one_hot(b, ad, c, dev);
                        let ins = (0..m).map(|k| {
                            assemble(&u.input.target, &u.inputs.next, |j| match grp.member(j) {
                                Some(kj) if kj == k => e.clone(),
                                _ => next[j].clone().expect("a target agent's action"),
                            })
                        });
                        min_q(&self.target_critics, &self.target_critics2, ins.collect())
                    })
                    .collect(),
                1,
            );
            p.mul(q.sub(logp.mul(alpha_rows(ad)))).sum_dim(1)
        };
        mark(prof, Some("target actions"), dev);
        let (rew, not_done) = (
            grp.split(&u.inputs.rew, 1),
            grp.split(&u.inputs.not_done, 1),
        );
        let y = rew.add(not_done.mul(v_next).mul_scalar(cfg.gamma));
        mark(prof, Some("target Q"), dev);

        // --- 2. both critic sets regress to the same y on all m·b rows
        let phases = ["critic forward", "critic backward", "critic step"];
        let (c1, td_abs) = critic_step(
            &mut self.critics,
            &mut self.critic_optim,
            &u,
            y.clone(),
            m,
            self.lr,
            prof,
            phases,
        );
        let phases = ["critic 2 forward", "critic 2 backward", "critic 2 step"];
        let (c2, _) = critic_step(
            &mut self.critics2,
            &mut self.critic2_optim,
            &u,
            y,
            m,
            self.lr,
            prof,
            phases,
        );

        // --- 3. policy step through the updated critics (their parameters take no gradient)
        let x = &u.inputs.x;
        let out = self.actor.forward_stacked(grp.rows(x, obs), m);
        let (f1, f2) = (
            self.critics.clone().no_grad(),
            self.critics2.clone().no_grad(),
        );
        let alpha_ad = Tensor::from_inner(alpha_rows(1));
        let pieces = &self.actor_pieces;
        let (loss, entropy_term) = if self.tanh() {
            let g = grp.split(&Tensor::from_inner(u.inputs.g.clone()), ad);
            let (a_hat, logp) = tanh_gaussian(out, g);
            let fresh: Vec<Tensor<2>> = (0..m).map(|k| grp.block(&a_hat, k)).collect();
            let q1 = f1.forward_fresh(x, fresh.clone(), &grp, l, pieces);
            let q2 = f2.forward_fresh(x, fresh, &grp, l, pieces);
            let loss = logp.clone().mul(alpha_ad).sub(q1.min_pair(q2)).mean();
            (loss, logp.inner())
        } else {
            let (p, logp) = (softmax(out.clone(), 1), log_softmax(out, 1));
            // column c: min Q with every member's own action e_c in its critic's input
            let q = Tensor::cat(
                (0..ad)
                    .map(|c| {
                        let e = Tensor::from_inner(one_hot(b, ad, c, dev));
                        let q1 = f1.forward_fresh(x, vec![e.clone(); m], &grp, l, pieces);
                        let q2 = f2.forward_fresh(x, vec![e; m], &grp, l, pieces);
                        q1.min_pair(q2).inner()
                    })
                    .collect(),
                1,
            );
            let inner = logp
                .clone()
                .mul(alpha_ad.expand([m * b, ad]))
                .sub(Tensor::from_inner(q));
            let loss = p.clone().mul(inner).sum_dim(1).mean();
            (loss, p.inner().mul(logp.inner()).sum_dim(1))
        };
        let actor = crate::algo::steps::adam_step(
            &mut self.actor,
            &mut self.actor_optim,
            self.lr,
            loss,
            prof,
            dev,
            ["actor forward", "actor backward", "actor step"],
        );
        self.acting = self.actor.valid();

        // --- 4. the group's temperature step over all m·b rows
        let alpha_role = alpha_step(
            &mut self.log_alpha,
            &mut self.alpha_optim,
            self.alpha_lr,
            entropy_term,
            self.target_entropy,
            prof,
            dev,
        );

        read_back(
            &u,
            vec![
                (&CRITIC, c1),
                (&CRITIC2, c2),
                (&ACTOR, actor),
                (&ALPHA, alpha_role),
            ],
            td_abs,
            prof,
        )
    }

    /// Step 5: Q'_i ← (1 − τ)Q'_i + τQ_i, for both critic sets.
    fn soft_update(&mut self, tau: f64) {
        self.target_critics = self.target_critics.clone().polyak_from(&self.critics, tau);
        self.target_critics2 = self
            .target_critics2
            .clone()
            .polyak_from(&self.critics2, tau);
    }

    crate::records!(
        "actor" => actor,
        "critic" => critics,
        "critic2" => critics2,
        "target_critic" => target_critics,
        "target_critic2" => target_critics2,
        "log_alpha" => log_alpha,
        "actor_optim" => actor_optim,
        "critic_optim" => critic_optim,
        "critic2_optim" => critic2_optim,
        "alpha_optim" => alpha_optim,
    );

    fn loaded(&mut self) {
        self.acting = self.actor.valid();
    }

    fn lr(&self) -> f64 {
        self.lr
    }

    crate::learner_as_any!();
}
