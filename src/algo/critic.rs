//! Which columns of the joint replay row `[o_0..o_{N−1} | a_0..a_{N−1}]` an agent's critic
//! reads (centralised: all of them; local, DDPG: its own observation and action), as the
//! pieces each of an update's three critic inputs is assembled from. Fixed per agent at
//! start-up from its learner's kind, so no update branches on the algorithm.

use std::ops::Range;

use burn::tensor::Tensor;

use crate::data::buffer::Layout;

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
