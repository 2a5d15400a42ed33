//! MASAC: soft actor-critic (Haarnoja et al. 2018) for a group of m ≥ 1 agents, with the
//! learned temperature of "Soft Actor-Critic Algorithms and Applications" (Haarnoja et al.
//! 2018b), twin centralised critics as MATD3's, and the other agents' next actions from their
//! *current* policies — one update, written once.
//!
//! The group is one agent (m = 1) or a homogeneous group sharing its networks
//! (`share_params`): one policy π(·|o ⊕ e_k), with `"all"` one pair of twin critics
//! Q₁, Q₂(o, a ⊕ e_k) (`"actor"`: member k's own pair), one temperature α; it trains in one
//! update on its members' rows at once, each with its own reward and flag, as
//! [`crate::algo::maddpg`] does. Below for m = 1 (agent i; for a group, each equation holds for
//! every member k, with e_k after its inputs, and the means run over the m·b rows): a policy
//! π_i(·|o_i), critics Q_i1, Q_i2 over every agent's observation and action, their targets
//! Q'_i1, Q'_i2 (initialised as copies, pulled in by polyak averaging), and log α_i. One update
//! on a minibatch (o, a, r_i, o', d_i), with α = exp log α_i as the update starts:
//!
//! ```text
//! bounded (tanh-Gaussian) heads, π_i = tanh N(μ_i(o_i), σ_i(o_i)), log σ clamped to [−20, 2]:
//! 1. target:  a'_j ~ π_j(o'_j) for every agent (j ≠ i: the action j offers),
//!             y = r_i + γ(1 − d_i)·(min(Q'_i1, Q'_i2)(o', a') − α·log π_i(a'_i|o'_i))
//! 2. critics: L_Qk = mean w·(Q_ik(o, a) − y)², k = 1, 2            → an Adam step on each
//! 3. actor:   â_i = tanh(μ_i + σ_i·ε) (reparameterised), replay actions elsewhere,
//!             L_π = mean(α·log π_i(â_i|o_i) − min(Q_i1, Q_i2)(o, a_0..â_i..a_{N−1}))
//! 4. α:       L_α = −mean(α·(log π_i(â_i|o_i) + H̄))  (log π held fixed) → an Adam step on log α
//! 5. targets: Q'_ik ← (1 − τ)Q'_ik + τQ_ik.
//!   log π(a|o) = Σ_c [log N(u_c; μ_c, σ_c) − log(1 − a_c² + 1e−6)],  u = μ + σε, a = tanh u.
//!
//! categorical heads (MPE's movement, a Discrete env): discrete SAC (Christodoulou 2019),
//! π_i = softmax(ℓ_i(o_i)), the agent executes the one-hot of a sample (the buffer stores it),
//! and its own action is integrated out exactly instead of sampled (e_k: the k-th one-hot):
//! 1. V'(o') = Σ_k π_i(k|o'_i)·(min(Q'_i1, Q'_i2)(o', a'_{−i}, e_k) − α·log π_i(k|o'_i)),
//!    y = r_i + γ(1 − d_i)·V'(o')
//! 3. L_π = mean Σ_k π_i(k|o_i)·(α·log π_i(k|o_i) − min(Q_i1, Q_i2)(o, a_{−i}, e_k))
//! 4. L_α = −mean(α·(Σ_k π_i(k|o_i) log π_i(k|o_i) + H̄))
//! ```
//!
//! Why discrete SAC and not a relaxed (Gumbel-softmax) policy: the relaxed sample's density on
//! the simplex is not the categorical's, so its entropy has no closed form and a sampled
//! estimate is noisy; the categorical's entropy and the expectation over its 5 actions are
//! exact and cheap (5 critic rows per sample). MPE executes a one-hot exactly as mpe2's
//! discrete mode does, so the critic sees what was executed.
//!
//! Target entropy H̄: −dim(A) for a bounded head (the applications paper's rule); for a
//! categorical head `masac.entropy_fraction`·ln|A| (default 0.5). Christodoulou's 0.98·ln|A|
//! asks the policy to stay within 2 % of uniform entropy: in spread an agent that must commit
//! to one landmark then moves nearly at random; half of the maximum leaves it room to commit
//! while α still keeps it from collapsing early.
//!
//! One α for a group: its agents share one policy, so one entropy to steer. PER's priorities
//! are critic 1's largest |δ| among a sample's m rows.

use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::activation::{log_softmax, softmax};
use burn::tensor::{Device, Tensor, TensorData};

