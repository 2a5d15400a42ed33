//! QMIX (Rashid et al. 2018) and VDN (Sunehag et al. 2018, QMIX with the sum as its mixer, as
//! DDPG is MADDPG with a local critic): one learner for a cooperative team, one joint update.
//!
//! Per team agent j a Q-network Q_j(o_j) → one value per discrete action, their target copies,
//! and (QMIX) a mixer whose weights are made by hypernetworks from the state s (the
//! concatenated observations of every agent). One update on a minibatch (o, a, r, o', d),
//! r = the sum of the team's rewards, d = every team agent terminated:
//!
//! ```text
//! 1. target:  a*_j = argmax_k Q_j(o'_j, k)                     (double Q: the online nets pick)
//!             y = r + γ(1 − d)·Q'_tot(Q'_0(o'_0, a*_0) … Q'_n(o'_n, a*_n); s')
//! 2. loss:    L = mean w·(Q_tot(Q_0(o_0, a_0) … ; s) − y)²     → one Adam step on every Q_j
//!                                                                and the mixer together
//! 3. targets: every target network ← (1 − τ)·target + τ·online (polyak, every update)
//!
//! mixer (QMIX): W1 = |h_w1(s)| [n, m], b1 = h_b1(s) [m], Wf = |h_wf(s)| [m, 1], V = h_v(s),
//!               Q_tot = elu(q·W1 + b1)·Wf + V       (VDN: Q_tot = Σ_j q_j)
//! ```
//!
//! The absolute values make ∂Q_tot/∂q_j ≥ 0 (monotonic mixing), so each agent's greedy action
//! on its own Q_j is the team's greedy joint action. h_w1 and h_wf have one hidden layer of
//! `hypernet_embed` (EPyMARL's `hypernet_layers = 2`), h_v one of m = `mixing_embed`.
//!
//! Acting: ε-greedy on Q_j(o_j), ε falling linearly from `epsilon_start` to `epsilon_finish`
//! over `epsilon_anneal_steps` environment steps of training; greedy: argmax. The action is
//! the choice's one-hot (MPE's discrete action, as mpe2's discrete mode; a Discrete env's
//! choice), and the buffer stores it. Targets are polyak-averaged with the run's τ after every
//! update, as every other eamarl learner's, or copied every N updates (`target_update = { every
//! = N }`, EPyMARL's). configs/spread/qmix_epymarl.toml runs it at EPyMARL's settings.
//!
//! Parameter sharing (`share_params = "actor"` or `"all"`: there is no critic, so both share
//! the agent Q-network): the agents of each homogeneous group of the team use one Q-network
//! Q(o_j ⊕ e_j), e_j the agent's one-hot index within its group, so that the network can still
//! tell them apart (PyMARL's and EPyMARL's default); the joint loss trains it through every
//! agent it serves. Agents outside a group of two keep their own network.
//!
//! EA needs nothing here: the shuffle σ permutes the team's homogeneous agents inside the joint
//! transition, their observations, actions and next observations together, so the state (their
//! concatenation) is permuted with them; r and d are sums and minima over the team, which σ
//! leaves alone. The shuffled row is the transition the world gives when those interchangeable
//! agents swap labels, and Q_tot sees each agent's Q with its own observation and the state in
//! the same labelling: a valid transition for the mixer. With a shared Q-network the one-hot
//! e_j is the slot's: the agent that the shuffle puts at slot j is, in the relabelled
//! transition, agent j, and is indexed as such.

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor};

use crate::algo::learner::{
    Acting, AgentLearner, NewAgent, Noises, NonFinite, Offer, Update, UpdateStats,
};
use crate::algo::saved::{Saved, adam};
use crate::algo::settings::{EpsilonFrom, QmixConfig};
use crate::algo::steps::{Role, clip_global, read_back, target_y};
use crate::nets::{Mlp, one_hot_of_max, with_index};
use crate::rng::Pcg64;

const Q: Role = Role {
    column: "q_loss",
    loss: "Q loss",
    grad: "Q gradient norm",
    params: "Q parameters",
    phases: ["Q forward", "Q backward", "Q step"],
};

/// `elu(x) = x` for x > 0, `eˣ − 1` otherwise, as `relu(x) + e^min(x, 0) − 1`: the same values
/// as burn's `elu`, whose gradient is NaN where `eˣ` overflows in the branch it masks out
/// (`0·∞`); here no branch overflows.
fn elu<const D: usize>(x: Tensor<D>) -> Tensor<D> {
    relu(x.clone()).add(x.clamp_max(0.0).exp().sub_scalar(1.0))
}

