//! Proportional prioritized replay (Schaul et al. 2015; `paper-spec.md` §1.4).
//!
//! One [`SumTree`] per agent over the buffer's slots: agent i's priority of slot k is
//! (|δ_i| + ε)^α with δ_i its critic's TD error there. New transitions enter at the current
//! maximum priority. Sampling is stratified-proportional, and importance weights
//! w_k = (len · P(k))^−β are normalised by the minibatch maximum.

use crate::rng::Pcg64;

crate::settings! {
    /// PER settings.
    pub struct PerConfig {
        /// Use prioritized replay.
        pub enabled: bool = false,
        /// Priority exponent α.
        pub alpha: f64 = 0.6,
        /// Initial importance exponent β, annealed linearly to 1 over the run.
        pub beta0: f64 = 0.4,
        /// Added to |δ| so no transition gets zero priority.
        pub eps: f64 = 1e-6,
        /// Episodes over which β anneals to 1. Unset in a config: the run's `train.episodes`,
        /// fixed when the run starts, so extending a run (`--resume --episodes N`) keeps β's
        /// schedule and continues at β = 1 past it.
        pub anneal_episodes: Option<usize> = None,
    }
}

impl PerConfig {
    /// The first impossible value where PER is on, as (key under its table, message).
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        if !self.enabled {
            return Ok(());
        }
        for (key, v) in [("alpha", self.alpha), ("beta0", self.beta0)] {
            if !(0.0..=1.0).contains(&v) {
                return Err((key, format!("{v} is outside [0, 1]")));
            }
        }
        if !(self.eps > 0.0 && self.eps.is_finite()) {
            return Err(("eps", format!("{} must be a positive number", self.eps)));
        }
        if self.anneal_episodes == Some(0) {
            return Err(("anneal_episodes", "must be at least 1".into()));
        }
        Ok(())
    }
}

/// A binary sum tree over `capacity` leaves: O(log n) update and prefix search.
#[derive(Clone, Debug)]
pub struct SumTree {
    /// Leaves start at `size`; node k's children are 2k and 2k + 1; node 1 is the root.
    nodes: Vec<f64>,
    size: usize,
    capacity: usize,
}

impl SumTree {
    pub fn new(capacity: usize) -> Self {
        let size = capacity.next_power_of_two().max(1);
        Self {
            nodes: vec![0.0; 2 * size],
            size,
            capacity,
        }
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Sum of all priorities.
    pub fn total(&self) -> f64 {
        self.nodes[1]
    }

    pub fn get(&self, k: usize) -> f64 {
        self.nodes[self.size + k]
    }

    /// Set leaf `k` to `p` and refresh its ancestors.
    pub fn set(&mut self, k: usize, p: f64) {
        let mut i = self.size + k;
        self.nodes[i] = p;
        while i > 1 {
            i /= 2;
            self.nodes[i] = self.nodes[2 * i] + self.nodes[2 * i + 1];
        }
    }

    /// The leaf whose prefix-sum interval contains `u` (0 ≤ u < total).
    pub fn find(&self, u: f64) -> usize {
        let mut out = [0];
        self.find_many(&[u], &mut out);
        out[0]
    }

    /// [`SumTree::find`] for many values at once, descending level by level: the loads of one
    /// level are independent, so the CPU overlaps their cache misses instead of waiting for
    /// one root-to-leaf chain at a time.
    pub fn find_many(&self, us: &[f64], out: &mut [usize]) {
        let mut rem = us.to_vec();
        out.iter_mut().for_each(|i| *i = 1);
        let mut width = 1;
        while width < self.size {
            for (i, u) in out.iter_mut().zip(rem.iter_mut()) {
                let left = self.nodes[2 * *i];
                if *u < left {
                    *i *= 2;
                } else {
                    *u -= left;
                    *i = 2 * *i + 1;
                }
            }
            width *= 2;
        }
        for i in out.iter_mut() {
            // rounding can walk past the last non-zero leaf: step back to a valid one
            let mut k = (*i - self.size).min(self.capacity - 1);
            while self.get(k) == 0.0 && k > 0 {
                k -= 1;
            }
            *i = k;
        }
    }
}

/// Per-agent priorities over the replay buffer's slots (each agent with its learner's
/// settings; agents whose learner does not use PER keep a tree that is never sampled).
#[derive(Clone, Debug)]
pub struct Prioritized {
    pub cfgs: Vec<PerConfig>,
    trees: Vec<SumTree>,
    /// Largest priority (already raised to α) seen per agent.
    max_p: Vec<f64>,
}

impl Prioritized {
    pub fn new(cfgs: Vec<PerConfig>, capacity: usize) -> Self {
        let n_agents = cfgs.len();
        Self {
            cfgs,
            trees: (0..n_agents).map(|_| SumTree::new(capacity)).collect(),
            max_p: vec![1.0; n_agents],
        }
    }

