//! Steps that several learners write the same way, written once (CleanRL-style: each learner
//! still reads top to bottom in its own file and calls these by name): a deterministic actor's
//! act, a critic's regression step, an Adam step with its checks, the update's read-back.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::Tensor;

use crate::algo::critic::Critic;
use crate::algo::learner::{Acting, NonFinite, Update, UpdateStats, finite};
use crate::algo::settings::{AlgoConfig, ClipMode};
use crate::env::ActionHead;
use crate::nets::{Mlp, gumbel_noise, head_action, normal_noise, upload};

/// A deterministic actor's action from its `logits` for one observation row (plain device):
/// for a soft head a Gumbel-softmax sample `softmax((μ(o) + g) / T)` per segment (as the
/// reference acts), or the softmax mode when greedy; for a hard head the one-hot of that
/// sample's (the mode's) largest entry; for a bounded head `tanh μ(o)`, plus Gaussian noise of
/// σ = `action_noise` clipped to [−1, 1] unless greedy (the DDPG convention). Its `act_dim`
/// noise values are drawn from `how.rng` (none when greedy).
pub fn deterministic_act(
    logits: Tensor<2>,
    head: &ActionHead,
    temperature: f64,
    action_noise: f64,
    how: &mut Acting<'_>,
) -> Tensor<2> {
    let device = logits.device();
    let ad = logits.dims()[1];
    let mut noise = vec![0.0f32; ad];
    if how.greedy {
        // no draw: the mode
    } else if *head == ActionHead::Tanh {
        normal_noise(how.rng, &mut noise);
        let sigma = action_noise as f32;
        noise.iter_mut().for_each(|g| *g *= sigma);
    } else {
        gumbel_noise(how.rng, &mut noise);
    }
    let g = upload(noise, 1, ad, &device);
    let a = head_action(logits, g.clone(), temperature, head);
    match head {
        ActionHead::Soft(_) | ActionHead::Hard(_) => a,
        // the bounded head's noise is added to its action, not to its logits
        ActionHead::Tanh => a.add(g).clamp(-1.0, 1.0),
    }
}

/// A target action from its actor's `logits` and Gumbel noise, with MATD3's `smooth` noise
/// when given: added to the logits of a soft head, to the action of a bounded one (clipped
/// back to [−1, 1], as TD3).
pub(crate) fn smoothed_action(
    logits: Tensor<2>,
    gumbel: Tensor<2>,
    smooth: Option<Tensor<2>>,
    head: &ActionHead,
    temperature: f64,
) -> Tensor<2> {
    match (smooth, head) {
        (Some(s), ActionHead::Tanh) => head_action(logits, gumbel, temperature, head)
            .add(s)
            .clamp(-1.0, 1.0),
        (Some(s), ActionHead::Soft(_) | ActionHead::Hard(_)) => {
            head_action(logits.add(s), gumbel, temperature, head)
        }
        (None, _) => head_action(logits, gumbel, temperature, head),
    }
}

