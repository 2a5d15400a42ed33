//! Steps that several learners write the same way, written once (CleanRL-style: each learner
//! still reads top to bottom in its own file and calls these by name).

use burn::tensor::Tensor;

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