/// QMIX's mixer: the hypernetworks that make its weights from the state.
#[derive(Module, Debug)]
pub struct Mixer {
    /// s → W1 `[n · m]` (abs taken).
    pub w1: Mlp,
    /// s → b1 `[m]`.
    pub b1: Mlp,
    /// s → Wf `[m]` (abs taken).
    pub w_final: Mlp,
    /// s → V `[1]`.
    pub v: Mlp,
}

impl Mixer {
    fn new(state: usize, n: usize, c: &QmixConfig, rng: &mut Pcg64, device: &Device) -> Self {
        let (m, he) = (c.mixing_embed, c.hypernet_embed);
        Self {
            w1: Mlp::new(&[state, he, n * m], rng, device),
            b1: Mlp::new(&[state, m], rng, device),
            w_final: Mlp::new(&[state, he, m], rng, device),
            v: Mlp::new(&[state, m, 1], rng, device),
        }
    }

    /// # Shapes
    /// `q: [b, n]` (each agent's chosen Q), `s: [b, state]` → `[b, 1]`.
    pub fn forward(&self, q: Tensor<2>, s: Tensor<2>) -> Tensor<2> {
        let [b, n] = q.dims();
        let w1 = self.w1.forward(s.clone()).abs();
        let m = w1.dims()[1] / n;
        let w1 = w1.reshape([b, n, m]);
        let b1 = self.b1.forward(s.clone()).reshape([b, 1, m]);
        let hidden = elu(q.reshape([b, 1, n]).matmul(w1).add(b1));
        let wf = self.w_final.forward(s.clone()).abs().reshape([b, m, 1]);
        let v = self.v.forward(s).reshape([b, 1, 1]);
        hidden.matmul(wf).add(v).reshape([b, 1])
    }

    fn nets(&self) -> [&Mlp; 4] {
        [&self.w1, &self.b1, &self.w_final, &self.v]
    }
}

/// The team's Q-networks (agent order) and mixer (`None`: VDN's sum): one module, so one
/// optimiser steps all of it on one loss.
#[derive(Module, Debug)]
pub struct QNets {
    pub qs: Vec<Mlp>,
    pub mixer: Option<Mixer>,
}

crate::saved_module!(QNets);

impl QNets {
    /// `Q_tot` of the chosen Qs `q` (`[b, n]`) in state `s`.
    pub fn mix(&self, q: Tensor<2>, s: Tensor<2>) -> Tensor<2> {
        match &self.mixer {
            Some(m) => m.forward(q, s),
            None => q.sum_dim(1),
        }
    }

    fn nets(&self) -> Vec<&Mlp> {
        let mut out: Vec<&Mlp> = self.qs.iter().collect();
        out.extend(self.mixer.iter().flat_map(|m| m.nets()));
        out
    }

    /// `θ' ← (1 − τ)θ' + τθ` for every network.
    fn polyak_from(self, online: &QNets, tau: f64) -> QNets {
        let qs = self
            .qs
            .into_iter()
            .zip(&online.qs)
            .map(|(t, o)| t.polyak_from(o, tau))
            .collect();
        let mixer = match (self.mixer, &online.mixer) {
            (Some(t), Some(o)) => Some(Mixer {
                w1: t.w1.polyak_from(&o.w1, tau),
                b1: t.b1.polyak_from(&o.b1, tau),
                w_final: t.w_final.polyak_from(&o.w_final, tau),
                v: t.v.polyak_from(&o.v, tau),
            }),
            (t, _) => t,
        };
        QNets { qs, mixer }
    }
}

/// A team's QMIX (or VDN) learner.
pub struct QmixTeam {
    /// The team's agents, in agent order.
    pub members: Vec<usize>,
    /// Per member: the index in `qs` of its Q-network (its own, or its group's shared one).
    pub net: Vec<usize>,
    /// Per member: its one-hot index (position, group size) when its network is shared.
    pub index: Vec<Option<(usize, usize)>>,
    /// Online networks, on the autodiff device, and their acting copies.
    pub online: Online,
    /// Target networks, on the plain device.
    pub target: QNets,
    pub optim: ModuleOptimizer,
    lr: f64,
    /// Action columns of its first agent (the actor noise an update draws, unread).
    act_dim: usize,
    pub settings: QmixConfig,
    /// The warm-up's transitions (where ε's anneal starts under `epsilon_from = "warmup"`).
    warmup: u64,
}

/// The online networks and plain-device copies of their Q-networks, for acting and the
/// double-Q choice: refreshed after every step and on load.
pub struct Online {
    pub nets: QNets,
    pub acting: Vec<Mlp>,
}