use crate::algo::critic::{Critic, CriticSpec};
use crate::algo::group::{Actor, Group};
use crate::algo::learner::{
    Acting, AgentLearner, NewAgent, Noises, NonFinite, Offer, Update, UpdateStats,
};
use crate::algo::saved::{Scalar, adam};
use crate::algo::settings::AlgoConfig;
use crate::algo::steps::{
    ACTOR, CRITIC, CRITIC2, Role, adam_step, clip_global, critic_step, read_back,
};
use crate::env::ActionHead;
use crate::nets::{Mlp, Noise, gumbel_noise, normal_noise, one_hot_of_max, upload, with_index};
use crate::rng::Pcg64;

/// The temperature's role: its column holds α after the step (the number worth watching).
pub(crate) const ALPHA: Role = Role {
    column: "alpha",
    loss: "alpha",
    grad: "alpha gradient norm",
    params: "log alpha",
    phases: ["alpha step"; 3],
};

/// Bounds of a Gaussian policy's log σ (Haarnoja et al.'s implementation).
const LOG_STD: (f64, f64) = (-20.0, 2.0);
/// Keeps `log(1 − tanh²)` finite at the bounds (the SAC paper's ε).
const TANH_EPS: f64 = 1e-6;

/// A group's MASAC learner with critics of kind `C`.
pub struct Masac<C: Critic> {
    pub group: Group,
    /// The policy on the autodiff device: logits (categorical) or `[μ | log σ]` (bounded),
    /// and its copy for acting and offering.
    pub actor: Actor,
    pub critic: C,
    pub critic2: C,
    pub target_critic: C,
    pub target_critic2: C,
    /// log α, on the autodiff device.
    pub log_alpha: Scalar,
    pub actor_optim: ModuleOptimizer,
    pub critic_optim: ModuleOptimizer,
    pub critic2_optim: ModuleOptimizer,
    pub alpha_optim: ModuleOptimizer,
    lr: f64,
    /// Adam learning rate of log α.
    alpha_lr: f64,
    /// The members' action head and width, and the entropy H̄ its temperature aims at.
    pub head: ActionHead,
    pub act_dim: usize,
    pub target_entropy: f64,
}

impl<C: Critic> Masac<C> {
    /// Fresh networks drawn from `rng`: the policy, critic 1, critic 2; the target critics
    /// start as copies of the critics.
    pub fn new(a: &NewAgent<'_>, rng: &mut Pcg64) -> Self {
        let (h, td, d, l) = (a.cfg.hidden, a.train_device, a.device, a.layout);
        let group = Group::new(a.members);
        let lead = a.lead();
        let head = l.act_heads[lead].clone();
        let ad = l.act_dims[lead];
        let out = if head == ActionHead::Tanh { 2 * ad } else { ad };
        let actor = Actor::new(
            &[l.obs_dims[lead] + group.index_width(), h, h, out],
            rng,
            td,
        );
        let spec = CriticSpec::of(a, &group, true);
        let critic = C::new(&spec, rng, td);
        let critic2 = C::new(&spec, rng, td);
        // a target starts equal to its critic (τ = 1), keeping parameter ids of its own
        let copy = |c: &C| C::new(&spec, &mut Pcg64::from_seed_u64(0), d).polyak_from(c, 1.0);
        let s = &a.cfg.masac;
        Self {
            target_critic: copy(&critic),
            target_critic2: copy(&critic2),
            group,
            actor,
            critic,
            critic2,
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
        }
    }

    fn tanh(&self) -> bool {
        self.head == ActionHead::Tanh
    }

