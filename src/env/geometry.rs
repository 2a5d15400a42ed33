//! Geometry and numpy-exact arithmetic every scenario shares: relative positions written into
//! observations, nearest neighbours as mpe2 sorts them, uniform placement, distances, numpy's
//! pairwise sum and `np.linalg.norm`, the optimal assignment of agents to targets.

use crate::env::npexp::Exp;
use crate::env::world::{Entity, World};
use crate::rng::Pcg64;

/// `n` immovable, non-colliding landmarks `landmark 0..n` of radius `size` (MPE's plain
/// landmarks).
pub fn landmarks(n: usize, size: f64) -> Vec<Entity> {
    (0..n)
        .map(|i| Entity::landmark(format!("landmark {i}"), size, false))
        .collect()
}

/// Write `pos_b − pos_a` (two values) at `out[..2]`, returning the rest of `out`.
#[inline]
pub fn put_rel<'a>(out: &'a mut [f64], from: [f64; 2], to: [f64; 2]) -> &'a mut [f64] {
    out[0] = to[0] - from[0];
    out[1] = to[1] - from[1];
    &mut out[2..]
}

/// The nearest `limit` of the entities `among` to `agent`, nearest first (mpe2's
/// `nearest_entities`: a stable sort by distance), `None` marking the zero-padded slots beyond
/// those there are.
pub fn nearest(
    world: &World,
    agent: usize,
    among: impl IntoIterator<Item = usize>,
    limit: usize,
) -> Vec<Option<usize>> {
    let mut by_dist: Vec<(f64, usize)> = among
        .into_iter()
        .map(|e| (world.dist(e, agent), e))
        .collect();
    by_dist.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut out: Vec<Option<usize>> = by_dist
        .into_iter()
        .take(limit)
        .map(|(_, e)| Some(e))
        .collect();
    out.resize(limit, None);
    out
}

/// The other agents an observation holds, slot by slot: every other agent in index order
/// (full observability: nothing allocated), or the nearest few, zero-padded
/// (`num_agent_neighbors`).
pub enum AgentSlots {
    All { agent: usize, n_agents: usize },
    Nearest(Vec<Option<usize>>),
}

impl AgentSlots {
    /// Write `width` values per slot with `put` (an agent) or as zeros (a padded slot);
    /// returns the rest of `out`.
    pub fn put<'a>(
        &self,
        mut out: &'a mut [f64],
        width: usize,
        put: impl Fn(usize, &mut [f64]),
    ) -> &'a mut [f64] {
        match self {
            AgentSlots::All { agent, n_agents } => {
                for o in (0..*n_agents).filter(|o| o != agent) {
                    let (slot, rest) = out.split_at_mut(width);
                    put(o, slot);
                    out = rest;
                }
                out
            }
            AgentSlots::Nearest(slots) => put_slots(out, slots, width, put),
        }
    }
}

/// The landmarks, then the other agents, relative to `agent` (`to − from`): all of them in
/// order, or with a limit the nearest that many of each, zero-padded (mpe2's
/// `num_landmark_neighbors`, `num_agent_neighbors`). Returns the rest of `out` and the agent
/// slots, for what a scenario writes per other agent next (comm, velocities).
pub fn put_neighbours<'a>(
    out: &'a mut [f64],
    world: &World,
    agent: usize,
    landmarks: Option<usize>,
    agents: Option<usize>,
) -> (&'a mut [f64], AgentSlots) {
    let n = world.n_agents();
    let me = world.entities[agent].pos;
    let rel = |e: usize, out: &mut [f64]| {
        put_rel(out, me, world.entities[e].pos);
    };
    let mut rest = match landmarks {
        None => world
            .landmarks()
            .iter()
            .fold(out, |out, l| put_rel(out, me, l.pos)),
        Some(k) => {
            let seen = nearest(world, agent, n..world.entities.len(), k);
            put_slots(out, &seen, 2, rel)
        }
    };
    let others = match agents {
        None => AgentSlots::All { agent, n_agents: n },
        Some(k) => AgentSlots::Nearest(nearest(world, agent, (0..n).filter(|&o| o != agent), k)),
    };
    rest = others.put(rest, 2, rel);
    (rest, others)
}

/// Write each slot: an entity's `width` values with `put`, or `width` zeros for a padded one;
/// returns the rest of `out`.
pub fn put_slots<'a>(
    mut out: &'a mut [f64],
    slots: &[Option<usize>],
    width: usize,
    put: impl Fn(usize, &mut [f64]),
) -> &'a mut [f64] {
    for s in slots {
        let (slot, rest) = out.split_at_mut(width);
        match s {
            Some(e) => put(*e, slot),
            None => slot.fill(0.0),
        }
        out = rest;
    }
    out
}

/// Write two values at `out[..2]`, returning the rest of `out`.
#[inline]
pub fn put2(out: &mut [f64], v: [f64; 2]) -> &mut [f64] {
    out[0] = v[0];
    out[1] = v[1];
    &mut out[2..]
}