impl Online {
    fn new(nets: QNets) -> Self {
        Self {
            acting: nets.qs.iter().map(|q| q.valid()).collect(),
            nets,
        }
    }

    fn refresh(&mut self) {
        self.acting = self.nets.qs.iter().map(|q| q.valid()).collect();
    }
}

/// The online networks save as their `QNets` file; loading them refreshes the acting copies.
impl Saved for Online {
    fn save_to(&self, path: &std::path::Path) -> Result<(), burn::store::RecordError> {
        self.nets.save_to(path)
    }
    fn load_from(&mut self, path: &std::path::Path) -> Result<(), burn::store::RecordError> {
        self.nets.load_from(path)?;
        self.refresh();
        Ok(())
    }
    fn flat_params(&self) -> Vec<f32> {
        self.nets.flat_params()
    }
    fn as_any(&self) -> &dyn std::any::Any {
        &self.nets
    }
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        &mut self.nets
    }
}

impl QmixTeam {
    /// Fresh networks drawn from `rng`: each Q-network (in order of its first agent: one per
    /// agent, or one per shared group), the mixer (QMIX), then the same again for the
    /// targets. VDN is the kind without a `mixer`.
    pub fn new(a: &NewAgent<'_>, mixer: bool, rng: &mut Pcg64) -> Self {
        let (h, l, c) = (a.cfg.hidden, a.layout, &a.cfg.qmix);
        let m = a.members.len();
        let slot = |j: usize| a.members.iter().position(|&x| x == j).expect("a member");
        let (mut net, mut index) = (vec![usize::MAX; m], vec![None; m]);
        let mut shapes: Vec<[usize; 2]> = Vec::new();
        for (k, &j) in a.members.iter().enumerate() {
            if net[k] != usize::MAX {
                continue;
            }
            let group = a
                .share
                .actor()
                .then(|| a.shared.iter().find(|g| g.contains(&j)));
            match group.flatten() {
                Some(g) => {
                    for (p, &gj) in g.iter().enumerate() {
                        net[slot(gj)] = shapes.len();
                        index[slot(gj)] = Some((p, g.len()));
                    }
                    shapes.push([l.obs_dims[j] + g.len(), l.act_dims[j]]);
                }
                None => {
                    net[k] = shapes.len();
                    shapes.push([l.obs_dims[j], l.act_dims[j]]);
                }
            }
        }
        let build = |rng: &mut Pcg64, device: &Device| QNets {
            qs: shapes
                .iter()
                .map(|&[i, o]| Mlp::new(&[i, h, h, o], rng, device))
                .collect(),
            mixer: mixer.then(|| Mixer::new(l.total_obs, m, c, rng, device)),
        };
        let online = build(rng, a.train_device);
        let target = build(rng, a.device);
        Self {
            members: a.members.to_vec(),
            net,
            index,
            online: Online::new(online),
            target,
            optim: adam(a.cfg),
            lr: a.lr,
            act_dim: l.act_dims[a.members[0]],
            settings: c.clone(),
            warmup: a.cfg.warmup as u64,
        }
    }

    /// ε after `steps` environment steps of training:
    /// ε(t) = max(finish, start − (start − finish)·t / anneal), t = `steps`, or (`epsilon_from =
    /// "warmup"`) the steps after the warm-up's `algo.warmup`.
    pub fn epsilon(&self, steps: u64) -> f64 {
        let s = &self.settings;
        let t = match s.epsilon_from {
            EpsilonFrom::Start => steps,
            EpsilonFrom::Warmup => steps.saturating_sub(self.warmup),
        };
        let frac = (t as f64 / s.epsilon_anneal_steps.max(1) as f64).min(1.0);
        s.epsilon_start + (s.epsilon_finish - s.epsilon_start) * frac
    }

    fn slot(&self, agent: usize) -> usize {
        self.members
            .iter()
            .position(|&j| j == agent)
            .expect("an agent of the team")
    }
}

/// A target Q-network offers its greedy action (another team's critic reads it), with the
/// agent's one-hot index when the network is shared.
struct Greedy(Mlp, Option<(usize, usize)>);

impl Offer for Greedy {
    fn next_action(&self, obs: Tensor<2>, _noise: Tensor<2>) -> Tensor<2> {
        one_hot_of_max(self.0.forward(with_index(obs, self.1)))
    }
}

