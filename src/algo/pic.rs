//! PIC, the permutation-invariant critic (Liu, Yeh, Schwing, "PIC: Permutation Invariant
//! Critic for Multi-Agent Deep Reinforcement Learning", CoRL 2019; its code `IouJenLiu/PIC`,
//! `maddpg/models/graph_net.py`): Q over a graph with one node per agent, the same for any
//! order of interchangeable agents.
//!
//! A node's features are its agent's observation and action (each zero-padded to the widest of
//! the env), with, where the env's agents are of several homogeneous groups, its group's learned
//! embedding (PIC's `gcn_max_hetero`, 2 numbers a group), and for a member's own Q a flag that
//! marks the member's node (PIC's `use_agent_id`: per-agent rewards stay each agent's own). The
//! graph is fully connected without self loops; layer l of width w maps every node's features
//! h (N nodes):
//!
//! ```text
//! h′_i = [ relu( Σ_{j≠i} (h_j·W + b) / N ) + relu( h_i·U + c ) ] / N          (A = (1 − I)/N)
//! pooled = max_i h_i (or mean_i) over the learner's team's nodes ⊕ over the opponents' nodes
//! Q = pooled·V + v                                   (V, v initialised ×0.1, as PIC's head)
//! ```
//!
//! Permuting interchangeable agents permutes the nodes and leaves every pooled feature the same
//! set of values: Q is invariant. Not bit for bit: the neighbours' sum adds the same values in
//! another order, so Q moves by float32 rounding (≈ 1e-7 relative; tested), with either pooling.
//!
//! A joint critic (`team_critic`: one team reward) marks no node and evaluates one graph per
//! sample for the whole group; otherwise member k's Q_k is one graph per sample with node k
//! marked, the m members' graphs batched into one pass.

use std::sync::Arc;

use burn::module::{Module, Param, ParamId};
use burn::nn::Linear;
use burn::optim::GradientsParams;
use burn::tensor::activation::relu;
use burn::tensor::{Device, Tensor, TensorData};
use rand::RngCore;

use crate::algo::critic::{Critic, CriticSpec};
use crate::algo::learner::Product;
use crate::algo::settings::Pool;
use crate::data::buffer::Layout;
use crate::nets::{
    glorot_linear, glorot_linear_scaled, linear_grad_sq, linear_sums, normal_noise, polyak_linear,
    upload, with_id,
};
use crate::rng::Pcg64;

/// Width of a group's embedding (PIC's `group_emb_dim`).
const EMBEDDING: usize = 2;
/// PIC scales its head's initial weights by this (its bias too; ours starts at zero).
const HEAD_SCALE: f64 = 0.1;

/// One PIC network: its graph layers, head and group embeddings.
#[derive(Module, Debug)]
pub struct PicNet {
    /// Per layer: the neighbours' map `W, b` and the node's own `U, c`.
    pub neighbours: Vec<Linear>,
    pub own: Vec<Linear>,
    /// Pooled features → Q.
    pub head: Linear,
    /// The groups' embeddings `[groups, 2]` (none with one group).
    pub embedding: Option<Param<Tensor<2>>>,
}

impl PicNet {
    fn new(v: &View, rng: &mut Pcg64, device: &Device) -> Self {
        let w = v.width;
        let (mut neighbours, mut own) = (Vec::new(), Vec::new());
        let mut input = v.node_width();
        for _ in 0..v.layers {
            neighbours.push(glorot_linear(input, w, rng, device));
            own.push(glorot_linear(input, w, rng, device));
            input = w;
        }
        let pooled = if v.opponents() > 0 { 2 * w } else { w };
        let head = glorot_linear_scaled(pooled, 1, Some(HEAD_SCALE), rng, device);
        let embedding = (v.groups > 1).then(|| {
            let id = ParamId::from(rng.clone().next_u64() ^ 0x4550_4943_454d_4245);
            let mut e = vec![0.0f32; v.groups * EMBEDDING];
            normal_noise(rng, &mut e);
            let t = Tensor::from_data(TensorData::new(e, [v.groups, EMBEDDING]), device);
            with_id(Param::from_tensor(t), id)
        });
        Self {
            neighbours,
            own,
            head,
            embedding,
        }
    }

