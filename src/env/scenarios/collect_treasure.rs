//! Collect treasure (`collect_treasure_v1`, mpe2 1.1.1, after MAAC's "treasure collection").
//!
//! Collectors (size 0.05) pick up treasures (landmarks of one of `num_deposits` types, size
//! 0.025) by touching them while empty-handed and deliver them by touching the deposit agent
//! of that type (size 0.075, mass 2.25). No body collides (ghost physics, accel 1.5, speed 1).
//! A picked-up treasure leaves the world (to (−999, −999)) and comes back at a random place and
//! type the step after. Everyone shares +5 per pickup and per delivery of the step; collectors
//! lose 5 per other collector they overlap and 0.1 × the distance to the nearest live treasure
//! (empty-handed) or to their treasure's deposit; deposits 0.1 × the distance to the nearest
//! collector carrying their type, or to the collectors' centroid.
//!
//! Observations: own position and velocity; a collector's held type (one-hot); every other
//! agent nearest first (relative position, velocity, [deposit type | held type] one-hots);
//! the treasures, live ones nearest first (relative position, type one-hot), then the
//! picked-up ones as zeros.
//!
//! The respawns draw from a copy of the reset RNG taken before the reset drew anything (mpe2's
//! world keeps a deep copy of it), so they replay the reset's own numbers.

use serde::{Deserialize, Serialize};

use crate::env::scenario::{
    Agg, Common, MpeArgs, Scenario, ScenarioParams, body, check_counts, np_norm, place_uniform,
    put2, rgb,
};
use crate::env::world::{ActionSign, Entity, Integrator, World};
use crate::rng::Pcg64;

const COLLECTOR_SIZE: f64 = 0.05;
const DEPOSIT_SIZE: f64 = 0.075;
const DEPOSIT_MASS: f64 = 2.25;
const TREASURE_SIZE: f64 = 0.025;
const ACCEL: f64 = 1.5;
const MAX_SPEED: f64 = 1.0;
/// Treasures appear in `[−0.95, 0.95]²`.
const BOUND: f64 = 0.95;
/// Where a picked-up treasure waits.
const AWAY: [f64; 2] = [-999.0, -999.0];
/// The shared reward of one pickup or one delivery.
const EVENT_REWARD: f64 = 5.0;
/// mpe2's type colours (one per deposit), at most six types.
const TYPE_COLOURS: [[f64; 3]; 6] = [
    [0.212, 0.408, 0.776],
    [0.945, 0.553, 0.000],
    [0.169, 0.627, 0.173],
    [0.839, 0.149, 0.157],
    [0.580, 0.404, 0.741],
    [0.549, 0.337, 0.294],
];

/// `[env.collect_treasure]`: mpe2's constructor arguments.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TreasureParams {
    pub num_collectors: usize,
    /// Deposit agents, one per treasure type (1..=6).
    pub num_deposits: usize,
    pub num_treasures: usize,
}

impl Default for TreasureParams {
    fn default() -> Self {
        Self {
            num_collectors: 6,
            num_deposits: 2,
            num_treasures: 6,
        }
    }
}

impl ScenarioParams for TreasureParams {
    const NAME: &'static str = "collect_treasure";

    fn check(&self) -> Result<(), (String, String)> {
        check_counts(&[
            ("num_collectors", self.num_collectors, 1..=32),
            ("num_deposits", self.num_deposits, 1..=TYPE_COLOURS.len()),
            ("num_treasures", self.num_treasures, 1..=32),
        ])
    }

    fn build(&self, c: &Common) -> Box<dyn Scenario> {
        Box::new(CollectTreasure {
            p: self.clone(),
            integrator: c.integrator,
            action_sign: c.action_sign,
            holding: vec![None; self.num_collectors],
            types: vec![0; self.num_treasures],
            alive: vec![true; self.num_treasures],
            respawn_rng: Pcg64::from_seed_u64(0),
            picked: 0,
            delivered: 0,
        })
    }

    fn from_mpe(a: &MpeArgs<'_>) -> Option<Result<Self, (String, String)>> {
        Some((|| {
            Ok(Self {
                num_collectors: a.usize("num_collectors", 6)?,
                num_deposits: a.usize("num_deposits", 2)?,
                num_treasures: a.usize("num_treasures", 6)?,
            })
        })())
    }
}

#[derive(Clone, Debug)]
pub struct CollectTreasure {
    pub p: TreasureParams,
    pub integrator: Integrator,
    pub action_sign: ActionSign,
    /// The type each collector holds.
    holding: Vec<Option<usize>>,
    /// Each treasure's type, and whether it is in the world.
    types: Vec<usize>,
    alive: Vec<bool>,
    /// The respawns' RNG: the reset RNG as it was before the reset.
    respawn_rng: Pcg64,
    /// Pickups and deliveries of the latest step.
    picked: usize,
    delivered: usize,
}

impl CollectTreasure {
    fn n_agents(&self) -> usize {
        self.p.num_collectors + self.p.num_deposits
    }

