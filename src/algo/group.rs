//! A group of m ≥ 1 agents that one learner trains (MADDPG, MATD3, MASAC): its members'
//! rows of a minibatch stacked agent-major (member k's b rows at k·b), how a network of the
//! group reads them (with member k's one-hot index e_k after its inputs when the members share
//! it, m > 1), and the group's [`Actor`]. With m = 1 every block is the agent's own columns and
//! no index is read: the unshared learner is the group of one.

use std::path::Path;

use burn::module::Module;
use burn::store::RecordError;
use burn::tensor::Tensor;

use crate::algo::learner::Update;
use crate::algo::saved::Saved;
use crate::nets::{Mlp, with_index};
use crate::rng::Pcg64;

/// The agents a learner trains, in agent order (`e_k` is member k's index).
#[derive(Clone, Debug, PartialEq)]
pub struct Group {
    pub members: Vec<usize>,
}

impl Group {
    pub fn new(members: &[usize]) -> Self {
        Self {
            members: members.to_vec(),
        }
    }

    /// m, the number of members.
    pub fn m(&self) -> usize {
        self.members.len()
    }

    /// Whether its networks read the members' one-hot indices (they share them: m > 1).
    pub fn indexed(&self) -> bool {
        self.members.len() > 1
    }

    /// The width of the index a shared network reads after its inputs (0: none).
    pub fn index_width(&self) -> usize {
        if self.indexed() { self.m() } else { 0 }
    }

    /// Agent j's position among the members, if it is one.
    pub fn member(&self, j: usize) -> Option<usize> {
        self.members.iter().position(|&g| g == j)
    }

    /// Member `agent`'s one-hot index (position, group size) where the networks are shared.
    pub fn index(&self, agent: usize) -> Option<(usize, usize)> {
        let k = self.member(agent).expect("an agent of the group");
        self.indexed().then_some((k, self.m()))
    }

    /// The members' columns of `t` (`[b, ·]`; `cols(j)`: agent j's offset and width) as one
    /// block of m·b rows.
    pub fn rows(&self, t: &Tensor<2>, cols: impl Fn(usize) -> (usize, usize)) -> Tensor<2> {
        let b = t.dims()[0];
        let parts = self.members.iter().map(|&j| {
            let (o, d) = cols(j);
            t.clone().slice([0..b, o..o + d])
        });
        Tensor::cat(parts.collect(), 0)
    }

    /// Member k's b rows of an `[m·b, ·]` block.
    pub fn block(&self, t: &Tensor<2>, k: usize) -> Tensor<2> {
        let [mb, w] = t.dims();
        let b = mb / self.m();
        t.clone().slice([k * b..(k + 1) * b, 0..w])
    }

    /// Columns k·w..(k+1)·w of a `[b, m·w]` block (member k's, e.g. its noise) stacked as
    /// `[m·b, w]`; w = 1 stacks a `[b, m]` block of rewards or flags into one column.
    pub fn split(&self, t: &Tensor<2>, w: usize) -> Tensor<2> {
        let b = t.dims()[0];
        Tensor::cat(
            (0..self.m())
                .map(|k| t.clone().slice([0..b, k * w..(k + 1) * w]))
                .collect(),
            0,
        )
    }

    /// Every member's target `y_k = r_k + γ(1 − d_k)·q_next_k` (`q_next: [m·b, 1]`), each with
    /// its own reward and flag.
    pub fn target_y(&self, u: &Update<'_>, q_next: Tensor<2>) -> Tensor<2> {
        let (rew, not_done) = (
            self.split(&u.inputs.rew, 1),
            self.split(&u.inputs.not_done, 1),
        );
        rew.add(not_done.mul(q_next).mul_scalar(u.cfg.gamma))
    }

    /// A network of the group on its members' stacked rows `x` (`[m·b, input]`): with the
    /// members' indices added when it is shared, as it is otherwise.
    pub fn forward(&self, net: &Mlp, x: Tensor<2>) -> Tensor<2> {
        if self.indexed() {
            net.forward_stacked(x, self.m())
        } else {
            net.forward(x)
        }
    }

    /// Every agent's next action that a target critic reading the actions of `reads` takes
    /// (`None` for the others): member k's block of the group's `sample` (`[m·b, act]`), any
    /// other agent's offer.
    pub fn next_actions(
        &self,
        u: &Update<'_>,
        sample: &Tensor<2>,
        reads: &[usize],
    ) -> Vec<Option<Tensor<2>>> {
        (0..u.layout.n_agents())
            .map(|j| {
                reads.contains(&j).then(|| match self.member(j) {
                    Some(k) => self.block(sample, k),
                    None => u.offered(j),
                })
            })
            .collect()
    }
}

/// A group's actor (MADDPG's μ, MASAC's π): its network on the autodiff device and a
/// plain-device copy for acting and offering, refreshed after every step and on load.
pub struct Actor {
    pub net: Mlp,
    pub acting: Mlp,
}

impl Actor {
    /// A fresh network of layer widths `dims`, drawn from `rng` (on the autodiff device).
    pub fn new(dims: &[usize], rng: &mut Pcg64, train_device: &burn::tensor::Device) -> Self {
        let net = Mlp::new(dims, rng, train_device);
        Self {
            acting: net.valid(),
            net,
        }
    }

    /// After a step of `net`: the acting copy follows it.
    pub fn refresh(&mut self) {
        self.acting = self.net.valid();
    }

    /// The acting copy on one agent's observation row, with its index when shared.
    pub fn acting_logits(&self, obs: Tensor<2>, index: Option<(usize, usize)>) -> Tensor<2> {
        self.acting.forward(with_index(obs, index))
    }
}

/// The actor saves its network (an `Mlp` file); loading it refreshes the acting copy.
impl Saved for Actor {
    fn save_to(&self, path: &Path) -> Result<(), RecordError> {
        self.net.save_to(path)
    }
    fn load_from(&mut self, path: &Path) -> Result<(), RecordError> {
        self.net.load_from(path)?;
        self.refresh();
        Ok(())
    }
    fn flat_params(&self) -> Vec<f32> {
        self.net.flat_params()
    }
    fn as_any(&self) -> &dyn std::any::Any {
        &self.net
    }
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        &mut self.net
    }
}