    /// Q of every graph of `nodes` (`[B, N, node width]`, the embeddings not yet appended):
    /// `[B, 1]`. Every layer runs on the `[B·N, ·]` node rows as one product.
    fn forward(&self, nodes: Tensor<3>, v: &View) -> Tensor<2> {
        let [bsz, n, d] = nodes.dims();
        let rows = bsz * n;
        let mut h = nodes.reshape([rows, d]);
        if let Some(e) = &self.embedding {
            let kinds = upload(v.kind_one_hot.clone(), n, v.groups, &h.device());
            let e = kinds.matmul(e.val()).unsqueeze_dim::<3>(0);
            let e = e.expand([bsz, n, EMBEDDING]).reshape([rows, EMBEDDING]);
            h = Tensor::cat(vec![h, e], 1);
        }
        let scale = 1.0 / n as f64;
        for (w, u) in self.neighbours.iter().zip(&self.own) {
            let f = w.forward(h.clone());
            let width = f.dims()[1];
            // Σ_{j≠i} f_j: the sum over the graph's nodes less the node's own
            let f3 = f.reshape([bsz, n, width]);
            let others = f3.clone().sum_dim(1).sub(f3).mul_scalar(scale);
            let others = others.reshape([rows, width]);
            h = relu(others).add(relu(u.forward(h))).mul_scalar(scale);
        }
        let width = h.dims()[1];
        let h = h.reshape([bsz, n, width]);
        let pool = |t: Tensor<3>| -> Tensor<2> {
            match v.pool {
                // over the last axis: flex's contiguous path (at 1024 x 30 x 128, one thread:
                // 10.3 ms against 15.7 for the middle axis, 19.1 against 28.9 with the
                // gradient); the same values and the same first index on ties, so the same
                // gradients bit for bit
                Pool::Max => t.swap_dims(1, 2).max_dim(2).reshape([bsz, width]),
                Pool::Mean => t.mean_dim(1).reshape([bsz, width]),
            }
        };
        let (mine, theirs) = (v.team.len(), v.opponents());
        let team = pool(h.clone().narrow(1, 0, mine));
        let pooled = if theirs > 0 {
            Tensor::cat(vec![team, pool(h.narrow(1, mine, theirs))], 1)
        } else {
            team
        };
        self.head.forward(pooled)
    }

    fn polyak_from(self, online: &PicNet, tau: f64) -> PicNet {
        let mix = |t: Vec<Linear>, o: &[Linear]| -> Vec<Linear> {
            t.into_iter()
                .zip(o)
                .map(|(t, o)| polyak_linear(t, o, tau))
                .collect()
        };
        let embedding = match (self.embedding, &online.embedding) {
            (Some(t), Some(o)) => {
                let ov = o.val().inner();
                Some(t.map(|t| t.mul_scalar(1.0 - tau).add(ov.mul_scalar(tau))))
            }
            (t, _) => t,
        };
        PicNet {
            neighbours: mix(self.neighbours, &online.neighbours),
            own: mix(self.own, &online.own),
            head: polyak_linear(self.head, &online.head, tau),
            embedding,
        }
    }

    fn linears(&self) -> impl Iterator<Item = &Linear> {
        self.neighbours
            .iter()
            .chain(&self.own)
            .chain(std::iter::once(&self.head))
    }
}