    /// Entity index of treasure `t`.
    fn treasure(&self, t: usize) -> usize {
        self.n_agents() + t
    }

    /// The deposit agent of type `k`.
    fn deposit(&self, k: usize) -> usize {
        self.p.num_collectors + k
    }

    fn is_collector(&self, agent: usize) -> bool {
        agent < self.p.num_collectors
    }

    /// The shared reward of the latest step (pickups, then deliveries).
    fn global(&self) -> f64 {
        self.picked as f64 * EVENT_REWARD + self.delivered as f64 * EVENT_REWARD
    }

    /// The `[deposit type | held type]` one-hots of `agent`.
    fn encoding(&self, agent: usize, out: &mut [f64]) {
        let n = self.p.num_deposits;
        out.fill(0.0);
        if self.is_collector(agent) {
            if let Some(h) = self.holding[agent] {
                out[n + h] = 1.0;
            }
        } else {
            out[agent - self.p.num_collectors] = 1.0;
        }
    }

    /// A treasure's type and position, drawn in mpe2's order: the reset draws the type first,
    /// a respawn the position first.
    fn draw_treasure(&mut self, world: &mut World, t: usize, rng: &mut Pcg64, type_first: bool) {
        let e = self.treasure(t);
        if type_first {
            self.types[t] = rng.integers_u32(self.p.num_deposits as u32) as usize;
            place_uniform(world, e..e + 1, -BOUND, BOUND, rng);
        } else {
            place_uniform(world, e..e + 1, -BOUND, BOUND, rng);
            self.types[t] = rng.integers_u32(self.p.num_deposits as u32) as usize;
        }
        self.alive[t] = true;
    }

    /// The distance from `agent` to the nearest of the entities `to` (`None`: there are none,
    /// and the reward is not shaped).
    fn shaping(world: &World, agent: usize, to: impl Iterator<Item = usize>) -> Option<f64> {
        to.map(|e| world.dist(e, agent)).reduce(f64::min)
    }
}