impl AgentLearner for QmixTeam {
    fn loss_names(&self) -> &'static [&'static str] {
        &[Q.column]
    }

    /// The actor noise an update draws (none of it read: QMIX has no actor step).
    fn noises(&self) -> Noises {
        Noises::gumbel(self.act_dim)
    }

    /// ε-greedy, ε from the environment steps trained ([`QmixTeam::epsilon`]): with
    /// probability ε a uniform choice (two draws: the coin, the choice), else (and when
    /// greedy) the argmax of Q_j(o_j) (one draw: the coin); the choice's one-hot.
    fn act(&self, agent: usize, obs: Tensor<2>, how: &mut Acting<'_>) -> Tensor<2> {
        let device = obs.device();
        let k = self.slot(agent);
        let q = self.online.acting[self.net[k]].forward(with_index(obs, self.index[k]));
        let k = q.dims()[1];
        let explore = !how.greedy && how.rng.next_double() < self.epsilon(how.env_steps);
        let choice = if explore {
            how.rng.below(k as u64) as usize
        } else {
            let v = q.into_data();
            let v = v.as_slice::<f32>().expect("f32 Q");
            (0..k).fold(0, |best, c| if v[c] > v[best] { c } else { best })
        };
        let mut one = vec![0.0f32; k];
        one[choice] = 1.0;
        crate::nets::upload(one, 1, k, &device)
    }

    fn offer(&self, agent: usize) -> Box<dyn Offer> {
        let k = self.slot(agent);
        Box::new(Greedy(self.target.qs[self.net[k]].clone(), self.index[k]))
    }

    fn update(&mut self, u: Update<'_>) -> Result<UpdateStats, NonFinite> {
        let (b, l) = (u.batch, u.layout);
        let to = l.total_obs;
        // --- 1. target: the online nets choose a*_j, the target nets value it (double Q)
        let q_next: Vec<Tensor<2>> = self
            .members
            .iter()
            .enumerate()
            .map(|(k, &j)| {
                let o = with_index(u.next_obs(j), self.index[k]);
                let pick = one_hot_of_max(self.online.acting[self.net[k]].forward(o.clone()));
                self.target.qs[self.net[k]].forward(o).mul(pick).sum_dim(1)
            })
            .collect();
        let s_next = u.inputs.next.clone();
        let y = target_y(&u, self.target.mix(Tensor::cat(q_next, 1), s_next));
        u.mark("target Q");

        // --- 2. joint TD loss through the mixer: L = mean w·(Q_tot(q(o, a); s) − y)²
        let x = &u.inputs.x;
        let chosen: Vec<Tensor<2>> = self
            .members
            .iter()
            .enumerate()
            .map(|(k, &j)| {
                let (oo, od) = (l.obs_offsets[j], l.obs_dims[j]);
                let (ao, ad) = (to + l.act_offsets[j], l.act_dims[j]);
                let o = with_index(x.clone().slice([0..b, oo..oo + od]), self.index[k]);
                let q = self.online.nets.qs[self.net[k]].forward(o);
                q.mul(x.clone().slice([0..b, ao..ao + ad])).sum_dim(1)
            })
            .collect();
        let s = x.clone().slice([0..b, 0..to]);
        let td = self
            .online
            .nets
            .mix(Tensor::cat(chosen, 1), s)
            .sub(Tensor::from_inner(y));
        let td_abs = u.want_td.then(|| td.clone().inner().abs().reshape([b]));
        let sq = td.square();
        let loss = match &u.inputs.w {
            Some(w) => sq.mul(Tensor::from_inner(w.clone())).mean(),
            None => sq.mean(),
        };
        let value = loss.clone().inner();
        u.mark(Q.phases[0]);
        let online = &mut self.online;
        let mut grads = GradientsParams::from_grads(loss.backward(), &online.nets);
        let nets = online.nets.nets();
        let grad_sq = Tensor::cat(nets.iter().map(|n| n.grad_sq_norm(&grads)).collect(), 0).sum();
        clip_global(u.cfg, &online.nets, &mut grads, &grad_sq);
        u.mark(Q.phases[1]);
        online.nets = self
            .optim
            .step(self.lr * u.lr_scale, online.nets.clone(), grads);
        let sums = online.nets.nets().iter().map(|n| n.param_sum()).collect();
        let sum = Tensor::cat(sums, 0).sum();
        online.refresh();
        u.mark(Q.phases[2]);
        read_back(&u, vec![(&Q, [value, grad_sq, sum])], td_abs)
    }

    /// Step 3: every target network ← (1 − τ)·target + τ·online.
    fn soft_update(&mut self, tau: f64) {
        self.target = self.target.clone().polyak_from(&self.online.nets, tau);
    }

    crate::records!(
        "q" => online,
        "target_q" => target,
        "optim" => optim,
    );
}