    /// Step 1's soft value of the next state per member, `[m·b, 1]`, the members' next actions
    /// once from the current policy (α as `alpha_rows(width)`): a bounded head's
    /// `min Q'(o', a') − α·log π(a'_k)`; a categorical one's expectation over member k's own
    /// next action, `Σ_c π(c)·(min Q'(o', a'_{−k}, e_c) − α·log π(c))`.
    fn soft_value(&self, u: &Update<'_>, alpha_rows: &dyn Fn(usize) -> Tensor<2>) -> Tensor<2> {
        let (dev, b, l, g) = (u.device, u.batch, u.layout, &self.group);
        let ad = self.act_dim;
        let obs = |j: usize| (l.obs_offsets[j], l.obs_dims[j]);
        let reads = self.critic.reads();
        let out = g.forward(&self.actor.acting, g.rows(&u.inputs.next, obs));
        let noise = g.rows(&u.inputs.noise, |j| (l.act_offsets[j], l.act_dims[j]));
        let (tc1, tc2) = (&self.target_critic, &self.target_critic2);
        if self.tanh() {
            let (a_next, logp) = tanh_gaussian(out, noise);
            let next = g.next_actions(u, &a_next, &reads);
            let action = |_: usize, j: usize| next[j].clone().expect("a target agent's action");
            let q = tc1
                .target(&u.inputs.next, &action, true)
                .min_pair(tc2.target(&u.inputs.next, &action, true));
            return q.sub(logp.mul(alpha_rows(1)));
        }
        let (p, logp) = (softmax(out.clone(), 1), log_softmax(out.clone(), 1));
        let next = g.next_actions(u, &one_hot_of_max(out.add(noise)), &reads);
        // column c: min Q' with member k's own next action e_c in its row
        let q = Tensor::cat(
            (0..ad)
                .map(|c| {
                    let e = one_hot(b, ad, c, dev);
                    let action = |k: usize, j: usize| match g.member(j) {
                        Some(kj) if kj == k => e.clone(),
                        _ => next[j].clone().expect("a target agent's action"),
                    };
                    let q1 = tc1.target(&u.inputs.next, &action, false);
                    q1.min_pair(tc2.target(&u.inputs.next, &action, false))
                })
                .collect(),
            1,
        );
        p.mul(q.sub(logp.mul(alpha_rows(ad)))).sum_dim(1)
    }

    /// Step 3's loss through the critics frozen, and the entropy term step 4 reads (held
    /// fixed), α as `alpha` (`[m·b, 1]`, autodiff): a bounded head's reparameterised
    /// `mean(α·log π(â_k) − min Q(o, a_{..â_k..}))` (a joint critic: every member's â at
    /// once); a categorical one's `mean Σ_c π(c)·(α·log π(c) − min Q(o, a_{..e_c..}))`.
    fn policy_loss(&self, u: &Update<'_>, alpha: Tensor<2>) -> (Tensor<1>, Tensor<2>) {
        let (dev, b, l, g) = (u.device, u.batch, u.layout, &self.group);
        let (m, ad) = (g.m(), self.act_dim);
        let obs = |j: usize| (l.obs_offsets[j], l.obs_dims[j]);
        let x = &u.inputs.x;
        let out = g.forward(&self.actor.net, g.rows(x, obs));
        let (f1, f2) = (
            self.critic.clone().no_grad(),
            self.critic2.clone().no_grad(),
        );
        if self.tanh() {
            let gauss = g.split(&Tensor::from_inner(u.inputs.g.clone()), ad);
            let (a_hat, logp) = tanh_gaussian(out, gauss);
            let fresh: Vec<Tensor<2>> = (0..m).map(|k| g.block(&a_hat, k)).collect();
            let q = if f1.joint() {
                f1.fresh_all(x, fresh.clone())
                    .min_pair(f2.fresh_all(x, fresh))
            } else {
                f1.fresh(x, fresh.clone()).min_pair(f2.fresh(x, fresh))
            };
            let loss = logp.clone().mul(alpha).sub(q).mean();
            return (loss, logp.inner());
        }
        let (p, logp) = (softmax(out.clone(), 1), log_softmax(out, 1));
        // column c: min Q with every member's own action e_c in its row
        let q = Tensor::cat(
            (0..ad)
                .map(|c| {
                    let e = Tensor::from_inner(one_hot(b, ad, c, dev));
                    let q1 = f1.fresh(x, vec![e.clone(); m]);
                    q1.min_pair(f2.fresh(x, vec![e; m])).inner()
                })
                .collect(),
            1,
        );
        let inner = logp
            .clone()
            .mul(alpha.expand([m * b, ad]))
            .sub(Tensor::from_inner(q));
        let loss = p.clone().mul(inner).sum_dim(1).mean();
        (loss, p.inner().mul(logp.inner()).sum_dim(1))
    }

    /// The acting copy as agent `agent`'s sampling policy.
    fn policy(&self, agent: usize) -> Policy {
        Policy {
            net: self.actor.acting.clone(),
            tanh: self.tanh(),
            index: self.group.index(agent),
        }
    }
}

/// A policy's sample for given noise, as it acts and as it offers its next action: the one-hot
/// of `argmax(ℓ + g)` (a Gumbel-max categorical sample) or `tanh(μ + σε)`, with log π of it.
/// A shared policy reads the agent's one-hot `index` (position, group size) after `o`.
pub(crate) struct Policy {
    pub net: Mlp,
    pub tanh: bool,
    pub index: Option<(usize, usize)>,
}

