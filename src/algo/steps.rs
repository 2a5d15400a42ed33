//! Steps that several learners write the same way, written once (CleanRL-style: each learner
//! still reads top to bottom in its own file and calls these by name).

use burn::module::Module;
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Device, Tensor};

use crate::algo::critic::assemble;
use crate::algo::learner::{NonFinite, Profile, Update, UpdateStats, finite, mark};
use crate::algo::settings::AlgoConfig;
use crate::env::ActionHead;
use crate::nets::{Mlp, gumbel_noise, head_action, normal_noise, upload};
use crate::rng::Pcg64;

/// A deterministic actor's action for one observation row `obs` (`[1, obs_dim]`, plain device):
/// for a soft head a Gumbel-softmax sample `softmax((μ(o) + g) / T)` per segment (as the
/// reference acts), or the softmax mode when `greedy`; for a hard head the one-hot of that
/// sample's (the mode's) largest entry; for a bounded head `tanh μ(o)`, plus
/// Gaussian noise of σ = `action_noise` clipped to [−1, 1] unless `greedy` (the DDPG
/// convention). Its `act_dim` noise values are drawn from `rng` (none when greedy).
pub fn deterministic_act(
    actor: &Mlp,
    obs: Tensor<2>,
    head: &ActionHead,
    greedy: bool,
    rng: &mut Pcg64,
    cfg: &AlgoConfig,
) -> Tensor<2> {
    let device = obs.device();
    let logits = actor.forward(obs);
    let ad = logits.dims()[1];
    let mut noise = vec![0.0f32; ad];
    if greedy {
        // no draw: the mode
    } else if *head == ActionHead::Tanh {
        normal_noise(rng, &mut noise);
        let sigma = cfg.action_noise as f32;
        noise.iter_mut().for_each(|g| *g *= sigma);
    } else {
        gumbel_noise(rng, &mut noise);
    }
    let g = upload(noise, 1, ad, &device);
    let a = head_action(logits, g.clone(), cfg.temperature, head);
    match head {
        ActionHead::Soft(_) | ActionHead::Hard(_) => a,
        // the bounded head's noise is added to its action, not to its logits
        ActionHead::Tanh => a.add(g).clamp(-1.0, 1.0),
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

pub(crate) const CRITIC2: Role = Role {
    column: "critic2_loss",
    loss: "critic 2 loss",
    grad: "critic 2 gradient norm",
    params: "critic 2 parameters",
};

/// Twin critics (MATD3, MASAC) regress to the same `y`: step 2's loss and an Adam step for
/// critic 1, then for critic 2. Returns both critics' checks and critic 1's |δ| (PER).
pub(crate) fn twin_critic_steps(
    u: &Update<'_>,
    critics: [&mut Mlp; 2],
    optims: [&mut ModuleOptimizer; 2],
    lr: f64,
    y: Tensor<2>,
    prof: &mut Option<Profile>,
) -> ([[Tensor<1>; 3]; 2], Option<Tensor<1>>) {
    let [q1, q2] = critics;
    let [o1, o2] = optims;
    let (loss, td_abs) = critic_loss(u, q1, y.clone());
    let phases = ["critic forward", "critic backward", "critic step"];
    let c1 = adam_step(q1, o1, lr, loss, prof, u.device, phases);
    let (loss, _) = critic_loss(u, q2, y);
    let phases = ["critic 2 forward", "critic 2 backward", "critic 2 step"];
    let c2 = adam_step(q2, o2, lr, loss, prof, u.device, phases);
    ([c1, c2], td_abs)
}