/// Draw `U(lo, hi)²` (x then y) for each entity index in `ids`, with zero velocity.
pub fn place_uniform(
    world: &mut World,
    ids: impl IntoIterator<Item = usize>,
    lo: f64,
    hi: f64,
    rng: &mut Pcg64,
) {
    for i in ids {
        let e = &mut world.entities[i];
        e.pos = [rng.uniform(lo, hi), rng.uniform(lo, hi)];
        e.vel = [0.0; 2];
    }
}

/// The landmark (0-based) at exactly `rel` from entity `from` (`landmark − from`, as an
/// observation writes it): how a scenario finds a hidden goal in a recorded observation.
pub fn landmark_at(world: &World, from: usize, rel: &[f64]) -> Option<usize> {
    let me = world.entities[from].pos;
    world
        .landmarks()
        .iter()
        .position(|l| l.pos[0] - me[0] == rel[0] && l.pos[1] - me[1] == rel[1])
}

/// `Σ (a − b)²` over the two axes of entities `a` and `b`, as numpy sums a 2-vector
/// (`np.sum(np.square(a − b))`).
#[inline]
pub fn sq_dist(world: &World, a: usize, b: usize) -> f64 {
    let (p, q) = (world.entities[a].pos, world.entities[b].pos);
    let d = [p[0] - q[0], p[1] - q[1]];
    d[0] * d[0] + d[1] * d[1]
}

/// An MPE colour (RGB in [0, 1]) as a drawing's bytes.
pub fn rgb(c: [f64; 3]) -> [u8; 3] {
    c.map(|x| (x.clamp(0.0, 1.0) * 255.0).round() as u8)
}

/// Distance from entity `target` to the nearest entity among `among`.
#[inline]
pub fn min_dist(world: &World, target: usize, among: impl IntoIterator<Item = usize>) -> f64 {
    among
        .into_iter()
        .map(|a| world.dist(a, target))
        .fold(f64::INFINITY, f64::min)
}

/// A movable, colliding agent body with its own size, sensitivity and top speed (the
/// predator–prey scenarios' adversaries and good agents).
pub fn body(name: &str, size: f64, accel: f64, max_speed: f64) -> Entity {
    Entity {
        accel: Some(accel),
        max_speed: Some(max_speed),
        ..Entity::agent(name, size)
    }
}

/// MPE's boundary penalty for one coordinate's magnitude, with the world's `exp` (numpy's
/// `np.exp`: the C library's, or SVML's on AVX-512 machines; `env::npexp`).
#[inline]
pub fn bound(x: f64, exp: Exp) -> f64 {
    if x < 0.9 {
        0.0
    } else if x < 1.0 {
        (x - 0.9) * 10.0
    } else {
        exp.exp(2.0 * x - 2.0).min(10.0)
    }
}

/// `np.sum` of a float64 vector as numpy adds it: pairwise, sequentially below 8 values,
/// eight interleaved partial sums up to 128, halves beyond (`pairwise_sum`).
pub fn np_sum(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        a.iter().fold(0.0, |s, &v| s + v)
    } else if n <= 128 {
        let mut r: [f64; 8] = a[..8].try_into().expect("eight values");
        let whole = n - n % 8;
        for block in a[8..whole].chunks_exact(8) {
            for (r, &v) in r.iter_mut().zip(block) {
                *r += v;
            }
        }
        let mut s = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for &v in &a[whole..] {
            s += v;
        }
        s
    } else {
        let half = n / 2;
        let half = half - half % 8;
        np_sum(&a[..half]) + np_sum(&a[half..])
    }
}

/// `np.linalg.norm` of a 2-vector as the world's numpy computes it (`sqrt(x·x)` with the dot
/// product summed as [`crate::env::npexp::Dot`] says).
#[inline]
pub fn np_norm(world: &World, d: [f64; 2]) -> f64 {
    world.dot.norm2(d)
}