impl Policy {
    /// The noise its samples read, one value per action column: Gaussian for a bounded head,
    /// Gumbel for a categorical one.
    pub fn noise(&self) -> Noise {
        if self.tanh {
            Noise::Normal
        } else {
            Noise::Gumbel
        }
    }

    /// An action for one observation row `obs` (`[1, obs_dim]`): a sample with `act_dim`
    /// noise values drawn from `rng`, or greedy (zero noise: the most likely choice, or
    /// `tanh μ`).
    pub fn act(&self, obs: Tensor<2>, act_dim: usize, greedy: bool, rng: &mut Pcg64) -> Tensor<2> {
        let device = obs.device();
        let mut noise = vec![0.0f32; act_dim];
        if !greedy {
            match self.noise() {
                Noise::Normal => normal_noise(rng, &mut noise),
                Noise::Gumbel => gumbel_noise(rng, &mut noise),
            }
        }
        self.sample(obs, upload(noise, 1, act_dim, &device)).0
    }

    /// `(a, log π(a|o))` for observation rows `obs` and noise `noise` (`[b, act_dim]`).
    pub fn sample(&self, obs: Tensor<2>, noise: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let out = self.net.forward(with_index(obs, self.index));
        if self.tanh {
            return tanh_gaussian(out, noise);
        }
        let logp = log_softmax(out.clone(), 1);
        let a = one_hot_of_max(out.add(noise));
        let lp = logp.mul(a.clone()).sum_dim(1);
        (a, lp)
    }
}

impl Offer for Policy {
    fn next_action(&self, obs: Tensor<2>, noise: Tensor<2>) -> Tensor<2> {
        self.sample(obs, noise).0
    }
}

/// The tanh-Gaussian sample `a = tanh(μ + σε)` of a policy's outputs `[μ | log σ]` and its
/// log-probability with the log-det correction, `[b, 1]`.
pub(crate) fn tanh_gaussian(out: Tensor<2>, eps: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
    let [b, w] = out.dims();
    let ad = w / 2;
    let mu = out.clone().slice([0..b, 0..ad]);
    let log_std = out.slice([0..b, ad..w]).clamp(LOG_STD.0, LOG_STD.1);
    let u = mu.add(log_std.clone().exp().mul(eps.clone()));
    let a = u.tanh();
    // log N(u; μ, σ) = −ε²/2 − log σ − ln(2π)/2, per column
    let half_ln_2pi = 0.5 * (2.0 * std::f64::consts::PI).ln();
    let log_n = eps
        .square()
        .mul_scalar(-0.5)
        .sub(log_std)
        .sub_scalar(half_ln_2pi);
    let det = a.clone().square().neg().add_scalar(1.0 + TANH_EPS).log();
    (a, log_n.sub(det).sum_dim(1))
}

/// The `[b, k]` one-hot rows `e_c` of column `c`, on `device`.
pub(crate) fn one_hot(b: usize, k: usize, c: usize, device: &Device) -> Tensor<2> {
    let mut v = vec![0.0f32; b * k];
    v.iter_mut().skip(c).step_by(k).for_each(|x| *x = 1.0);
    Tensor::from_data(TensorData::new(v, [b, k]), device)
}

/// Step 4: an Adam step of log α on `L_α = −mean(α·(log π + H̄))` over the rows of
/// `entropy_term` (log π of the sampled action, or Σ_k π log π: `[n, 1]`, held fixed). Returns
/// the read-back's checks: α after the step, the squared gradient norm, log α.
fn alpha_step(
    log_alpha: &mut Scalar,
    optim: &mut ModuleOptimizer,
    lr: f64,
    entropy_term: Tensor<2>,
    target_entropy: f64,
    u: &Update<'_>,
) -> [Tensor<1>; 3] {
    let n = entropy_term.dims()[0];
    let gap = Tensor::from_inner(entropy_term.add_scalar(target_entropy));
    let a_now = log_alpha.get().exp().unsqueeze_dim::<2>(0).expand([n, 1]);
    let loss = a_now.mul(gap).mean().neg();
    let mut grads = GradientsParams::from_grads(loss.backward(), &*log_alpha);
    let grad_sq = grads
        .get::<1>(log_alpha.value.id)
        .map(|g| g.square().sum())
        .unwrap_or_else(|| Tensor::zeros([1], u.device));
    clip_global(u.cfg, &*log_alpha, &mut grads, &grad_sq);
    *log_alpha = optim.step(lr, log_alpha.clone(), grads);
    let la = log_alpha.get().inner();
    u.mark(ALPHA.phases[0]);
    [la.clone().exp(), grad_sq, la]
}

