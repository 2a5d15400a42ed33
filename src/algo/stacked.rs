//! The simultaneous update order's stacked update: one update of every agent of a slot at
//! once, each role's networks stacked ([`Stacked`]) so that one batched matmul per layer does
//! what one matmul per agent did.
//!
//! The math is [`MaddpgAgent`]'s update, agent by agent: the same minibatches, the same
//! Gumbel noise drawn from the RNG in the same order (agent by agent, as each minibatch is
//! staged), every agent's losses and gradients its own (one backward pass of the sum of the
//! agents' losses: each loss depends on its own agent's parameters only), every agent's Adam
//! step and per-tensor clipping its own. On the CPU devices the batched kernels sum in the
//! same order as the agent-by-agent ones, so the results are the agent-by-agent update's bit
//! for bit (tested on ndarray and flex); a GPU kernel may sum in another order.
//!
//! It needs MADDPG (or DDPG) agents of one shape (observation and action sizes, action
//! segments, critic input width): [`Learners::stackable`]. It is an optional faster
//! implementation of the same updates: the schedule takes it under the simultaneous order
//! when `algo.stacked` is set and the agents stack, and the agent-by-agent updates otherwise. The target actions are computed for every agent's
//! minibatch by every target actor (`n` actors on `m·b` rows, as one batched product).

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};

use crate::algo::Learners;
use crate::algo::critic::{Piece, assemble};
use crate::algo::learner::{
    AgentLearner, NonFinite, Profile, UpdateInputs, UpdateStats, finite, mark,
};
use crate::algo::maddpg::MaddpgAgent;
use crate::algo::steps::{ACTOR, CRITIC};
use crate::data::buffer::Minibatch;
use crate::nets::{Blocks, Mlp, Stacked, gumbel_noise, head_action};
use crate::rng::Pcg64;

/// The staged minibatches of one stacked update: per block, every agent's rows in the order
/// the agents were staged.
#[derive(Default)]
pub struct Stage {
    agents: Vec<usize>,
    want_td: Vec<bool>,
    batch: usize,
    next: Vec<f32>,
    x: Vec<f32>,
    rew: Vec<f32>,
    not_done: Vec<f32>,
    noise: Vec<f32>,
    g: Vec<f32>,
    /// PER weights, 1 for an agent without (`w·sq` is then `sq` exactly).
    weights: Vec<f32>,
    any_weights: bool,
    /// The one upload's buffer.
    host: Vec<f32>,
}

impl Stage {
    fn clear(&mut self) {
        self.agents.clear();
        self.want_td.clear();
        for v in [
            &mut self.next,
            &mut self.x,
            &mut self.rew,
            &mut self.not_done,
            &mut self.noise,
            &mut self.g,
            &mut self.weights,
        ] {
            v.clear();
        }
        self.any_weights = false;
    }
}

/// Concatenate per-agent critic inputs `[m, b, ·]`: with the same pieces for every agent at
/// once, otherwise agent by agent (row s of `x` and of the actions) and stacked.
fn assemble_each(
    pieces: &[&[Piece]],
    x: &Tensor<3>,
    action: impl Fn(usize) -> Tensor<3>,
) -> Tensor<3> {
    if pieces.iter().all(|p| *p == pieces[0]) {
        return assemble(pieces[0], x, action);
    }
    let rows = pieces
        .iter()
        .enumerate()
        .map(|(s, p)| assemble(p, &x.clone().narrow(0, s, 1), |j| action(j).narrow(0, s, 1)))
        .collect();
    Tensor::cat(rows, 0)
}

