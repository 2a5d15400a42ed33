//! The MLP critic (MADDPG's, `mpe-spec.md` §7): Q_k(o, a) an MLP on the columns of the joint
//! row its member reads ([`CriticInput`]). A group's members have one each, or with
//! `share_params = "all"` (m > 1) one shared network that reads member k's one-hot index e_k
//! after the row, `Q(o, a ⊕ e_k)`.
//!
//! The shared network never builds the `[m·b, width + m]` rows with their one-hots: its first
//! layer's weight splits into the row's part W_x and the index's W_e, so
//! `(x ⊕ e_k)·W = x·W_x + W_e[k]` ([`Mlp::forward_indexed_same`] computes `x·W_x` once for all
//! members; [`Mlp::forward_indexed_replacing`] adds member k's fresh action as
//! `(â_k − a_k)·W_x[a_k]`).

use std::path::Path;
use std::sync::Arc;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::store::RecordError;
use burn::tensor::{Device, Tensor};

use crate::algo::critic::{Critic, CriticInput, CriticSpec, Piece, assemble};
use crate::algo::learner::{Product, backward_products, forward_products};
use crate::algo::saved::Saved;
use crate::nets::Mlp;
use crate::rng::Pcg64;

/// A group's MLP critics: `nets` is one shared network or one per member.
#[derive(Module, Debug)]
pub struct Critics {
    pub nets: Vec<Mlp>,
    /// Which columns each member reads, and how the networks serve the members.
    #[module(skip)]
    view: Arc<View>,
}

/// What the networks of [`Critics`] read.
#[derive(Debug, PartialEq)]
struct View {
    /// One network for every member, reading the member's index (else one each).
    shared: bool,
    /// One network and one value per sample for the whole group, no index (`team_critic`).
    joint: bool,
    /// The row with every member's action fresh (a joint critic's actor step).
    all_fresh: Vec<Piece>,
    /// Per member: its columns of the joint row.
    inputs: Vec<CriticInput>,
    /// Per member: where its own action starts in the joint row (its fresh action's columns).
    own_action: Vec<usize>,
    /// A member's action width.
    act: usize,
    /// The members, in agent order.
    members: Vec<usize>,
}

impl View {
    /// Agent j's position among the members, if it is one.
    fn member(&self, j: usize) -> Option<usize> {
        self.members.iter().position(|&g| g == j)
    }
}

impl Critics {
    fn m(&self) -> usize {
        self.view.inputs.len()
    }

    /// Q of each member's row `rows[k]` (`same`: one row for all), stacked `[m·b, 1]`.
    fn each(&self, rows: Vec<Tensor<2>>, same: bool) -> Tensor<2> {
        let m = self.m();
        match self.nets.as_slice() {
            // one value per row for the whole group: once for all members, or each one's row
            [team] if self.view.joint => {
                let qs: Vec<Tensor<2>> = rows.into_iter().map(|r| team.forward(r)).collect();
                if same {
                    let q = qs.into_iter().next().expect("a row");
                    Tensor::cat(vec![q; m], 0)
                } else {
                    Tensor::cat(qs, 0)
                }
            }
            [shared] if self.view.shared && same => {
                shared.forward_indexed_same(rows.into_iter().next().expect("a row"), m)
            }
            [shared] if self.view.shared => shared.forward_indexed(rows),
            // one member's own network: its Q as it is
            [own] => own.forward(rows.into_iter().next().expect("a row")),
            nets => {
                let one = (same && rows.len() == 1).then(|| rows[0].clone());
                let qs = nets
                    .iter()
                    .enumerate()
                    .map(|(k, q)| q.forward(one.clone().unwrap_or_else(|| rows[k].clone())));
                Tensor::cat(qs.collect(), 0)
            }
        }
    }

    /// The products of one MLP critic of layer widths `critic` on `rows` rows in an update:
    /// its target's forward, its forward and gradients (weights, hidden inputs), and as the
    /// frozen critic of the actor step its forward and its input gradients down to the actions.
    fn own_products(rows: usize, critic: &[usize]) -> Vec<Product> {
        let mut p = forward_products(rows, critic);
        p.extend(forward_products(rows, critic));
        p.extend(backward_products(rows, critic, true, 1));
        p.extend(forward_products(rows, critic));
        p.extend(backward_products(rows, critic, false, 0));
        p
    }
}

impl Critic for Critics {
    /// `n` networks of `[width, hidden, hidden, 1]` drawn in member order: one shared (reading
    /// the index) or one per member.
    fn new(spec: &CriticSpec<'_>, rng: &mut Pcg64, device: &Device) -> Self {
        let (l, g, h) = (spec.layout, spec.group, spec.hidden);
        let inputs: Vec<CriticInput> = g
            .members
            .iter()
            .map(|&j| CriticInput::of(spec.centralised, l, j))
            .collect();
        let joint = spec.joint();
        let shared = spec.shared && g.indexed() && !joint;
        let (n, width) = if shared {
            (1, inputs[0].width + g.m())
        } else if joint {
            (1, inputs[0].width)
        } else {
            (g.m(), inputs[0].width)
        };
        let all_fresh = CriticInput::fresh_pieces(l, &|j| g.member(j).is_some());
        let nets = (0..n).map(|_| Mlp::new(&[width, h, h, 1], rng, device));
        let own_action = g.members.iter().map(|&j| l.total_obs + l.act_offsets[j]);
        Self {
            nets: nets.collect(),
            view: Arc::new(View {
                shared,
                joint,
                all_fresh,
                inputs,
                own_action: own_action.collect(),
                act: l.act_dims[g.members[0]],
                members: g.members.clone(),
            }),
        }
    }

