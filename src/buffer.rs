//! Replay buffer of joint transitions: preallocated struct-of-arrays f32 storage, ring
//! overwrite, uniform sampling with replacement, and a gather that writes a minibatch straight
//! into the critic's input layout `[obs_0 … obs_{N−1} | act_0 … act_{N−1}]` (`mpe-spec.md` §7.2).

use crate::env::EnvSpec;
use crate::rng::Pcg64;

/// Block layout of one joint transition.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    pub obs_dims: Vec<usize>,
    pub act_dims: Vec<usize>,
    pub obs_offsets: Vec<usize>,
    pub act_offsets: Vec<usize>,
    pub total_obs: usize,
    pub total_act: usize,
}

impl Layout {
    pub fn new(spec: &EnvSpec) -> Self {
        Self {
            obs_dims: spec.obs_dims.clone(),
            act_dims: spec.act_dims.clone(),
            obs_offsets: spec.obs_offsets.clone(),
            act_offsets: spec.act_offsets.clone(),
            total_obs: spec.total_obs(),
            total_act: spec.total_act(),
        }
    }
    pub fn n_agents(&self) -> usize {
        self.obs_dims.len()
    }
    /// Width of a centralised critic's input.
    pub fn critic_width(&self) -> usize {
        self.total_obs + self.total_act
    }
}

/// One gathered minibatch, laid out for a single upload per tensor.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Minibatch {
    pub batch: usize,
    /// `[batch, total_obs + total_act]`, row-major.
    pub critic_in: Vec<f32>,
    /// `[batch, total_obs]`.
    pub next_obs: Vec<f32>,
    /// `[batch]`: the trained agent's reward.
    pub rew: Vec<f32>,
    /// `[batch]`: the trained agent's terminated flag.
    pub done: Vec<f32>,
    /// `[batch]` importance weights of the critic loss (PER); empty = all 1.
    pub weights: Vec<f32>,
}

/// Ring buffer of joint transitions.
pub struct ReplayBuffer {
    layout: Layout,
    capacity: usize,
    len: usize,
    next: usize,
    obs: Vec<f32>,
    act: Vec<f32>,
    rew: Vec<f32>,
    next_obs: Vec<f32>,
    done: Vec<f32>,
}

impl ReplayBuffer {
    /// Preallocate `capacity` joint transitions.
    pub fn new(layout: Layout, capacity: usize) -> Self {
        let n = layout.n_agents();
        Self {
            obs: vec![0.0; capacity * layout.total_obs],
            act: vec![0.0; capacity * layout.total_act],
            rew: vec![0.0; capacity * n],
            next_obs: vec![0.0; capacity * layout.total_obs],
            done: vec![0.0; capacity * n],
            layout,
            capacity,
            len: 0,
            next: 0,
        }
    }

    pub fn layout(&self) -> &Layout {
        &self.layout
    }
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Append one joint transition, overwriting the oldest when full. `obs`/`next_obs` are flat
    /// over agents, `act` flat over agents, `rew`/`done` one value per agent. Returns the slot.
    pub fn push(
        &mut self,
        obs: &[f64],
        act: &[f32],
        rew: &[f64],
        next_obs: &[f64],
        done: bool,
    ) -> usize {
        let (to, ta, n) = (
            self.layout.total_obs,
            self.layout.total_act,
            self.layout.n_agents(),
        );
        let k = self.next;
        for (d, s) in self.obs[k * to..(k + 1) * to].iter_mut().zip(obs) {
            *d = *s as f32;
        }
        self.act[k * ta..(k + 1) * ta].copy_from_slice(act);
        for (d, s) in self.rew[k * n..(k + 1) * n].iter_mut().zip(rew) {
            *d = *s as f32;
        }
        for (d, s) in self.next_obs[k * to..(k + 1) * to].iter_mut().zip(next_obs) {
            *d = *s as f32;
        }
        self.done[k * n..(k + 1) * n]
            .iter_mut()
            .for_each(|d| *d = f32::from(u8::from(done)));
        self.next = (k + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        k
    }

    /// `batch` indices drawn uniformly with replacement from the filled part.
    pub fn sample_indices(&self, batch: usize, rng: &mut Pcg64, out: &mut Vec<usize>) {
        assert!(self.len > 0, "sampling from an empty replay buffer");
        out.clear();
        out.extend((0..batch).map(|_| rng.below(self.len as u64) as usize));
    }

    /// Gather rows `idx` for training `agent`. With `slots = Some(s)` (length `idx.len() · N`),
    /// sample b's slot j takes agent `s[b·N + j]`'s blocks (the shuffle trick); `None` is the
    /// identity.
    pub fn gather(
        &self,
        agent: usize,
        idx: &[usize],
        slots: Option<&[usize]>,
        out: &mut Minibatch,
    ) {
        let l = &self.layout;
        let n = l.n_agents();
        let (to, ta, w) = (l.total_obs, l.total_act, l.critic_width());
        let b = idx.len();
        out.batch = b;
        out.critic_in.resize(b * w, 0.0);
        out.next_obs.resize(b * to, 0.0);
        out.rew.resize(b, 0.0);
        out.done.resize(b, 0.0);
        for (row, &k) in idx.iter().enumerate() {
            let src = |j: usize| slots.map_or(j, |s| s[row * n + j]);
            let crow = &mut out.critic_in[row * w..(row + 1) * w];
            let nrow = &mut out.next_obs[row * to..(row + 1) * to];
            for j in 0..n {
                let a = src(j);
                let (od, oo_dst, oo_src) = (l.obs_dims[j], l.obs_offsets[j], l.obs_offsets[a]);
                let s_obs = &self.obs[k * to + oo_src..k * to + oo_src + od];
                crow[oo_dst..oo_dst + od].copy_from_slice(s_obs);
                let s_next = &self.next_obs[k * to + oo_src..k * to + oo_src + od];
                nrow[oo_dst..oo_dst + od].copy_from_slice(s_next);
                let (ad, ao_dst, ao_src) = (l.act_dims[j], l.act_offsets[j], l.act_offsets[a]);
                let s_act = &self.act[k * ta + ao_src..k * ta + ao_src + ad];
                crow[to + ao_dst..to + ao_dst + ad].copy_from_slice(s_act);
            }
            let a = src(agent);
            out.rew[row] = self.rew[k * n + a];
            out.done[row] = self.done[k * n + a];
        }
    }

    /// Raw row access for tests and tools: (obs, act, rew, next_obs, done) of slot `k`.
    pub fn row(&self, k: usize) -> (&[f32], &[f32], &[f32], &[f32], &[f32]) {
        let l = &self.layout;
        let (to, ta, n) = (l.total_obs, l.total_act, l.n_agents());
        (
            &self.obs[k * to..(k + 1) * to],
            &self.act[k * ta..(k + 1) * ta],
            &self.rew[k * n..(k + 1) * n],
            &self.next_obs[k * to..(k + 1) * to],
            &self.done[k * n..(k + 1) * n],
        )
    }
}