impl Scenario for CollectTreasure {
    fn name(&self) -> &'static str {
        "collect_treasure"
    }

    fn make_world(&self) -> World {
        let mut agents = vec![];
        for i in 0..self.p.num_collectors {
            let mut a = body(&format!("collector_{i}"), COLLECTOR_SIZE, ACCEL, MAX_SPEED);
            a.collide = false;
            agents.push((a, true));
        }
        for k in 0..self.p.num_deposits {
            let mut a = body(&format!("deposit_{k}"), DEPOSIT_SIZE, ACCEL, MAX_SPEED);
            a.collide = false;
            a.mass = DEPOSIT_MASS;
            agents.push((a, true));
        }
        let treasures = (0..self.p.num_treasures)
            .map(|t| Entity::landmark(format!("treasure_{t}"), TREASURE_SIZE, false))
            .collect();
        World::new(agents, treasures, 2, self.integrator, self.action_sign)
    }

    fn agent_names(&self) -> Vec<String> {
        (0..self.p.num_collectors)
            .map(|i| format!("collector_{i}"))
            .chain((0..self.p.num_deposits).map(|k| format!("deposit_{k}")))
            .collect()
    }

    /// The collectors are interchangeable; each deposit accepts its own type.
    fn groups(&self) -> Vec<Vec<usize>> {
        let c = self.p.num_collectors;
        std::iter::once((0..c).collect())
            .chain((c..self.n_agents()).map(|d| vec![d]))
            .collect()
    }

    fn reset(&mut self, world: &mut World, rng: &mut Pcg64) {
        self.respawn_rng = rng.clone();
        place_uniform(world, 0..self.n_agents(), -1.0, 1.0, rng);
        world.zero_motion();
        self.holding.fill(None);
        for t in 0..self.p.num_treasures {
            self.draw_treasure(world, t, rng, true);
        }
        self.picked = 0;
        self.delivered = 0;
    }

    /// Pickups, respawns of the treasures picked up before, deliveries (mpe2's `post_step`).
    fn on_step(&mut self, world: &mut World) {
        self.picked = 0;
        self.delivered = 0;
        let mut rng = self.respawn_rng.clone();
        for t in 0..self.p.num_treasures {
            let e = self.treasure(t);
            if self.alive[t] {
                let by = (0..self.p.num_collectors)
                    .find(|&c| self.holding[c].is_none() && world.is_collision(e, c));
                if let Some(c) = by {
                    self.picked += 1;
                    self.alive[t] = false;
                    self.holding[c] = Some(self.types[t]);
                    world.entities[e].pos = AWAY;
                }
            } else if rng.next_double() <= 1.0 {
                // mpe2 draws `uniform() <= respawn_prob` (always 1): a draw, always true
                self.draw_treasure(world, t, &mut rng, false);
            }
        }
        self.respawn_rng = rng;
        for c in 0..self.p.num_collectors {
            if let Some(h) = self.holding[c]
                && world.is_collision(c, self.deposit(h))
            {
                self.delivered += 1;
                self.holding[c] = None;
            }
        }
    }

    fn obs_dim(&self, _world: &World, agent: usize) -> usize {
        let n = self.p.num_deposits;
        let own = if self.is_collector(agent) { n } else { 0 };
        4 + own + (self.n_agents() - 1) * (4 + 2 * n) + self.p.num_treasures * (2 + n)
    }

    fn observation(&self, world: &World, agent: usize, out: &mut [f64]) {
        let n = self.p.num_deposits;
        let me = &world.entities[agent];
        let mut rest = put2(out, me.pos);
        rest = put2(rest, me.vel);
        if self.is_collector(agent) {
            let (hot, r) = rest.split_at_mut(n);
            hot.fill(0.0);
            if let Some(h) = self.holding[agent] {
                hot[h] = 1.0;
            }
            rest = r;
        }
        let mut others: Vec<(f64, usize)> = (0..self.n_agents())
            .filter(|&o| o != agent)
            .map(|o| (world.dist(o, agent), o))
            .collect();
        others.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, o) in others {
            let e = &world.entities[o];
            rest = put2(rest, [e.pos[0] - me.pos[0], e.pos[1] - me.pos[1]]);
            rest = put2(rest, e.vel);
            let (enc, r) = rest.split_at_mut(2 * n);
            self.encoding(o, enc);
            rest = r;
        }
        let mut treasures: Vec<(f64, usize)> = (0..self.p.num_treasures)
            .map(|t| {
                let key = if self.alive[t] {
                    world.dist(self.treasure(t), agent)
                } else {
                    1e6
                };
                (key, t)
            })
            .collect();
        treasures.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, t) in treasures {
            let (slot, r) = rest.split_at_mut(2 + n);
            slot.fill(0.0);
            if self.alive[t] {
                let p = world.entities[self.treasure(t)].pos;
                slot[0] = p[0] - me.pos[0];
                slot[1] = p[1] - me.pos[1];
                slot[2 + self.types[t]] = 1.0;
            }
            rest = r;
        }
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let c = self.p.num_collectors;
        let global = self.global();
        for (i, r) in out.iter_mut().enumerate() {
            let mut rew = 0.0;
            if i < c {
                for o in (0..c).filter(|&o| o != i) {
                    if world.is_collision(i, o) {
                        rew -= 5.0;
                    }
                }
                let nearest = match self.holding[i] {
                    None => Self::shaping(
                        world,
                        i,
                        (0..self.p.num_treasures)
                            .filter(|&t| self.alive[t])
                            .map(|t| self.treasure(t)),
                    ),
                    Some(h) => Self::shaping(world, i, std::iter::once(self.deposit(h))),
                };
                if let Some(d) = nearest {
                    rew -= 0.1 * d;
                }
            } else {
                let k = i - c;
                let carriers = (0..c).filter(|&o| self.holding[o] == Some(k));
                match Self::shaping(world, i, carriers) {
                    Some(d) => rew -= 0.1 * d,
                    None => {
                        // np.mean over the collectors, axis 0: each coordinate summed in order
                        let mut sum = [0.0; 2];
                        for e in &world.entities[..c] {
                            sum = [sum[0] + e.pos[0], sum[1] + e.pos[1]];
                        }
                        let centroid = [sum[0] / c as f64, sum[1] / c as f64];
                        let me = world.entities[i].pos;
                        rew -= 0.1 * np_norm(world, [centroid[0] - me[0], centroid[1] - me[1]]);
                    }
                }
            }
            *r = rew + global;
        }
    }

    /// A collector's held type (NaN: none; mpe2's `None`) or a deposit's carriers of its type,
    /// then the treasures in the world.
    fn benchmark(&self, _world: &World, agent: usize) -> Vec<f64> {
        let alive = self.alive.iter().filter(|&&a| a).count() as f64;
        let first = if self.is_collector(agent) {
            self.holding[agent].map_or(f64::NAN, |h| h as f64)
        } else {
            let k = agent - self.p.num_collectors;
            self.holding.iter().filter(|&&h| h == Some(k)).count() as f64
        };
        vec![first, alive]
    }

    fn metric_defs(&self) -> &'static [(&'static str, Agg)] {
        &[
            ("collected", Agg::Sum),
            ("delivered", Agg::Sum),
            ("reward", Agg::Mean),
        ]
    }

    fn step_metrics(&self, _world: &World, rewards: &[f64], out: &mut [f64]) {
        out[0] = self.picked as f64;
        out[1] = self.delivered as f64;
        out[2] = rewards.iter().sum::<f64>() / rewards.len() as f64;
    }

    /// Each treasure in its type's colour; picked-up ones not drawn.
    fn landmark_colour(&self, _world: &World, l: usize) -> ([u8; 3], f64) {
        let colour = rgb(TYPE_COLOURS[self.types[l]]);
        (colour, if self.alive[l] { 1.0 } else { 0.0 })
    }
}