    fn reads(&self) -> Vec<usize> {
        self.view.inputs[0].target_agents()
    }

    fn target(
        &self,
        next: &Tensor<2>,
        action: &dyn Fn(usize, usize) -> Tensor<2>,
        same: bool,
    ) -> Tensor<2> {
        let row = |k: usize| assemble(&self.view.inputs[k].target, next, |j| action(k, j));
        let rows = if same {
            vec![row(0)]
        } else {
            (0..self.m()).map(row).collect()
        };
        self.each(rows, same)
    }

    fn replay(&self, x: &Tensor<2>) -> Tensor<2> {
        let row = assemble(&self.view.inputs[0].replay, x, |_| {
            unreachable!("replay pieces only")
        });
        self.each(vec![row], true)
    }

    fn fresh(&self, x: &Tensor<2>, fresh: Vec<Tensor<2>>) -> Tensor<2> {
        match self.nets.as_slice() {
            // the shared critic: member k's action columns of the replay row replaced
            [shared] if self.view.shared => {
                let cols = self.view.own_action.iter().copied();
                shared.forward_indexed_replacing(x.clone(), cols.zip(fresh).collect())
            }
            _ => {
                let rows = fresh
                    .into_iter()
                    .enumerate()
                    .map(|(k, a)| assemble(&self.view.inputs[k].actor, x, |_| a.clone()));
                self.each(rows.collect(), false)
            }
        }
    }

    fn joint(&self) -> bool {
        self.view.joint
    }

    fn fresh_all(&self, x: &Tensor<2>, fresh: Vec<Tensor<2>>) -> Tensor<2> {
        let row = assemble(&self.view.all_fresh, x, |j| {
            let k = self.view.member(j).expect("a member's action");
            fresh[k].clone()
        });
        self.each(vec![row], true)
    }

    fn networks(&self) -> usize {
        self.nets.len()
    }

    fn polyak_from(self, online: &Self, tau: f64) -> Self {
        let nets = self.nets.into_iter().zip(&online.nets);
        Self {
            nets: nets.map(|(t, o)| t.polyak_from(o, tau)).collect(),
            view: self.view,
        }
    }

    fn grad_sq_norm(&self, grads: &GradientsParams) -> Tensor<1> {
        match self.nets.as_slice() {
            [one] => one.grad_sq_norm(grads),
            nets => Tensor::cat(nets.iter().map(|n| n.grad_sq_norm(grads)).collect(), 0).sum(),
        }
    }

    fn param_sum(&self) -> Tensor<1> {
        match self.nets.as_slice() {
            [one] => one.param_sum(),
            nets => Tensor::cat(nets.iter().map(|n| n.param_sum()).collect(), 0).sum(),
        }
    }

    /// Per member's own network: its critic's products on b rows (target forward, forward and
    /// gradients, the frozen critic's forward and input gradients). The shared one on the
    /// group's m·b rows: a replay row's first-layer product once per sample; the index's
    /// product (`[m·b, m] × [m, h]`) only in the online network, whose W_e takes a gradient.
    fn products(&self, b: usize) -> Vec<Product> {
        let shared = match self.nets.as_slice() {
            [shared] if self.view.shared => shared,
            nets => {
                let each = nets.iter().map(|c| Self::own_products(b, &c.widths()));
                return each.flatten().collect();
            }
        };
        let m = self.m();
        let mb = m * b;
        let widths = shared.widths();
        let (width, h) = (widths[0] - m, widths[1]);
        let act = self.view.act;
        let hidden = |out: usize| [(mb, h, h), (mb, h, out)];
        let hidden_bwd = |out: usize| [(h, mb, h), (h, mb, out), (mb, h, h), (mb, out, h)];
        let mut p = vec![(b, width, h)];
        // target Q; the critic's forward and gradients; the frozen critic with each member's
        // fresh action and its input gradients down to the actions
        p.extend(hidden(1));
        p.extend([(b, width, h), (mb, m, h)]);
        p.extend(hidden(1));
        p.extend([(width, b, h), (m, mb, h)]);
        p.extend(hidden_bwd(1));
        p.push((b, width, h));
        p.extend((0..m).map(|_| (b, act, h)));
        p.extend(hidden(1));
        p.extend([(mb, 1, h), (mb, h, h)]);
        p.extend((0..m).map(|_| (b, h, act)));
        p
    }
}

/// A member's own critic (m = 1, unshared) saves as its network, an `Mlp` file, as a MADDPG
/// agent's critic always has, and reads as that `Mlp`; a group's as the `Critics` module
/// (`nets.k…`).
impl Saved for Critics {
    fn save_to(&self, path: &Path) -> Result<(), RecordError> {
        match self.nets.as_slice() {
            [own] if !self.view.shared => own.save_to(path),
            _ => Module::save_file(self.clone(), path),
        }
    }
    fn load_from(&mut self, path: &Path) -> Result<(), RecordError> {
        match self.nets.as_mut_slice() {
            [own] if !self.view.shared => own.load_from(path),
            _ => {
                *self = Module::try_load_file(self.clone(), path)?;
                Ok(())
            }
        }
    }
    fn flat_params(&self) -> Vec<f32> {
        crate::algo::saved::flat_module(self)
    }
    fn as_any(&self) -> &dyn std::any::Any {
        match self.nets.as_slice() {
            [own] if !self.view.shared => own,
            _ => self,
        }
    }
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        if self.nets.len() == 1 && !self.view.shared {
            return &mut self.nets[0];
        }
        self
    }
}