/// Which agents a PIC critic's nodes are, and how they read the joint row.
#[derive(Debug, PartialEq)]
struct View {
    /// The nodes' agents: the learner's team first, then its opponents, each in agent order.
    nodes: Vec<usize>,
    /// The learner's team's agents (the first nodes).
    team: Vec<usize>,
    /// The group members whose Q it gives, and each one's node.
    members: Vec<usize>,
    member_node: Vec<usize>,
    /// Every node's padded observation and action widths.
    obs_width: usize,
    act_width: usize,
    /// Each node's group as one-hot rows `[N, groups]`, and how many groups.
    kind_one_hot: Vec<f32>,
    groups: usize,
    /// A member's node is marked (its own Q); false: one value for the group.
    marked: bool,
    /// One network serves every member (else one each).
    shared: bool,
    layers: usize,
    width: usize,
    pool: Pool,
    obs_offsets: Vec<usize>,
    obs_dims: Vec<usize>,
    act_offsets: Vec<usize>,
    act_dims: Vec<usize>,
    total_obs: usize,
    /// Every agent of one observation and one action width, the nodes in agent order: the
    /// nodes are the joint row reshaped.
    uniform: bool,
}

impl View {
    fn of(spec: &CriticSpec<'_>) -> Self {
        let l: &Layout = spec.layout;
        let n = l.n_agents();
        let mut nodes: Vec<usize> = spec.team.to_vec();
        nodes.extend((0..n).filter(|j| !spec.team.contains(j)));
        let kind_of = |j: usize| {
            let g = spec.groups.iter().position(|g| g.contains(&j));
            g.expect("every agent is in a group")
        };
        let groups = spec.groups.len();
        let mut kind_one_hot = vec![0.0f32; n * groups];
        for (node, &j) in nodes.iter().enumerate() {
            kind_one_hot[node * groups + kind_of(j)] = 1.0;
        }
        let members = spec.group.members.clone();
        let member_node = members
            .iter()
            .map(|m| nodes.iter().position(|j| j == m).expect("a member's node"))
            .collect();
        let joint = spec.joint();
        let same = |d: &[usize]| d.iter().all(|&x| x == d[0]);
        let in_order = nodes.iter().enumerate().all(|(k, &j)| k == j);
        let uniform = same(&l.obs_dims) && same(&l.act_dims) && in_order;
        Self {
            uniform,
            team: spec.team.to_vec(),
            members,
            member_node,
            obs_width: *l.obs_dims.iter().max().expect("agents"),
            act_width: *l.act_dims.iter().max().expect("agents"),
            kind_one_hot,
            groups,
            marked: !joint,
            shared: spec.shared && spec.group.indexed(),
            layers: spec.pic.layers,
            width: spec.pic.width,
            pool: spec.pic.pool,
            obs_offsets: l.obs_offsets.clone(),
            obs_dims: l.obs_dims.clone(),
            act_offsets: l.act_offsets.clone(),
            act_dims: l.act_dims.clone(),
            total_obs: l.total_obs,
            nodes,
        }
    }

    fn opponents(&self) -> usize {
        self.nodes.len() - self.team.len()
    }

    /// A node's features before its group embedding: observation, action, the self flag.
    fn node_width(&self) -> usize {
        self.obs_width + self.act_width + usize::from(self.marked) + self.embedding_width()
    }

    fn embedding_width(&self) -> usize {
        if self.groups > 1 { EMBEDDING } else { 0 }
    }

    fn m(&self) -> usize {
        self.members.len()
    }

    /// The nodes `[b, N, obs + act]` of observation rows `obs` (`[b, total_obs]`) and agent
    /// j's action `act(j)` (`[b, act_j]`), each zero-padded to the widest.
    fn nodes(&self, obs: &Tensor<2>, act: &dyn Fn(usize) -> Tensor<2>) -> Tensor<3> {
        if self.uniform {
            // one observation width, one action width, the nodes in agent order: the
            // observations are the row's first columns as they are
            let (b, n) = (obs.dims()[0], self.nodes.len());
            let o = obs.clone().reshape([b, n, self.obs_width]);
            let a = Tensor::stack(self.nodes.iter().map(|&j| act(j)).collect(), 1);
            return Tensor::cat(vec![o, a], 2);
        }
        let b = obs.dims()[0];
        let pad = |t: Tensor<2>, w: usize| -> Tensor<2> {
            let have = t.dims()[1];
            if have == w {
                return t;
            }
            let z = Tensor::zeros([b, w - have], &t.device());
            Tensor::cat(vec![t, z], 1)
        };
        let rows: Vec<Tensor<3>> = self
            .nodes
            .iter()
            .map(|&j| {
                let o = obs.clone().narrow(1, self.obs_offsets[j], self.obs_dims[j]);
                let a = act(j);
                let row = Tensor::cat(vec![pad(o, self.obs_width), pad(a, self.act_width)], 1);
                row.unsqueeze_dim::<3>(1)
            })
            .collect();
        Tensor::cat(rows, 1)
    }

