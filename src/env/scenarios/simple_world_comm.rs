//! Predator–prey with a communicating leader and forests (`simple_world_comm`,
//! `mpe-spec.md` §3.4).
//!
//! Agents: the leader (index 0, the only communicator), the other adversaries, then the good
//! agents. Landmarks: obstacles (colliding), food, forests (not colliding).

use crate::env::scenario::{
    Agg, Common, MpeArgs, PredatorPrey, Scenario, ScenarioParams, body, bound, min_dist,
    place_uniform, predator_prey_colour, predator_prey_label, put_rel, put2,
};
use crate::env::world::{ActionSign, Entity, Integrator, World};
use crate::rng::Pcg64;

const ADVERSARY_SIZE: f64 = 0.075;
const GOOD_SIZE: f64 = 0.045;
const ADVERSARY_ACCEL: f64 = 3.0;
const GOOD_ACCEL: f64 = 4.0;
const ADVERSARY_MAX_SPEED: f64 = 1.0;
const GOOD_MAX_SPEED: f64 = 1.3;
const OBSTACLE_SIZE: f64 = 0.2;
const FOOD_SIZE: f64 = 0.03;
const FOREST_SIZE: f64 = 0.3;
const DIM_C: usize = 4;
/// Landmarks are placed in `U(−LANDMARK_RANGE, LANDMARK_RANGE)²`.
const LANDMARK_RANGE: f64 = 0.9;

/// The scenario's parameters, exactly as `[env.simple_world_comm]` in a config (MPE's
/// defaults; the paper's variant sets `num_forests = 1`, `catch_reward = 10`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldCommParams {
    pub num_good: usize,
    pub num_adversaries: usize,
    pub num_obstacles: usize,
    pub num_food: usize,
    pub num_forests: usize,
    /// Team reward per caught prey (MPE: 5, paper: 10).
    pub catch_reward: f64,
    /// Reward per food item touched.
    pub food_reward: f64,
    /// Use the original MPE's `+0.05·distance` food term (a sign bug) instead of `−`.
    pub original_food_sign: bool,
}

impl Default for WorldCommParams {
    fn default() -> Self {
        Self {
            num_good: 2,
            num_adversaries: 4,
            num_obstacles: 1,
            num_food: 2,
            num_forests: 2,
            catch_reward: 5.0,
            food_reward: 2.0,
            original_food_sign: false,
        }
    }
}

impl ScenarioParams for WorldCommParams {
    const NAME: &'static str = "simple_world_comm";

    fn check(&self) -> Result<(), (String, String)> {
        for (key, v) in [
            ("num_good", self.num_good),
            ("num_adversaries", self.num_adversaries),
            ("num_obstacles", self.num_obstacles),
            ("num_food", self.num_food),
        ] {
            if v > 16 {
                return Err((key.into(), format!("{v} is more than 16")));
            }
        }
        for (key, v) in [
            ("catch_reward", self.catch_reward),
            ("food_reward", self.food_reward),
        ] {
            if !v.is_finite() {
                return Err((key.into(), format!("{v} is not a finite number")));
            }
        }
        if self.num_adversaries < 1 {
            return Err((
                "num_adversaries".into(),
                "needs at least the leader (1)".into(),
            ));
        }
        for (key, v) in [("num_good", self.num_good), ("num_food", self.num_food)] {
            if v < 1 {
                return Err((key.into(), "must be at least 1".into()));
            }
        }
        if self.num_forests > 16 {
            return Err(("num_forests".into(), "at most 16".into()));
        }
        Ok(())
    }

    fn build(&self, c: &Common) -> Box<dyn Scenario> {
        Box::new(SimpleWorldComm::new(self, c.integrator, c.action_sign))
    }

    /// MPE's sizes (2 good, 4 adversaries, 1 obstacle, 2 food, 2 forests) and rewards (catch 5,
    /// food 2); the original's food-reward sign.
    fn from_mpe(a: &MpeArgs<'_>) -> Option<Result<Self, (String, String)>> {
        Some((|| {
            Ok(Self {
                num_good: a.usize("num_good", 2)?,
                num_adversaries: a.usize("num_adversaries", 4)?,
                num_obstacles: a.usize("num_obstacles", 1)?,
                num_food: a.usize("num_food", 2)?,
                num_forests: a.usize("num_forests", 2)?,
                catch_reward: 5.0,
                food_reward: 2.0,
                original_food_sign: a.original,
            })
        })())
    }