/// The target entropy H̄ a temperature aims at: −dim(A) for a bounded head, the configured
/// fraction of ln|A| for a categorical one.
pub(crate) fn target_entropy(head: &ActionHead, act_dim: usize, cfg: &AlgoConfig) -> f64 {
    match head {
        ActionHead::Tanh => -(act_dim as f64),
        ActionHead::Soft(_) | ActionHead::Hard(_) => {
            cfg.masac.entropy_fraction * (act_dim as f64).ln()
        }
    }
}

impl<C: Critic> AgentLearner for Masac<C> {
    fn loss_names(&self) -> &'static [&'static str] {
        &[CRITIC.column, CRITIC2.column, ACTOR.column, ALPHA.column]
    }

    /// Its next actions and its actor step sample with Gaussian noise when bounded; the actor
    /// step samples every member's fresh action (m actions per sample).
    fn noises(&self) -> Noises {
        let kind = self.policy(self.group.members[0]).noise();
        Noises {
            next: kind,
            actor: kind,
            actor_cols: self.act_dim * self.group.m(),
            extra: 0,
        }
    }

    /// A sample of the policy with the agent's index (the one-hot of a Gumbel-max draw, or
    /// `tanh(μ + σε)`); greedy: the most likely choice, or `tanh μ`.
    fn act(&self, agent: usize, obs: Tensor<2>, how: &mut Acting<'_>) -> Tensor<2> {
        self.policy(agent)
            .act(obs, self.act_dim, how.greedy, how.rng)
    }

    /// A sample of its current policy (not a target one: SAC's next actions are the current
    /// policy's).
    fn offer(&self, agent: usize) -> Box<dyn Offer> {
        Box::new(self.policy(agent))
    }

    fn update(&mut self, u: Update<'_>) -> Result<UpdateStats, NonFinite> {
        let (b, g) = (u.batch, &self.group);
        let alpha = self.log_alpha.get().inner().exp(); // [1], plain device
        let alpha_rows = |w: usize| alpha.clone().unsqueeze_dim::<2>(0).expand([g.m() * b, w]);

        // --- 1. target y_k = r_k + γ(1 − d_k)·V'_k
        let v_next = self.soft_value(&u, &alpha_rows);
        u.mark("target actions");
        let y = g.target_y(&u, v_next);
        u.mark("target Q");

        // --- 2. both critics regress to the same y on all m·b rows
        let lr = self.lr * u.lr_scale;
        let (c1, td_abs) = critic_step(
            &mut self.critic,
            &mut self.critic_optim,
            lr,
            &u,
            y.clone(),
            &CRITIC,
        );
        let (c2, _) = critic_step(
            &mut self.critic2,
            &mut self.critic2_optim,
            lr,
            &u,
            y,
            &CRITIC2,
        );

        // --- 3. policy step through the updated critics (their parameters take no gradient)
        let (loss, entropy_term) = self.policy_loss(&u, Tensor::from_inner(alpha_rows(1)));
        let actor = adam_step(
            &mut self.actor.net,
            &mut self.actor_optim,
            lr,
            loss,
            &u,
            &ACTOR,
        );
        self.actor.refresh();

        // --- 4. temperature step: L_α = −mean(α·(log π + H̄)), log π held fixed
        let alpha_role = alpha_step(
            &mut self.log_alpha,
            &mut self.alpha_optim,
            self.alpha_lr * u.lr_scale,
            entropy_term,
            self.target_entropy,
            &u,
        );
        let roles = vec![
            (&CRITIC, c1),
            (&CRITIC2, c2),
            (&ACTOR, actor),
            (&ALPHA, alpha_role),
        ];
        read_back(&u, roles, td_abs)
    }

    /// Step 5: Q'_ik ← (1 − τ)Q'_ik + τQ_ik.
    fn soft_update(&mut self, tau: f64) {
        self.target_critic = self.target_critic.clone().polyak_from(&self.critic, tau);
        self.target_critic2 = self.target_critic2.clone().polyak_from(&self.critic2, tau);
    }

    crate::records!(
        "actor" => actor,
        "critic" => critic,
        "critic2" => critic2,
        "target_critic" => target_critic,
        "target_critic2" => target_critic2,
        "log_alpha" => log_alpha,
        "actor_optim" => actor_optim,
        "critic_optim" => critic_optim,
        "critic2_optim" => critic2_optim,
        "alpha_optim" => alpha_optim,
    );
}
