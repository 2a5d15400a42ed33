//! A critic is a part a learner is given: [`Critic`] is what MADDPG, MATD3 and MASAC ask of
//! one (Q of each of a group's members on the target, replay and fresh-action rows; its
//! soft update and its checks), so that a new critic kind is one module that every
//! centralised learner can use. [`crate::algo::mlp_critic`] is the MLP on the joint row.
//!
//! The rows a critic reads are cut from the joint replay row `[o_0..o_{N−1} | a_0..a_{N−1}]`
//! ([`CriticInput`]: centralised, all of them; local, DDPG: the agent's own observation and
//! action), as the pieces each of an update's three critic inputs is assembled from. Fixed per
//! agent at start-up from its learner's kind, so no update branches on the algorithm.

use std::ops::Range;

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor};

use crate::algo::group::Group;
use crate::algo::learner::{NewAgent, Product};
use crate::algo::saved::Saved;
use crate::data::buffer::Layout;
use crate::rng::Pcg64;

/// What a critic kind is built from: the group it serves and the columns each member reads.
pub struct CriticSpec<'a> {
    pub layout: &'a Layout,
    pub group: &'a Group,
    /// Its rows read every agent's observation and action (else the member's own: DDPG).
    pub centralised: bool,
    /// The members share one critic (`share_params = "all"`, m > 1), else one each.
    pub shared: bool,
    /// One value per sample for the whole group (`team_critic`, with `shared`).
    pub joint: bool,
    /// Hidden width.
    pub hidden: usize,
    /// The agents of the learner's team (the others are its opponents).
    pub team: &'a [usize],
    /// The scenario's homogeneous groups (every agent in one).
    pub groups: &'a [Vec<usize>],
    /// PIC's settings.
    pub pic: &'a crate::algo::settings::PicConfig,
}

impl<'a> CriticSpec<'a> {
    /// The critic of a learner for `a.members` (as `group`), reading every agent's columns when
    /// `centralised`: shared with `share_params = "all"`, joint with `team_critic`.
    pub fn of(a: &NewAgent<'a>, group: &'a Group, centralised: bool) -> Self {
        Self {
            layout: a.layout,
            group,
            centralised,
            shared: a.share == crate::algo::settings::ShareParams::All,
            joint: a.cfg.team_critic,
            hidden: a.cfg.hidden,
            team: a.team,
            groups: a.groups,
            pic: &a.cfg.pic,
        }
    }

    /// One critic value per sample serves the whole group.
    pub fn joint(&self) -> bool {
        self.joint && self.shared && self.group.indexed()
    }
}

/// The critics of a group of m members: Q_k of each member k, one network shared by the
/// group or one each (m = 1: the agent's own). Every Q comes back stacked `[m·b, 1]`, member
/// k's b rows at k·b.
///
/// The three rows an update reads: the target's (next observations, every agent's next
/// action), the replay's (the minibatch row as stored) and the actor step's (the replay row
/// with member k's own action fresh).
pub trait Critic: Module + Saved + Clone + std::fmt::Debug + Send + Sync + 'static {
    /// Fresh networks for `spec`, drawn from `rng` (on `device`: online or target).
    fn new(spec: &CriticSpec<'_>, rng: &mut Pcg64, device: &Device) -> Self;

    /// The agents whose actions its rows read (the target actions an update must compute).
    fn reads(&self) -> Vec<usize>;

    /// `Q'_k(o', a')` of every member k: `action(k, j)` is agent j's next action in member
    /// k's row; `same` says it does not depend on k (one row for all members).
    fn target(
        &self,
        next: &Tensor<2>,
        action: &dyn Fn(usize, usize) -> Tensor<2>,
        same: bool,
    ) -> Tensor<2>;

    /// `Q_k(o, a)` of every member on the replay rows `x`.
    fn replay(&self, x: &Tensor<2>) -> Tensor<2>;

    /// `Q_k(o, a_{..â_k..})`: member k's row is `x` with its own action replaced by
    /// `fresh[k]` (`[b, act]`).
    fn fresh(&self, x: &Tensor<2>, fresh: Vec<Tensor<2>>) -> Tensor<2>;

    /// Whether it is one value per sample for the whole group (`team_critic`): its Q_k are
    /// one Q, and its actor step values the group's joint fresh action ([`Critic::fresh_all`]).
    fn joint(&self) -> bool {
        false
    }

    /// `Q(o, â_0..â_{m−1})` stacked m times: every member's action replaced by its fresh one
    /// in one row (a joint critic's actor step).
    fn fresh_all(&self, x: &Tensor<2>, fresh: Vec<Tensor<2>>) -> Tensor<2>;

    /// Its networks (one per member: its loss is the sum of theirs).
    fn networks(&self) -> usize;

    /// `θ' ← (1 − τ)θ' + τθ` towards `online`, parameter ids kept.
    fn polyak_from(self, online: &Self, tau: f64) -> Self;

    /// The squared global norm of its gradients in `grads`, `[1]`.
    fn grad_sq_norm(&self, grads: &GradientsParams) -> Tensor<1>;

    /// The sum of its parameters, `[1]` (finite exactly when every one is).
    fn param_sum(&self) -> Tensor<1>;

    /// The matrix products of one update on `batch` rows: the target's forward, the replay
    /// forward and its gradients, the actor step's forward and input gradients.
    fn products(&self, batch: usize) -> Vec<Product>;
}