    /// The nodes of the replay rows `x` as they are.
    fn replay_nodes(&self, x: &Tensor<2>) -> Tensor<3> {
        let obs = x.clone().narrow(1, 0, self.total_obs);
        if self.uniform {
            let (b, n) = (x.dims()[0], self.nodes.len());
            let o = obs.reshape([b, n, self.obs_width]);
            let acts = x.clone().narrow(1, self.total_obs, n * self.act_width);
            return Tensor::cat(vec![o, acts.reshape([b, n, self.act_width])], 2);
        }
        self.nodes(&obs, &|j| self.replay_act(x, j))
    }

    /// The self flags `[m·b, N, 1]`: block k marks member k's node.
    fn flags(&self, b: usize, device: &Device) -> Tensor<3> {
        let (m, n) = (self.m(), self.nodes.len());
        let mut f = vec![0.0f32; m * b * n];
        for k in 0..m {
            for r in 0..b {
                f[(k * b + r) * n + self.member_node[k]] = 1.0;
            }
        }
        Tensor::from_data(TensorData::new(f, [m * b, n, 1]), device)
    }

    /// The replay row's agent j's action.
    fn replay_act(&self, x: &Tensor<2>, j: usize) -> Tensor<2> {
        x.clone()
            .narrow(1, self.total_obs + self.act_offsets[j], self.act_dims[j])
    }
}

/// A group's PIC critics: one network shared by the members, or one each.
#[derive(Module, Debug)]
pub struct PicCritics {
    pub nets: Vec<PicNet>,
    #[module(skip)]
    view: Arc<View>,
}

impl PicCritics {
    /// Q of every member from each member's nodes (`same`: one set of nodes for all):
    /// `[m·b, 1]`. A joint critic's one value is stacked m times.
    fn q(&self, nodes: Vec<Tensor<3>>, same: bool) -> Tensor<2> {
        let v = &*self.view;
        let m = v.m();
        if !v.marked {
            // one value per graph for the whole group
            let net = &self.nets[0];
            let qs: Vec<Tensor<2>> = nodes.into_iter().map(|n| net.forward(n, v)).collect();
            return if same {
                let q = qs.into_iter().next().expect("nodes");
                Tensor::cat(vec![q; m], 0)
            } else {
                Tensor::cat(qs, 0)
            };
        }
        let b = nodes[0].dims()[0];
        let all = if same {
            Tensor::cat(vec![nodes[0].clone(); m], 0)
        } else {
            Tensor::cat(nodes, 0)
        };
        let flags = v.flags(b, &all.device());
        let marked = Tensor::cat(vec![all, flags], 2);
        match self.nets.as_slice() {
            [net] => net.forward(marked, v),
            nets => {
                // member k's own network on its block
                let blocks = nets
                    .iter()
                    .enumerate()
                    .map(|(k, net)| net.forward(marked.clone().narrow(0, k * b, b), v));
                Tensor::cat(blocks.collect(), 0)
            }
        }
    }
}

impl Critic for PicCritics {
    /// One network (shared, or joint) or one per member, each drawn in member order.
    fn new(spec: &CriticSpec<'_>, rng: &mut Pcg64, device: &Device) -> Self {
        let view = View::of(spec);
        let n = if view.shared || !view.marked {
            1
        } else {
            view.m()
        };
        Self {
            nets: (0..n).map(|_| PicNet::new(&view, rng, device)).collect(),
            view: Arc::new(view),
        }
    }

    /// Every agent's action: a node per agent.
    fn reads(&self) -> Vec<usize> {
        let mut all = self.view.nodes.clone();
        all.sort_unstable();
        all
    }

