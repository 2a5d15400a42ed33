//! Replay buffer of joint transitions: preallocated struct-of-arrays f32 storage, ring
//! overwrite, uniform sampling with replacement, and a gather that writes a minibatch straight
//! into the critic's input layout `[obs_0 … obs_{N−1} | act_0 … act_{N−1}]` (`mpe-spec.md` §7.2).

use crate::env::{ActionHead, EnvSpec};
use crate::rng::Pcg64;

/// Block layout of one joint transition.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    pub obs_dims: Vec<usize>,
    pub act_dims: Vec<usize>,
    /// How each agent's actor output becomes its action.
    pub act_heads: Vec<ActionHead>,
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
            act_heads: spec.act_heads.clone(),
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
    /// `[batch]`: the trained agent's reward (`[batch, m]`: each of a shared group's m agents').
    pub rew: Vec<f32>,
    /// `[batch]`: the trained agent's terminated flag (`[batch, m]` for a shared group).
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
    /// Transitions pushed since the buffer was created (push p lives in slot p mod capacity).
    pushed: u64,
    obs: Vec<f32>,
    act: Vec<f32>,
    rew: Vec<f32>,
    next_obs: Vec<f32>,
    done: Vec<f32>,
}

/// Magic bytes and version of a buffer segment file.
const SEGMENT_MAGIC: &[u8; 8] = b"EAMARLB1";
/// Bytes of a segment header: magic, start, count, total_obs, total_act, n_agents.
const SEGMENT_HEADER: usize = 8 + 8 + 8 + 4 + 4 + 4;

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
            pushed: 0,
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
        done: &[bool],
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
            .zip(done)
            .for_each(|(d, &t)| *d = f32::from(u8::from(t)));
        self.next = (k + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        self.pushed += 1;
        k
    }

    /// Transitions pushed since creation (push `p` lives in slot `p % capacity` until
    /// overwritten).
    pub fn pushed(&self) -> u64 {
        self.pushed
    }

    /// Floats of one transition: obs, act, rew, next obs, done.
    pub fn floats_per_transition(&self) -> usize {
        let l = &self.layout;
        2 * l.total_obs + l.total_act + 2 * l.n_agents()
    }

    /// The bytes of a segment file holding pushes `from..self.pushed()` (the part of them
    /// still in the ring: at most the last `capacity`). Layout: a header (magic, start push,
    /// count, widths), then each array's rows in push order (obs, act, rew, next obs, done),
    /// little-endian f32. Returns the first push actually stored and the bytes.
    pub fn segment_bytes(&self, from: u64) -> (u64, Vec<u8>) {
        let start = from.max(self.pushed.saturating_sub(self.capacity as u64));
        let count = (self.pushed - start.min(self.pushed)) as usize;
        let l = &self.layout;
        let n = l.n_agents();
        let mut out = Vec::with_capacity(SEGMENT_HEADER + 4 * count * self.floats_per_transition());
        out.extend_from_slice(SEGMENT_MAGIC);
        out.extend_from_slice(&start.to_le_bytes());
        out.extend_from_slice(&(count as u64).to_le_bytes());
        for w in [l.total_obs, l.total_act, n] {
            out.extend_from_slice(&(w as u32).to_le_bytes());
        }
        let first = (start % self.capacity as u64) as usize;
        for (data, w) in [
            (&self.obs, l.total_obs),
            (&self.act, l.total_act),
            (&self.rew, n),
            (&self.next_obs, l.total_obs),
            (&self.done, n),
        ] {
            // the pushes occupy slots first.. (wrapping once at most)
            let head = count.min(self.capacity - first);
            for range in [first * w..(first + head) * w, 0..(count - head) * w] {
                for x in &data[range] {
                    out.extend_from_slice(&x.to_le_bytes());
                }
            }
        }
        (start, out)
    }

    /// Write a segment made by [`ReplayBuffer::segment_bytes`] back into the ring: each push
    /// `p` of it goes to slot `p % capacity`; pushes that a later one overwrote are skipped.
    /// Segments must be applied in push order, each starting where the previous one ended
    /// (the first into an empty buffer anywhere); `pushed` ends at the segment's end. The
    /// caller checks that the first one starts early enough to fill every live slot.
    pub fn apply_segment(&mut self, bytes: &[u8]) -> Result<(), String> {
        if bytes.len() < SEGMENT_HEADER || &bytes[..8] != SEGMENT_MAGIC {
            return Err("not a replay-buffer segment".into());
        }
        let u64_at = |o: usize| u64::from_le_bytes(bytes[o..o + 8].try_into().expect("8 bytes"));
        let u32_at = |o: usize| u32::from_le_bytes(bytes[o..o + 4].try_into().expect("4 bytes"));
        let (start, count) = (u64_at(8), u64_at(16) as usize);
        let l = self.layout.clone();
        let n = l.n_agents();
        let widths = [
            u32_at(24) as usize,
            u32_at(28) as usize,
            u32_at(32) as usize,
        ];
        if widths != [l.total_obs, l.total_act, n] {
            return Err(format!(
                "segment of another layout (obs, act, agents = {widths:?}, this run has {:?})",
                [l.total_obs, l.total_act, n]
            ));
        }
        // the header's count is data: sized with checked arithmetic against the file's length
        // before anything is read or allocated from it
        let expected = count
            .checked_mul(4 * self.floats_per_transition())
            .and_then(|b| b.checked_add(SEGMENT_HEADER));
        if expected != Some(bytes.len()) || start.checked_add(count as u64).is_none() {
            return Err(format!(
                "{} bytes, its header says {count} transitions from push {start}",
                bytes.len()
            ));
        }
        // segments follow each other without gap or overlap; the first of a restore may start
        // later than push 0 (what came before it was overwritten in the ring)
        if self.pushed == 0 {
            self.pushed = start;
        } else if start != self.pushed {
            return Err(format!(
                "segment starts at push {start} but the previous one ended at {} (a segment is missing)",
                self.pushed
            ));
        }
        let end = start + count as u64;
        let cap = self.capacity as u64;
        let mut off = SEGMENT_HEADER;
        for (which, w) in [
            (0, l.total_obs),
            (1, l.total_act),
            (2, n),
            (3, l.total_obs),
            (4, n),
        ] {
            let data = match which {
                0 => &mut self.obs,
                1 => &mut self.act,
                2 => &mut self.rew,
                3 => &mut self.next_obs,
                _ => &mut self.done,
            };
            for p in start..end {
                let row = &bytes[off..off + 4 * w];
                off += 4 * w;
                if p + cap < end {
                    continue; // overwritten later in this same segment
                }
                let k = (p % cap) as usize;
                for (d, c) in data[k * w..(k + 1) * w].iter_mut().zip(row.chunks_exact(4)) {
                    *d = f32::from_le_bytes(c.try_into().expect("4 bytes"));
                }
            }
        }
        self.pushed = self.pushed.max(end);
        self.len = self.pushed.min(cap) as usize;
        self.next = (self.pushed % cap) as usize;
        Ok(())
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
        self.gather_team(&[agent], idx, slots, out)
    }

    /// [`ReplayBuffer::gather`] for a learner of the agents `team` (one joint update: QMIX):
    /// the reward is the sum of their rewards (in `team`'s order; one agent's is its own
    /// exactly), terminated when every one of them terminated. A σ that permutes agents within
    /// the team leaves both as they are.
    pub fn gather_team(
        &self,
        team: &[usize],
        idx: &[usize],
        slots: Option<&[usize]>,
        out: &mut Minibatch,
    ) {
        self.gather_rows(team, false, idx, slots, out)
    }

    /// [`ReplayBuffer::gather`] for a learner of the agents `group` that shares networks
    /// among them (one update for the group): every agent's own reward and terminated flag,
    /// `[batch, group.len()]` row-major, in `group`'s order (the slots', under a σ).
    pub fn gather_each(
        &self,
        group: &[usize],
        idx: &[usize],
        slots: Option<&[usize]>,
        out: &mut Minibatch,
    ) {
        self.gather_rows(group, true, idx, slots, out)
    }

    fn gather_rows(
        &self,
        team: &[usize],
        each: bool,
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
        let r = if each { team.len() } else { 1 };
        out.rew.resize(b * r, 0.0);
        out.done.resize(b * r, 0.0);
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
            if each {
                for (c, &j) in team.iter().enumerate() {
                    let a = src(j);
                    out.rew[row * r + c] = self.rew[k * n + a];
                    out.done[row * r + c] = self.done[k * n + a];
                }
                continue;
            }
            let (first, rest) = team.split_first().expect("a learner has an agent");
            let a = src(*first);
            let (mut rew, mut done) = (self.rew[k * n + a], self.done[k * n + a]);
            for &j in rest {
                let a = src(j);
                rew += self.rew[k * n + a];
                done = done.min(self.done[k * n + a]);
            }
            out.rew[row] = rew;
            out.done[row] = done;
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