/// A piece of a critic's input row.
#[derive(Clone, Debug, PartialEq)]
pub enum Piece {
    /// Columns of the replay row `[obs | act]` (next observations for the target).
    Replay(Range<usize>),
    /// Agent j's action (a target action for the target critic; the replay one otherwise).
    Action(usize),
}

/// The columns agent i's critic reads, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct CriticInput {
    /// Columns the critic reads.
    pub width: usize,
    /// The target critic's input: next observations, every action a fresh target action.
    pub(crate) target: Vec<Piece>,
    /// The online critic's input: replay columns only.
    pub(crate) replay: Vec<Piece>,
    /// The actor step's input: agent i's action fresh, everything else from the replay.
    pub(crate) actor: Vec<Piece>,
}

impl CriticInput {
    /// Agent i's critic input: every agent's observation and action when `centralised`,
    /// otherwise its own.
    pub fn of(centralised: bool, layout: &Layout, i: usize) -> Self {
        let (obs, actions): (Range<usize>, Vec<usize>) = if centralised {
            (0..layout.total_obs, (0..layout.n_agents()).collect())
        } else {
            let o = layout.obs_offsets[i];
            (o..o + layout.obs_dims[i], vec![i])
        };
        let pieces = |fresh: &dyn Fn(usize) -> bool| pieces(&obs, &actions, layout, fresh);
        Self {
            width: obs.len() + actions.iter().map(|&j| layout.act_dims[j]).sum::<usize>(),
            target: pieces(&|_| true),
            replay: pieces(&|_| false),
            actor: pieces(&|j| j == i),
        }
    }

    /// A centralised critic's row with the actions of the agents `fresh(j)` left to the
    /// caller, every other column the replay's (the actor step of a joint critic: every
    /// member's action fresh).
    pub(crate) fn fresh_pieces(layout: &Layout, fresh: &dyn Fn(usize) -> bool) -> Vec<Piece> {
        let actions: Vec<usize> = (0..layout.n_agents()).collect();
        pieces(&(0..layout.total_obs), &actions, layout, fresh)
    }

    /// The agents whose target actions the target critic reads.
    pub fn target_agents(&self) -> Vec<usize> {
        self.target
            .iter()
            .filter_map(|p| match p {
                Piece::Action(j) => Some(*j),
                Piece::Replay(_) => None,
            })
            .collect()
    }
}

/// The pieces of a critic row reading columns `obs` and the `actions` of those agents: the
/// actions of agents `fresh(j)` are left to the caller, the other columns are replay slices,
/// neighbours merged into one.
fn pieces(
    obs: &Range<usize>,
    actions: &[usize],
    layout: &Layout,
    fresh: &dyn Fn(usize) -> bool,
) -> Vec<Piece> {
    let mut out = vec![Piece::Replay(obs.clone())];
    for &j in actions {
        if fresh(j) {
            out.push(Piece::Action(j));
            continue;
        }
        let o = layout.total_obs + layout.act_offsets[j];
        let cols = o..o + layout.act_dims[j];
        match out.last_mut() {
            Some(Piece::Replay(last)) if last.end == cols.start => last.end = cols.end,
            _ => out.push(Piece::Replay(cols)),
        }
    }
    out
}

/// Concatenate the pieces of a critic input along the last dimension: replay columns sliced
/// from `x`, actions from `action(j)`. One piece spanning all of `x` is `x` itself.
pub(crate) fn assemble<const D: usize>(
    pieces: &[Piece],
    x: &Tensor<D>,
    mut action: impl FnMut(usize) -> Tensor<D>,
) -> Tensor<D> {
    let w = x.dims()[D - 1];
    if let [Piece::Replay(r)] = pieces
        && *r == (0..w)
    {
        return x.clone();
    }
    let parts = pieces
        .iter()
        .map(|p| match p {
            Piece::Replay(r) => x.clone().narrow(D - 1, r.start, r.len()),
            Piece::Action(j) => action(*j),
        })
        .collect();
    Tensor::cat(parts, D - 1)
}