    fn target(
        &self,
        next: &Tensor<2>,
        action: &dyn Fn(usize, usize) -> Tensor<2>,
        same: bool,
    ) -> Tensor<2> {
        let v = &*self.view;
        let nodes = if same {
            vec![v.nodes(next, &|j| action(0, j))]
        } else {
            (0..v.m())
                .map(|k| v.nodes(next, &|j| action(k, j)))
                .collect()
        };
        self.q(nodes, same)
    }

    fn replay(&self, x: &Tensor<2>) -> Tensor<2> {
        self.q(vec![self.view.replay_nodes(x)], true)
    }

    fn fresh(&self, x: &Tensor<2>, fresh: Vec<Tensor<2>>) -> Tensor<2> {
        let v = &*self.view;
        let obs = x.clone().narrow(1, 0, v.total_obs);
        let nodes = (0..v.m())
            .map(|k| {
                v.nodes(&obs, &|j| {
                    if j == v.members[k] {
                        fresh[k].clone()
                    } else {
                        v.replay_act(x, j)
                    }
                })
            })
            .collect();
        self.q(nodes, false)
    }

    fn joint(&self) -> bool {
        !self.view.marked && self.view.m() > 1
    }

    fn fresh_all(&self, x: &Tensor<2>, fresh: Vec<Tensor<2>>) -> Tensor<2> {
        let v = &*self.view;
        let obs = x.clone().narrow(1, 0, v.total_obs);
        let nodes = v.nodes(&obs, &|j| match v.members.iter().position(|&m| m == j) {
            Some(k) => fresh[k].clone(),
            None => v.replay_act(x, j),
        });
        self.q(vec![nodes], true)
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
        let mut parts = Vec::new();
        for net in &self.nets {
            for l in net.linears() {
                linear_grad_sq(l, grads, &mut parts);
            }
            if let Some(g) = net.embedding.as_ref().and_then(|e| grads.get::<2>(e.id)) {
                parts.push(g.square().sum());
            }
        }
        Tensor::cat(parts, 0).sum()
    }

    fn param_sum(&self) -> Tensor<1> {
        let mut parts = Vec::new();
        for net in &self.nets {
            for l in net.linears() {
                linear_sums(l, &mut parts);
            }
            if let Some(e) = &net.embedding {
                parts.push(e.val().inner().sum());
            }
        }
        Tensor::cat(parts, 0).sum()
    }

    /// On the graphs' node rows (b·N per evaluation; m evaluations unless joint): the target's
    /// forward, the replay forward and its gradients, the actor step's forward and its input
    /// gradients down to the actions; every layer's two maps, the head on the pooled rows.
    fn products(&self, b: usize) -> Vec<Product> {
        let v = &*self.view;
        let evals = if v.marked { v.m() } else { 1 };
        let (rows, pooled_rows) = (evals * b * v.nodes.len(), evals * b);
        let mut widths = vec![v.node_width()];
        widths.extend(std::iter::repeat_n(v.width, v.layers));
        let pooled = if v.opponents() > 0 {
            2 * v.width
        } else {
            v.width
        };
        let forward = |p: &mut Vec<Product>| {
            for w in widths.windows(2) {
                p.extend([(rows, w[0], w[1]), (rows, w[0], w[1])]);
            }
            p.push((pooled_rows, pooled, 1));
        };
        let backward = |p: &mut Vec<Product>, weights: bool| {
            for w in widths.windows(2) {
                if weights {
                    p.extend([(w[0], rows, w[1]), (w[0], rows, w[1])]);
                }
                p.extend([(rows, w[1], w[0]), (rows, w[1], w[0])]);
            }
            p.push((pooled_rows, 1, pooled));
        };
        let mut p = Vec::new();
        forward(&mut p);
        forward(&mut p);
        backward(&mut p, true);
        forward(&mut p);
        backward(&mut p, false);
        p
    }
}

// PIC's critics save as their module (`nets.k…`).
crate::saved_module!(PicCritics);
