//! Experience Augmentation's shuffle trick (`paper-spec.md` §1.1–§1.2).
//!
//! A partition of the agents into homogeneous groups defines the feasible permutations P (each
//! maps every group onto itself; |P| = Π_g |g|!). Applying σ ∈ P to a joint transition means:
//! slot j takes agent σ(j)'s observation, action, reward, next observation and done flag. Here
//! σ is only an index map handed to [`crate::data::buffer::ReplayBuffer::gather`]: no tensor work.

use crate::env::EnvSpec;
use crate::rng::Pcg64;

/// A validated partition of the agents into homogeneous groups.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Groups {
    groups: Vec<Vec<usize>>,
    n: usize,
}

impl Groups {
    /// Check that `groups` partitions the spec's agents and that group-mates share observation
    /// and action dimensions. The error says what is wrong.
    pub fn new(groups: Vec<Vec<usize>>, spec: &EnvSpec) -> Result<Self, String> {
        let n = spec.n_agents();
        let mut seen = vec![false; n];
        for g in &groups {
            if g.is_empty() {
                return Err("a group is empty".into());
            }
            for &a in g {
                if a >= n {
                    return Err(format!("agent {a} does not exist (the scenario has {n})"));
                }
                if std::mem::replace(&mut seen[a], true) {
                    return Err(format!("agent {a} is in more than one group"));
                }
                let f = g[0];
                if spec.obs_dims[a] != spec.obs_dims[f] || spec.act_dims[a] != spec.act_dims[f] {
                    return Err(format!(
                        "agents {f} and {a} are not homogeneous (obs {} vs {}, actions {} vs {})",
                        spec.obs_dims[f], spec.obs_dims[a], spec.act_dims[f], spec.act_dims[a]
                    ));
                }
            }
        }
        if let Some(a) = seen.iter().position(|s| !s) {
            return Err(format!("agent {a} is in no group"));
        }
        Ok(Self { groups, n })
    }

    pub fn groups(&self) -> &[Vec<usize>] {
        &self.groups
    }

    pub fn n_agents(&self) -> usize {
        self.n
    }

    /// |P| = Π_g |g|! (saturating).
    pub fn n_permutations(&self) -> u128 {
        self.groups
            .iter()
            .map(|g| (1..=g.len() as u128).product::<u128>())
            .fold(1u128, |a, b| a.saturating_mul(b))
    }

    /// Draw σ uniformly from P (without the identity unless `include_identity`) into
    /// `out[j] = σ(j)`. Needs |P| > 1 when the identity is excluded.
    pub fn sample(&self, rng: &mut Pcg64, include_identity: bool, out: &mut [usize]) {
        debug_assert!(include_identity || self.n_permutations() > 1);
        loop {
            for (j, o) in out.iter_mut().enumerate() {
                *o = j;
            }
            for g in &self.groups {
                // Fisher–Yates over the group's members
                for k in (1..g.len()).rev() {
                    let r = rng.below(k as u64 + 1) as usize;
                    out.swap(g[k], g[r]);
                }
            }
            if include_identity || out.iter().enumerate().any(|(j, &s)| j != s) {
                return;
            }
        }
    }

    /// Every element of P, identity first (for tests and small partitions).
    pub fn enumerate(&self) -> Vec<Vec<usize>> {
        let mut all = vec![(0..self.n).collect::<Vec<_>>()];
        for g in &self.groups {
            let perms = permutations(g);
            let mut next = Vec::with_capacity(all.len() * perms.len());
            for base in &all {
                for p in &perms {
                    let mut s = base.clone();
                    for (k, &slot) in g.iter().enumerate() {
                        s[slot] = p[k];
                    }
                    next.push(s);
                }
            }
            all = next;
        }
        all
    }
}

/// All orderings of `items`, the original order first.
fn permutations(items: &[usize]) -> Vec<Vec<usize>> {
    if items.len() <= 1 {
        return vec![items.to_vec()];
    }
    let mut out = Vec::new();
    for (k, &first) in items.iter().enumerate() {
        let rest: Vec<usize> = items
            .iter()
            .enumerate()
            .filter(|&(i, _)| i != k)
            .map(|(_, &x)| x)
            .collect();
        for mut p in permutations(&rest) {
            p.insert(0, first);
            out.push(p);
        }
    }
    out
}

/// How σ is drawn for an augmented minibatch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PermutationMode {
    /// Every sample gets its own σ (the paper).
    PerSample,
    /// One σ for the whole minibatch.
    PerBatch,
}

/// Fill `slots` (`batch · N`) with one σ per sample or one per batch.
pub fn sample_slots(
    groups: &Groups,
    mode: PermutationMode,
    include_identity: bool,
    batch: usize,
    rng: &mut Pcg64,
    slots: &mut Vec<usize>,
) {
    let n = groups.n_agents();
    slots.resize(batch * n, 0);
    match mode {
        PermutationMode::PerSample => {
            for row in slots.chunks_mut(n) {
                groups.sample(rng, include_identity, row);
            }
        }
        PermutationMode::PerBatch => {
            let mut sigma = vec![0; n];
            groups.sample(rng, include_identity, &mut sigma);
            for row in slots.chunks_mut(n) {
                row.copy_from_slice(&sigma);
            }
        }
    }
}
