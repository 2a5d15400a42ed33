//! The scenario interface and the geometry helpers every scenario shares.

use super::world::{Entity, World};
use crate::rng::Pcg64;

/// How a per-step metric is folded into an episode value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Agg {
    /// Mean over the episode's steps.
    Mean,
    /// Sum over the episode's steps.
    Sum,
    /// The value at the episode's last step.
    Last,
}

/// One scenario of the particle world: make_world, reset, observation, reward, metrics.
pub trait Scenario: Send + Sync {
    /// Scenario name, as in configs and golden traces (`simple_spread`, ...).
    fn name(&self) -> &'static str;
    /// A fresh world with every entity in place (positions are set by [`Scenario::reset`]).
    fn make_world(&self) -> World;
    /// Agent names in world order.
    fn agent_names(&self) -> Vec<String>;
    /// Partition of the agents into homogeneous groups (`paper-spec.md` §1.1).
    fn groups(&self) -> Vec<Vec<usize>>;
    /// The teams, each of which a config may give its own learner (`[teams.<name>]`): a
    /// partition of the agents. Cooperative scenarios have one team, `agents`.
    fn teams(&self) -> Vec<(&'static str, Vec<usize>)> {
        vec![("agents", (0..self.agent_names().len()).collect())]
    }
    /// Draw a new initial state from `rng` (and clear any per-episode state of the scenario).
    fn reset(&mut self, world: &mut World, rng: &mut Pcg64);
    /// Called once after every world step, before rewards and observations: a scenario with
    /// per-episode state (coverage counters, a step count) updates it here.
    fn on_step(&mut self, _world: &World) {}
    /// Observation length of `agent`.
    fn obs_dim(&self, world: &World, agent: usize) -> usize;
    /// Write the f64 observation of `agent` into `out` (length [`Scenario::obs_dim`]).
    fn observation(&self, world: &World, agent: usize, out: &mut [f64]);
    /// Every agent's reward for the current (post-step) state.
    fn rewards(&self, world: &World, out: &mut [f64]);
    /// The scenario's benchmark data of `agent` (MPE's `benchmark_data`).
    fn benchmark(&self, world: &World, agent: usize) -> Vec<f64>;
    /// Names and folding of the per-step metrics ([`Scenario::step_metrics`]).
    fn metric_defs(&self) -> &'static [(&'static str, Agg)];
    /// Per-step metric values for the current state and the rewards just computed.
    fn step_metrics(&self, world: &World, rewards: &[f64], out: &mut [f64]);
    /// The scenario itself, for tools that set per-episode state a trace records (the
    /// conformance check sets simple_adversary's goal).
    fn as_any_mut(&mut self) -> Option<&mut dyn std::any::Any> {
        None
    }
    /// What a drawing of the state shows beyond the world's bodies (`eamarl render`).
    fn overlay(&self) -> Overlay {
        Overlay::default()
    }
}

/// Scenario state that is not a body of the world: points of interest (UAV-MBS's PoIs, with
/// whether each is covered now) and the radius each agent covers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overlay {
    pub points: Vec<([f64; 2], bool)>,
    pub agent_radius: Option<f64>,
}

/// Write `pos_b − pos_a` (two values) at `out[..2]`, returning the rest of `out`.
#[inline]
pub fn put_rel<'a>(out: &'a mut [f64], from: [f64; 2], to: [f64; 2]) -> &'a mut [f64] {
    out[0] = to[0] - from[0];
    out[1] = to[1] - from[1];
    &mut out[2..]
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

/// Colliding (good, adversary) pairs in the world.
pub fn colliding_pairs(
    world: &World,
    goods: std::ops::Range<usize>,
    adversaries: std::ops::Range<usize>,
) -> usize {
    goods
        .map(|g| {
            adversaries
                .clone()
                .filter(|&a| world.is_collision(g, a))
                .count()
        })
        .sum()
}

/// The predator–prey benchmark of `agent`: the good agents it touches if it is an adversary,
/// else 0.
pub fn hits_benchmark(
    world: &World,
    agent: usize,
    adversary: bool,
    goods: std::ops::Range<usize>,
) -> Vec<f64> {
    let hits = if adversary {
        goods.filter(|&g| world.is_collision(g, agent)).count()
    } else {
        0
    };
    vec![hits as f64]
}

/// The predator–prey per-step metrics: caught pairs, the good agents' mean reward, the
/// adversaries' mean reward (adversaries are the first `n_adversaries` agents).
pub fn predator_prey_metrics(
    caught: usize,
    rewards: &[f64],
    n_adversaries: usize,
    out: &mut [f64],
) {
    let (adv, good) = rewards.split_at(n_adversaries);
    out[0] = caught as f64;
    out[1] = good.iter().sum::<f64>() / good.len() as f64;
    out[2] = adv.iter().sum::<f64>() / adv.len() as f64;
}

/// MPE's boundary penalty for one coordinate's magnitude.
#[inline]
pub fn bound(x: f64) -> f64 {
    if x < 0.9 {
        0.0
    } else if x < 1.0 {
        (x - 0.9) * 10.0
    } else {
        (2.0 * x - 2.0).exp().min(10.0)
    }
}