/// The names of one network's checks in the read-back and of its loss column.
pub(crate) struct Role {
    pub column: &'static str,
    pub loss: &'static str,
    pub grad: &'static str,
    pub params: &'static str,
    /// The profile's phases of its step: forward, backward, step.
    pub phases: [&'static str; 3],
}

pub(crate) const CRITIC: Role = Role {
    column: "critic_loss",
    loss: "critic loss",
    grad: "critic gradient norm",
    params: "critic parameters",
    phases: ["critic forward", "critic backward", "critic step"],
};
pub(crate) const CRITIC2: Role = Role {
    column: "critic2_loss",
    loss: "critic 2 loss",
    grad: "critic 2 gradient norm",
    params: "critic 2 parameters",
    phases: ["critic 2 forward", "critic 2 backward", "critic 2 step"],
};
pub(crate) const ACTOR: Role = Role {
    column: "actor_loss",
    loss: "actor loss",
    grad: "actor gradient norm",
    params: "actor parameters",
    phases: ["actor forward", "actor backward", "actor step"],
};

/// One critic's regression to `y` (`[m·b, 1]`, plain device) on the replay rows:
/// `L_Q = mean over k and samples of w·(Q_k(o, a) − y_k)²` (w = 1 without PER; one network per
/// member: the sum of their losses, each the mean over its own rows), then an Adam step.
/// Returns the read-back's checks and, when the update wants them, each sample's largest |δ|
/// among its m rows (its PER priority; m = 1: its |δ|).
pub(crate) fn critic_step<C: Critic>(
    critic: &mut C,
    optim: &mut ModuleOptimizer,
    lr: f64,
    u: &Update<'_>,
    y: Tensor<2>,
    role: &Role,
) -> ([Tensor<1>; 3], Option<Tensor<1>>) {
    let b = u.batch;
    let td = critic.replay(&u.inputs.x).sub(Tensor::from_inner(y));
    let m = td.dims()[0] / b;
    let td_abs = u.want_td.then(|| match m {
        1 => td.clone().inner().abs().reshape([b]),
        _ => td
            .clone()
            .inner()
            .abs()
            .reshape([m, b])
            .max_dim(0)
            .reshape([b]),
    });
    let sq = td.square();
    let sq = match &u.inputs.w {
        Some(w) if m == 1 => sq.mul(Tensor::from_inner(w.clone())),
        Some(w) => sq.mul(Tensor::from_inner(Tensor::cat(vec![w.clone(); m], 0))),
        None => sq,
    };
    let mean = sq.mean();
    let value = mean.clone().inner();
    let loss = match critic.networks() {
        1 => mean,
        n => mean.mul_scalar(n as f64),
    };
    u.mark(role.phases[0]);
    let mut grads = GradientsParams::from_grads(loss.backward(), &*critic);
    let grad_sq = critic.grad_sq_norm(&grads);
    clip_global(u.cfg, &*critic, &mut grads, &grad_sq);
    u.mark(role.phases[1]);
    *critic = optim.step(lr, critic.clone(), grads);
    let sum = critic.param_sum();
    u.mark(role.phases[2]);
    ([value, grad_sq, sum], td_abs)
}

/// An Adam step of `net` on `loss` (gradients of `net` only), its halves charged to `role`'s
/// phases. Returns `[loss, squared gradient norm, parameter sum]`, the checks the read-back
/// looks at.
pub(crate) fn adam_step(
    net: &mut Mlp,
    optim: &mut ModuleOptimizer,
    lr: f64,
    loss: Tensor<1>,
    u: &Update<'_>,
    role: &Role,
) -> [Tensor<1>; 3] {
    let value = loss.clone().inner();
    u.mark(role.phases[0]);
    let mut grads = GradientsParams::from_grads(loss.backward(), &*net);
    let grad_sq = net.grad_sq_norm(&grads);
    clip_global(u.cfg, &*net, &mut grads, &grad_sq);
    u.mark(role.phases[1]);
    *net = optim.step(lr, net.clone(), grads);
    let sum = net.param_sum();
    u.mark(role.phases[2]);
    [value, grad_sq, sum]
}

/// The global-norm clip (`grad_clip_mode = "global"`): every gradient of `net` in `grads`
/// times min(1, c / (‖g‖ + 10⁻⁶)), ‖g‖ = √`grad_sq` the norm of them all, c = `grad_clip`
/// (torch's `clip_grad_norm_`). Under `per_tensor` it does nothing: Adam clips each tensor.
pub fn clip_global<M: Module>(
    cfg: &AlgoConfig,
    net: &M,
    grads: &mut GradientsParams,
    grad_sq: &Tensor<1>,
) {
    if cfg.grad_clip_mode != ClipMode::Global {
        return;
    }
    let norm = grad_sq.clone().sqrt().add_scalar(1e-6);
    let factor = norm.recip().mul_scalar(cfg.grad_clip).clamp_max(1.0);
    struct Scale<'a> {
        grads: &'a mut GradientsParams,
        factor: Tensor<1>,
    }
    impl ModuleVisitor for Scale<'_> {
        fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
            if let Some(g) = self.grads.remove::<D>(p.id) {
                let f = self.factor.clone().reshape([1; D]);
                self.grads.register(p.id, g.mul(f));
            }
        }
    }
    net.visit(&mut Scale { grads, factor });
}

/// Step 1's target `y = r + γ(1 − d)·q_next`, on the plain device, with a team's or one
/// agent's reward and flag.
pub(crate) fn target_y(u: &Update<'_>, q_next: Tensor<2>) -> Tensor<2> {
    let i = &u.inputs;
    i.rew
        .clone()
        .add(i.not_done.clone().mul(q_next).mul_scalar(u.cfg.gamma))
}

/// The update's one read-back: every role's checks (in the order the values arose), then |δ|.
/// `Err` names the first non-finite value; otherwise the losses by column name.
pub(crate) fn read_back(
    u: &Update<'_>,
    roles: Vec<(&Role, [Tensor<1>; 3])>,
    td_abs: Option<Tensor<1>>,
) -> Result<UpdateStats, NonFinite> {
    let names: Vec<&Role> = roles.iter().map(|r| r.0).collect();
    let mut parts: Vec<Tensor<1>> = roles.into_iter().flat_map(|r| r.1).collect();
    parts.extend(td_abs);
    let back = Tensor::cat(parts, 0).into_data();
    let v = back.as_slice::<f32>().expect("f32 read-back");
    u.mark("read-back");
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