    fn metric_label(column: &str) -> String {
        predator_prey_label(column)
    }

    fn team_colour(team: &str) -> [u8; 3] {
        predator_prey_colour(team)
    }
}

#[derive(Clone, Debug)]
pub struct SimpleWorldComm {
    /// Its parameters, as `[env.simple_world_comm]` gives them.
    pub p: WorldCommParams,
    pub integrator: Integrator,
    pub action_sign: ActionSign,
}

impl SimpleWorldComm {
    pub fn new(p: &WorldCommParams, integrator: Integrator, action_sign: ActionSign) -> Self {
        Self {
            p: p.clone(),
            integrator,
            action_sign,
        }
    }

    /// Its adversaries and good agents.
    fn pp(&self) -> PredatorPrey {
        PredatorPrey {
            adversaries: self.p.num_adversaries,
            good: self.p.num_good,
        }
    }
    fn food(&self) -> std::ops::Range<usize> {
        let s = self.pp().n_agents() + self.p.num_obstacles;
        s..s + self.p.num_food
    }
    fn forests(&self) -> std::ops::Range<usize> {
        let s = self.food().end;
        s..s + self.p.num_forests
    }
    /// Bit mask of the forests entity `e` is inside.
    fn forest_mask(&self, world: &World, e: usize) -> u64 {
        self.forests()
            .enumerate()
            .filter(|&(_, f)| world.is_collision(e, f))
            .fold(0, |m, (k, _)| m | (1 << k))
    }
}