/// The minimum-cost assignment of `n` rows to `n` columns of the row-major cost matrix
/// `cost` (`scipy.optimize.linear_sum_assignment` on a square matrix): `col[i]` for each row.
/// The Hungarian method with potentials (O(n³)); the optimum is unique but for exact ties,
/// so it is scipy's. (Hand-written: the crates that have it want integer or `Ord` costs, or
/// bring a matrix library for a 16 × 16 problem.)
pub fn assign(cost: &[f64], n: usize) -> Vec<usize> {
    debug_assert_eq!(cost.len(), n * n);
    // 1-based rows and columns; column 0 is the virtual start of each augmenting path
    let (mut u, mut v) = (vec![0.0; n + 1], vec![0.0; n + 1]);
    let (mut row_of, mut way) = (vec![0usize; n + 1], vec![0usize; n + 1]);
    for i in 1..=n {
        row_of[0] = i;
        let mut j0 = 0;
        let mut minv = vec![f64::INFINITY; n + 1];
        let mut used = vec![false; n + 1];
        loop {
            used[j0] = true;
            let i0 = row_of[j0];
            let (mut delta, mut j1) = (f64::INFINITY, 0);
            for j in 1..=n {
                if !used[j] {
                    let cur = cost[(i0 - 1) * n + j - 1] - u[i0] - v[j];
                    if cur < minv[j] {
                        minv[j] = cur;
                        way[j] = j0;
                    }
                    if minv[j] < delta {
                        delta = minv[j];
                        j1 = j;
                    }
                }
            }
            for j in 0..=n {
                if used[j] {
                    u[row_of[j]] += delta;
                    v[j] -= delta;
                } else {
                    minv[j] -= delta;
                }
            }
            j0 = j1;
            if row_of[j0] == 0 {
                break;
            }
        }
        loop {
            let j1 = way[j0];
            row_of[j0] = row_of[j1];
            j0 = j1;
            if j0 == 0 {
                break;
            }
        }
    }
    let mut col = vec![0; n];
    for j in 1..=n {
        col[row_of[j] - 1] = j - 1;
    }
    col
}

/// mpe2's formation distances (simple_formation, simple_line): the distance of each agent
/// `0..targets.len()` to the target the optimal matching gives it (`dists[ri, ci]`, agents in
/// order), with `np.linalg.norm`.
pub fn matched_distances(world: &World, targets: &[[f64; 2]]) -> Vec<f64> {
    let n = targets.len();
    let mut cost = Vec::with_capacity(n * n);
    for a in &world.entities[..n] {
        for t in targets {
            cost.push(np_norm(world, [a.pos[0] - t[0], a.pos[1] - t[1]]));
        }
    }
    let col = assign(&cost, n);
    (0..n).map(|i| cost[i * n + col[i]]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every permutation's total cost, the least of them: what `assign` must reach.
    fn brute_force(cost: &[f64], n: usize) -> f64 {
        fn go(cost: &[f64], n: usize, row: usize, used: &mut Vec<bool>) -> f64 {
            if row == n {
                return 0.0;
            }
            let mut best = f64::INFINITY;
            for j in 0..n {
                if !used[j] {
                    used[j] = true;
                    best = best.min(cost[row * n + j] + go(cost, n, row + 1, used));
                    used[j] = false;
                }
            }
            best
        }
        go(cost, n, 0, &mut vec![false; n])
    }

    #[test]
    fn assignment_is_a_minimum_cost_permutation() {
        let mut rng = Pcg64::from_seed_u64(4);
        for n in 1..=7 {
            for _ in 0..40 {
                let cost: Vec<f64> = (0..n * n).map(|_| rng.uniform(0.0, 3.0)).collect();
                let col = assign(&cost, n);
                let mut seen = col.clone();
                seen.sort();
                assert_eq!(seen, (0..n).collect::<Vec<_>>(), "a permutation");
                let total: f64 = (0..n).map(|i| cost[i * n + col[i]]).sum();
                assert!(
                    (total - brute_force(&cost, n)).abs() < 1e-12,
                    "n {n}: {total}"
                );
            }
        }
        // a cost matrix whose optimum is not the diagonal nor the greedy choice
        assert_eq!(
            assign(&[1.0, 2.0, 3.0, 1.0, 4.0, 2.0, 3.0, 1.0, 9.0], 3),
            [0, 2, 1]
        );
    }

    #[test]
    fn np_sum_adds_as_numpy_pairwise() {
        let v: Vec<f64> = (0..300).map(|k| 1.0 / (k as f64 + 1.0).sqrt()).collect();
        // below 8: left to right from 0
        assert_eq!(np_sum(&v[..5]), (((v[0] + v[1]) + v[2]) + v[3]) + v[4]);
        // 8..=128: eight partial sums, then the rest
        let r: Vec<f64> = (0..8).map(|j| v[j] + v[8 + j]).collect();
        let want = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7])) + v[16];
        assert_eq!(np_sum(&v[..17]), want);
        // beyond 128: halves at a multiple of 8
        assert_eq!(np_sum(&v), np_sum(&v[..144]) + np_sum(&v[144..]));
    }

    #[test]
    fn np_norm_is_the_euclidean_norm_summed_either_way() {
        use crate::env::npexp::Dot;
        assert_eq!(Dot::Fused.norm2([3.0, 4.0]), 5.0);
        assert_eq!(Dot::Plain.norm2([3.0, 4.0]), 5.0);
        // a pair where the fused sum and the rounded one differ in the last bit
        let d = [0.1, 0.4];
        assert_ne!(Dot::Fused.norm2(d), Dot::Plain.norm2(d));
        assert_eq!(Dot::Plain.norm2(d), 0.4123105625617661);
        assert_eq!(Dot::Fused.norm2(d), 0.41231056256176607);
    }
}