    /// A new transition at slot `k`: every agent gives it its current maximum priority.
    pub fn on_push(&mut self, k: usize) {
        for (t, &m) in self.trees.iter_mut().zip(&self.max_p) {
            t.set(k, m);
        }
    }

    /// Stratified proportional sample of `batch` slots for `agent`, with IS weights for
    /// exponent `beta`, normalised by their maximum. `len` is the buffer's fill.
    pub fn sample(
        &self,
        agent: usize,
        batch: usize,
        len: usize,
        beta: f64,
        rng: &mut Pcg64,
        idx: &mut Vec<usize>,
        weights: &mut Vec<f32>,
    ) {
        let t = &self.trees[agent];
        let total = t.total();
        let seg = total / batch as f64;
        let us: Vec<f64> = (0..batch)
            .map(|b| ((b as f64 + rng.next_double()) * seg).min(total * (1.0 - f64::EPSILON)))
            .collect();
        idx.resize(batch, 0);
        t.find_many(&us, idx);
        // w_k = (len · P(k))^−β, normalised by the largest (the least likely slot's)
        let p_min = idx.iter().map(|&k| t.get(k)).fold(f64::INFINITY, f64::min) / total;
        let w_max = (len as f64 * p_min).powf(-beta);
        weights.clear();
        weights.extend(
            idx.iter()
                .map(|&k| ((len as f64 * t.get(k) / total).powf(-beta) / w_max) as f32),
        );
    }

    /// New priorities from agent's absolute TD errors at `idx`.
    pub fn update(&mut self, agent: usize, idx: &[usize], td_abs: &[f32]) {
        let cfg = &self.cfgs[agent];
        for (&k, &d) in idx.iter().zip(td_abs) {
            let p = (d as f64 + cfg.eps).powf(cfg.alpha);
            self.max_p[agent] = self.max_p[agent].max(p);
            self.trees[agent].set(k, p);
        }
    }

    /// Agent's β after `progress` ∈ [0, 1] of its annealing.
    pub fn beta(&self, agent: usize, progress: f64) -> f64 {
        let b0 = self.cfgs[agent].beta0;
        b0 + (1.0 - b0) * progress.clamp(0.0, 1.0)
    }

    pub fn tree(&self, agent: usize) -> &SumTree {
        &self.trees[agent]
    }

    /// The priorities of slots `0..len` of every agent and each agent's maximum, as bytes
    /// (little-endian f64: agents, len, then per agent max_p and its leaves) for a checkpoint.
    pub fn to_bytes(&self, len: usize) -> Vec<u8> {
        let mut out = Vec::with_capacity(16 + self.trees.len() * 8 * (len + 1));
        out.extend_from_slice(&(self.trees.len() as u64).to_le_bytes());
        out.extend_from_slice(&(len as u64).to_le_bytes());
        for (t, m) in self.trees.iter().zip(&self.max_p) {
            out.extend_from_slice(&m.to_le_bytes());
            for k in 0..len {
                out.extend_from_slice(&t.get(k).to_le_bytes());
            }
        }
        out
    }

    /// Restore what [`Prioritized::to_bytes`] wrote (the trees are rebuilt from the leaves).
    pub fn load_bytes(&mut self, bytes: &[u8]) -> Result<(), String> {
        let word = |i: usize| -> Result<[u8; 8], String> {
            bytes
                .get(8 * i..8 * i + 8)
                .map(|b| b.try_into().expect("8 bytes"))
                .ok_or_else(|| format!("truncated at {} bytes", bytes.len()))
        };
        let agents = u64::from_le_bytes(word(0)?) as usize;
        let len = u64::from_le_bytes(word(1)?) as usize;
        if agents != self.trees.len() || len > self.trees[0].capacity() {
            return Err(format!(
                "priorities of {agents} agents × {len} slots, this run has {} × {}",
                self.trees.len(),
                self.trees[0].capacity()
            ));
        }
        if bytes.len() != 8 * (2 + agents * (len + 1)) {
            return Err(format!(
                "{} bytes, expected {}",
                bytes.len(),
                8 * (2 + agents * (len + 1))
            ));
        }
        let mut w = 2;
        for a in 0..agents {
            self.max_p[a] = f64::from_le_bytes(word(w)?);
            w += 1;
            let mut tree = SumTree::new(self.trees[a].capacity());
            for k in 0..len {
                tree.set(k, f64::from_le_bytes(word(w)?));
                w += 1;
            }
            self.trees[a] = tree;
        }
        Ok(())
    }
}