/// One backward pass of `loss` (the sum of the staged agents' losses of one role), then per
/// staged agent: its gradients of that role's network (`role` picks network and optimiser),
/// their squared norm, its Adam step and its parameter sum, the two halves charged to
/// `phases`. Returns the squared norms and the sums, in stage order.
fn steps(
    agents: &mut [Box<dyn AgentLearner>],
    device: &Device,
    ags: &[usize],
    loss: Tensor<1>,
    role: fn(&mut MaddpgAgent) -> (&mut Mlp, &mut ModuleOptimizer),
    prof: &mut Option<Profile>,
    phases: [&'static str; 2],
) -> (Vec<Tensor<1>>, Vec<Tensor<1>>) {
    let mut grads = loss.backward();
    let mut grad_sq = Vec::with_capacity(ags.len());
    let mut per_agent = Vec::with_capacity(ags.len());
    for &i in ags {
        let (net, _) = role(maddpg(&mut agents[i]));
        let g = GradientsParams::from_module(&mut grads, &*net);
        grad_sq.push(net.grad_sq_norm(&g));
        per_agent.push(g);
    }
    mark(prof, Some(phases[0]), device);
    let mut sums = Vec::with_capacity(ags.len());
    for (&i, g) in ags.iter().zip(per_agent) {
        let a = maddpg(&mut agents[i]);
        let lr = a.lr;
        let (net, optim) = role(a);
        *net = optim.step(lr, net.clone(), g);
        sums.push(net.param_sum());
    }
    mark(prof, Some(phases[1]), device);
    (grad_sq, sums)
}

/// The MADDPG learner of a stackable agent.
fn maddpg(a: &mut Box<dyn AgentLearner>) -> &mut MaddpgAgent {
    a.as_any_mut()
        .downcast_mut()
        .expect("stacked agents are MADDPG agents")
}

impl Learners {
    /// Whether every agent is a MADDPG agent of the same shapes, so that their networks stack.
    pub fn stackable(&self) -> bool {
        let l = &self.layout;
        (0..l.n_agents()).all(|j| {
            self.agents[j].as_any().is::<MaddpgAgent>()
                && l.obs_dims[j] == l.obs_dims[0]
                && l.act_dims[j] == l.act_dims[0]
                && l.act_heads[j] == l.act_heads[0]
                && self.critic_inputs[j].width == self.critic_inputs[0].width
        })
    }

    /// Stage agent `i`'s minibatch for the next [`Learners::update_slot`], drawing its Gumbel
    /// noise from `rng` now (the targets' for every agent, then the actor's), where
    /// [`Learners::update_online`] would draw it.
    pub(crate) fn stage_stacked(
        &mut self,
        st: &mut Stage,
        i: usize,
        mb: &Minibatch,
        want_td: bool,
        rng: &mut Pcg64,
    ) {
        mark(&mut self.profile, None, &self.device);
        let b = mb.batch;
        assert!(
            st.agents.is_empty() || st.batch == b,
            "one batch size per stage"
        );
        st.batch = b;
        st.agents.push(i);
        st.want_td.push(want_td);
        st.next.extend_from_slice(&mb.next_obs);
        st.x.extend_from_slice(&mb.critic_in);
        st.rew.extend_from_slice(&mb.rew);
        st.not_done.extend(mb.done.iter().map(|d| 1.0 - d));
        for (v, k) in [
            (&mut st.noise, self.layout.total_act),
            (&mut st.g, self.layout.act_dims[i]),
        ] {
            let at = v.len();
            v.resize(at + b * k, 0.0);
            gumbel_noise(rng, &mut v[at..]);
        }
        if mb.weights.is_empty() {
            st.weights.resize(st.weights.len() + b, 1.0);
        } else {
            st.weights.extend_from_slice(&mb.weights);
            st.any_weights = true;
        }
        // the host side of the upload, as in the agent-by-agent update
        mark(&mut self.profile, Some("upload"), &self.device);
    }

    /// The online steps of [`Learners::update`] for every staged agent at once (their soft target
    /// updates are left to the caller), with one upload and one read-back. The stage is emptied.
    /// `Err` carries how many of the staged agents' updates had succeeded (in stage order) and
    /// the first non-finite value met.
    pub(crate) fn update_stacked(
        &mut self,
        st: &mut Stage,
    ) -> Result<Vec<UpdateStats>, (usize, NonFinite)> {
        let mut prof = self.profile.take();
        mark(&mut prof, None, &self.device);
        let l = &self.layout;
        let cfg = &self.cfg;
        let (m, n, b) = (st.agents.len(), l.n_agents(), st.batch);
        let (to, ta) = (l.total_obs, l.total_act);
        let (od, ad) = (l.obs_dims[0], l.act_dims[0]);
        let head = &l.act_heads[0];
        let width = l.critic_width();
        let ags = &st.agents.clone();
        let inputs: Vec<_> = ags.iter().map(|&i| &self.critic_inputs[i]).collect();

        // --- 0. one upload, every block [m, b, k]
        let host = &mut st.host;
        host.clear();
        for v in [&st.next, &st.x, &st.rew, &st.not_done, &st.noise, &st.g] {
            host.extend_from_slice(v);
        }
        if st.any_weights {
            host.extend_from_slice(&st.weights);
        }
        let mut up = Blocks::upload(host, &self.device);
        let UpdateInputs {
            next,
            x,
            rew,
            not_done,
            noise,
            g,
            w,
            extra: _,
        } = UpdateInputs::cut(
            |k| up.take([m, b, k]),
            [to, width, 1, ta, ad, 0],
            st.any_weights,
        );
        mark(&mut prof, Some("upload"), &self.device);

        // --- 1. target actions: target actor j on o'_j of every minibatch, [n, m·b, ad]
        let obs_next = Tensor::stack(
            (0..n)
                .map(|j| {
                    next.clone()
                        .narrow(2, l.obs_offsets[j], od)
                        .reshape([m * b, od])
                })
                .collect(),
            0,
        );
        let target_actors: Vec<&Mlp> = (0..n).map(|j| &self.mad(j).target_actor).collect();
        let logits = Stacked::of(&target_actors, false).forward(obs_next);
        // agent j's noise of every minibatch: noise[s, r, j·ad..] → [j, s·b + r, ·]
        let noise_j = noise
            .reshape([m, b, n, ad])
            .permute([2, 0, 1, 3])
            .reshape([n, m * b, ad]);
        let a_next = head_action(logits, noise_j, cfg.temperature, head);
        // back to every minibatch's joint target action [m, b, n·ad]
        let joint = a_next
            .reshape([n, m, b, ad])
            .permute([1, 2, 0, 3])
            .reshape([m, b, n * ad]);
        let target_pieces: Vec<&[Piece]> = inputs.iter().map(|c| &c.target[..]).collect();
        let q_next_in = assemble_each(&target_pieces, &next, |j| {
            joint.clone().narrow(2, l.act_offsets[j], l.act_dims[j])
        });
        mark(&mut prof, Some("target actions"), &self.device);
        let target_critics: Vec<_> = ags.iter().map(|&i| &self.mad(i).target_critic).collect();
        let q_next = Stacked::of(&target_critics, false).forward(q_next_in);
        let y = rew.add(not_done.mul(q_next).mul_scalar(cfg.gamma));
        mark(&mut prof, Some("target Q"), &self.device);

        // --- 2. critic steps: the sum of L_Q over agents, one backward
        let replay_pieces: Vec<&[Piece]> = inputs.iter().map(|c| &c.replay[..]).collect();
        let critic_x = assemble_each(&replay_pieces, &x, |_| unreachable!("replay pieces only"));
        let critics: Vec<_> = ags.iter().map(|&i| &self.mad(i).critic).collect();
        let q = Stacked::of(&critics, false).forward(critic_x);
        let td = q.sub(Tensor::from_inner(y));
        let td_abs = td.clone().inner().abs();
        let sq = td.square();
        let critic_losses = match w {
            Some(w) => sq.mul(Tensor::from_inner(w)),
            None => sq,
        }
        .reshape([m, b])
        .mean_dim(1)
        .reshape([m]);
        let critic_loss_values = critic_losses.clone().inner();
        mark(&mut prof, Some("critic forward"), &self.device);
        let (critic_grad_sq, critic_sum) = steps(
            &mut self.agents,
            &self.device,
            ags,
            critic_losses.sum(),
            |a| (&mut a.critic, &mut a.critic_optim),
            &mut prof,
            ["critic backward", "critic step"],
        );

        // --- 3. actor steps through the updated critics (their parameters take no gradient)
        let obs = Tensor::cat(
            ags.iter()
                .enumerate()
                .map(|(s, &i)| x.clone().narrow(0, s, 1).narrow(2, l.obs_offsets[i], od))
                .collect(),
            0,
        );
        let actors: Vec<_> = ags.iter().map(|&i| &self.mad(i).actor).collect();
        let logits = Stacked::of(&actors, false).forward(obs);
        let a_hat = head_action(logits.clone(), Tensor::from_inner(g), cfg.temperature, head);
        let actor_pieces: Vec<&[Piece]> = inputs.iter().map(|c| &c.actor[..]).collect();
        let q_in = assemble_each(&actor_pieces, &x, |_| a_hat.clone());
        let critics: Vec<_> = ags.iter().map(|&i| &self.mad(i).critic).collect();
        let q = Stacked::of(&critics, true).forward(q_in);
        let p_reg = logits
            .square()
            .reshape([m, b * ad])
            .mean_dim(1)
            .mul_scalar(cfg.p_reg);
        let actor_losses = q.reshape([m, b]).mean_dim(1).neg().add(p_reg).reshape([m]);
        let actor_loss_values = actor_losses.clone().inner();
        mark(&mut prof, Some("actor forward"), &self.device);
        let (actor_grad_sq, actor_sum) = steps(
            &mut self.agents,
            &self.device,
            ags,
            actor_losses.sum(),
            |a| (&mut a.actor, &mut a.actor_optim),
            &mut prof,
            ["actor backward", "actor step"],
        );
        for &i in ags {
            let a = maddpg(&mut self.agents[i]);
            a.acting = a.actor.valid();
            self.steps[i] += 1;
        }

        // --- one read-back: [losses; grad norms; sums] per role, then |δ| of who wants it
        let mut parts = vec![critic_loss_values];
        parts.extend(critic_grad_sq);
        parts.extend(critic_sum);
        parts.push(actor_loss_values);
        parts.extend(actor_grad_sq);
        parts.extend(actor_sum);
        let td_rows: Vec<usize> = (0..m).filter(|&s| st.want_td[s]).collect();
        for &s in &td_rows {
            parts.push(td_abs.clone().narrow(0, s, 1).reshape([b]));
        }
        let back = Tensor::cat(parts, 0).into_data();
        let v = back.as_slice::<f32>().expect("f32 read-back");
        mark(&mut prof, Some("read-back"), &self.device);
        self.profile = prof;

        let mut out = Vec::with_capacity(m);
        let mut td_at = 6 * m;
        for (s, &i) in ags.iter().enumerate() {
            let value = |k: usize| v[k * m + s];
            let checked = (|| -> Result<UpdateStats, NonFinite> {
                let critic_loss = finite(i, "critic loss", value(0))?;
                finite(i, "critic gradient norm", value(1).sqrt())?;
                finite(i, "critic parameters", value(2))?;
                let actor_loss = finite(i, "actor loss", value(3))?;
                finite(i, "actor gradient norm", value(4).sqrt())?;
                finite(i, "actor parameters", value(5))?;
                let td_abs = if st.want_td[s] {
                    td_at += b;
                    v[td_at - b..td_at].to_vec()
                } else {
                    Vec::new()
                };
                Ok(UpdateStats {
                    losses: vec![(CRITIC.column, critic_loss), (ACTOR.column, actor_loss)],
                    td_abs,
                })
            })();
            match checked {
                Ok(u) => out.push(u),
                Err(e) => {
                    st.clear();
                    return Err((s, e));
                }
            }
        }
        st.clear();
        Ok(out)
    }

    /// Agent i's MADDPG learner (stackable agents only).
    fn mad(&self, i: usize) -> &MaddpgAgent {
        self.agents[i]
            .as_any()
            .downcast_ref()
            .expect("stacked agents are MADDPG agents")
    }
}