impl Scenario for SimpleWorldComm {
    fn name(&self) -> &'static str {
        "simple_world_comm"
    }

    /// Obstacles dark grey, food blue, forests translucent green (MPE's colours).
    fn landmark_colour(&self, world: &World, l: usize) -> ([u8; 3], f64) {
        let e = world.n_agents() + l;
        if self.forests().contains(&e) {
            ([153, 230, 153], 0.55)
        } else if self.food().contains(&e) {
            ([38, 38, 166], 1.0)
        } else {
            ([64, 64, 64], 1.0)
        }
    }

    fn make_world(&self) -> World {
        let names = self.agent_names();
        let agents = (0..self.pp().n_agents())
            .map(|i| {
                let e = if self.pp().is_adversary(i) {
                    (ADVERSARY_SIZE, ADVERSARY_ACCEL, ADVERSARY_MAX_SPEED)
                } else {
                    (GOOD_SIZE, GOOD_ACCEL, GOOD_MAX_SPEED)
                };
                (body(&names[i], e.0, e.1, e.2), i > 0)
            })
            .collect();
        let mut landmarks = Vec::new();
        for i in 0..self.p.num_obstacles {
            landmarks.push(Entity::landmark(
                format!("landmark {i}"),
                OBSTACLE_SIZE,
                true,
            ));
        }
        for i in 0..self.p.num_food {
            landmarks.push(Entity::landmark(format!("food {i}"), FOOD_SIZE, false));
        }
        for i in 0..self.p.num_forests {
            landmarks.push(Entity::landmark(format!("forest {i}"), FOREST_SIZE, false));
        }
        World::new(agents, landmarks, DIM_C, self.integrator, self.action_sign)
    }

    fn agent_names(&self) -> Vec<String> {
        (0..self.pp().n_agents())
            .map(|i| match i {
                0 => "leadadversary_0".to_string(),
                i if self.pp().is_adversary(i) => format!("adversary_{}", i - 1),
                i => format!("agent_{}", i - self.p.num_adversaries),
            })
            .collect()
    }

    fn groups(&self) -> Vec<Vec<usize>> {
        vec![
            vec![0],
            (1..self.p.num_adversaries).collect(),
            self.pp().goods().collect(),
        ]
    }

    fn teams(&self) -> Vec<(&'static str, Vec<usize>)> {
        vec![
            ("predators", (0..self.p.num_adversaries).collect()),
            ("prey", self.pp().goods().collect()),
        ]
    }

    fn reset(&mut self, world: &mut World, rng: &mut Pcg64) {
        let n = self.pp().n_agents();
        place_uniform(world, 0..n, -1.0, 1.0, rng);
        let (r, all) = (LANDMARK_RANGE, n..world.entities.len());
        place_uniform(world, all, -r, r, rng);
        place_uniform(world, self.food(), -r, r, rng);
        place_uniform(world, self.forests(), -r, r, rng);
        world.zero_motion();
    }

    fn obs_dim(&self, world: &World, agent: usize) -> usize {
        let n_lm = world.landmarks().len();
        let base = 4 + 2 * n_lm + 2 * (self.pp().n_agents() - 1) + self.p.num_forests;
        if self.pp().is_adversary(agent) {
            base + 2 * self.p.num_good + DIM_C
        } else {
            base + 2 * (self.p.num_good - 1)
        }
    }

    fn observation(&self, world: &World, agent: usize, out: &mut [f64]) {
        let me = &world.entities[agent];
        let mine = self.forest_mask(world, agent);
        let mut rest = put2(out, me.vel);
        rest = put2(rest, me.pos);
        for l in world.landmarks() {
            rest = put_rel(rest, me.pos, l.pos);
        }
        let visible = |o: usize| {
            let theirs = self.forest_mask(world, o);
            mine & theirs != 0 || (mine == 0 && theirs == 0) || agent == 0
        };
        for o in (0..self.pp().n_agents()).filter(|&o| o != agent) {
            let rel = if visible(o) {
                [
                    world.entities[o].pos[0] - me.pos[0],
                    world.entities[o].pos[1] - me.pos[1],
                ]
            } else {
                [0.0; 2]
            };
            rest = put2(rest, rel);
        }
        let good_vels = |rest: &'_ mut [f64]| -> usize {
            let mut k = 0;
            for o in self.pp().goods().filter(|&o| o != agent) {
                let v = if visible(o) {
                    world.entities[o].vel
                } else {
                    [0.0; 2]
                };
                rest[k] = v[0];
                rest[k + 1] = v[1];
                k += 2;
            }
            k
        };
        let put_flags = |rest: &'_ mut [f64]| {
            for k in 0..self.p.num_forests {
                rest[k] = if mine & (1 << k) != 0 { 1.0 } else { -1.0 };
            }
            self.p.num_forests
        };
        if self.pp().is_adversary(agent) {
            let k = good_vels(rest);
            rest = &mut rest[k..];
            let k = put_flags(rest);
            rest[k..k + DIM_C].copy_from_slice(&world.agents[0].c);
        } else {
            let k = put_flags(rest);
            good_vels(&mut rest[k..]);
        }
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let caught = self.pp().caught(world);
        for (i, r) in out.iter_mut().enumerate() {
            *r = if self.pp().is_adversary(i) {
                let mut r = 0.0 - 0.1 * min_dist(world, i, self.pp().goods());
                for _ in 0..caught {
                    r += self.p.catch_reward;
                }
                r
            } else {
                let mut r = 0.0;
                for a in self.pp().adversaries() {
                    if world.is_collision(a, i) {
                        r -= self.p.catch_reward;
                    }
                }
                for p in 0..2 {
                    r -= 2.0 * bound(world.entities[i].pos[p].abs(), world.exp);
                }
                for f in self.food() {
                    if world.is_collision(i, f) {
                        r += self.p.food_reward;
                    }
                }
                let m = min_dist(world, i, self.food());
                match self.p.original_food_sign {
                    true => r + 0.05 * m,
                    false => r - 0.05 * m,
                }
            };
        }
    }

    fn benchmark(&self, world: &World, agent: usize) -> Vec<f64> {
        self.pp().benchmark(world, agent)
    }

    fn metric_defs(&self) -> &'static [(&'static str, Agg)] {
        &[
            ("caught", Agg::Sum),
            ("agent_reward", Agg::Mean),
            ("adversary_reward", Agg::Mean),
        ]
    }

    fn step_metrics(&self, world: &World, rewards: &[f64], out: &mut [f64]) {
        self.pp().metrics(world, rewards, out);
    }
}
