//! Predator–prey (`simple_tag`, `mpe-spec.md` §3.3).
//!
//! Adversaries (indices first) chase good agents around colliding obstacles. Every adversary
//! gets +10 for each colliding (good, adversary) pair in the world; a good agent loses 10 per
//! adversary touching it and pays MPE's boundary penalty. Original MPE and MPE2 differ only in
//! the integrator and the action sign.

use crate::env::scenario::{
    AgentSlots, Agg, Common, MpeArgs, PredatorPrey, Scenario, ScenarioParams, body, bound,
    check_counts, check_neighbours, place_uniform, predator_prey_colour, predator_prey_label,
    put_neighbours, put2,
};
use crate::env::world::{ActionSign, Entity, Integrator, World};
use crate::rng::Pcg64;

const ADVERSARY_SIZE: f64 = 0.075;
const GOOD_SIZE: f64 = 0.05;
const ADVERSARY_ACCEL: f64 = 3.0;
const GOOD_ACCEL: f64 = 4.0;
const ADVERSARY_MAX_SPEED: f64 = 1.0;
const GOOD_MAX_SPEED: f64 = 1.3;
const OBSTACLE_SIZE: f64 = 0.2;
/// Obstacles are placed in `U(−0.9, 0.9)²`.
const OBSTACLE_RANGE: f64 = 0.9;
/// Reward per colliding (good, adversary) pair.
const CATCH_REWARD: f64 = 10.0;
const DIM_C: usize = 2;

/// The scenario's parameters, exactly as `[env.simple_tag]` in a config (MPE's defaults).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TagParams {
    pub num_good: usize,
    pub num_adversaries: usize,
    pub num_obstacles: usize,
    /// End the episode (every agent terminated) once every good agent touches an adversary
    /// (mpe2's `terminate_on_success`).
    pub terminate_on_success: bool,
    /// mpe2's `curriculum`: its stage 0, the prey at half its speed and acceleration (from
    /// each reset). mpe2 1.1.1 never leaves stage 0 (its `BaseScenario.curriculum_stage`
    /// property discards every stage set); nor does eamarl.
    pub curriculum: bool,
    /// See only the nearest this many other agents (positions, and velocities of those that are
    /// good, zeros for adversaries and padding), nearest first (mpe2's `num_agent_neighbors`);
    /// unset: all positions and every other good agent's velocity.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub num_agent_neighbors: Option<usize>,
    /// See only the nearest this many obstacles, zero-padded (mpe2's `num_landmark_neighbors`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub num_landmark_neighbors: Option<usize>,
}

impl Default for TagParams {
    fn default() -> Self {
        Self {
            num_good: 1,
            num_adversaries: 3,
            num_obstacles: 2,
            terminate_on_success: false,
            curriculum: false,
            num_agent_neighbors: None,
            num_landmark_neighbors: None,
        }
    }
}

impl ScenarioParams for TagParams {
    const NAME: &'static str = "simple_tag";

    fn check(&self) -> Result<(), (String, String)> {
        check_counts(&[
            ("num_good", self.num_good, 1..=16),
            ("num_adversaries", self.num_adversaries, 1..=16),
            ("num_obstacles", self.num_obstacles, 0..=16),
        ])?;
        check_neighbours(&[
            ("num_agent_neighbors", self.num_agent_neighbors),
            ("num_landmark_neighbors", self.num_landmark_neighbors),
        ])
    }

    fn build(&self, c: &Common) -> Box<dyn Scenario> {
        Box::new(SimpleTag::new(self, c.integrator, c.action_sign))
    }

    /// MPE's sizes: 1 good agent, 3 adversaries, 2 obstacles.
    fn from_mpe(a: &MpeArgs<'_>) -> Option<Result<Self, (String, String)>> {
        Some((|| {
            Ok(Self {
                num_good: a.usize("num_good", 1)?,
                num_adversaries: a.usize("num_adversaries", 3)?,
                num_obstacles: a.usize("num_obstacles", 2)?,
                terminate_on_success: a.bool("terminate_on_success", false)?,
                curriculum: a.bool("curriculum", false)?,
                num_agent_neighbors: a.opt_usize("num_agent_neighbors")?,
                num_landmark_neighbors: a.opt_usize("num_landmark_neighbors")?,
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
pub struct SimpleTag {
    /// Its parameters, as `[env.simple_tag]` gives them.
    pub p: TagParams,
    pub integrator: Integrator,
    pub action_sign: ActionSign,
}

/// The prey's speed factor of the curriculum's stage 0 (mpe2's `prey_speed_factor`; its
/// later stages, 0.75 and 1, are never reached in mpe2 1.1.1).
const PREY_STAGE0_SPEED: f64 = 0.5;

impl SimpleTag {
    pub fn new(p: &TagParams, integrator: Integrator, action_sign: ActionSign) -> Self {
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
}

impl Scenario for SimpleTag {
    fn name(&self) -> &'static str {
        "simple_tag"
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
                (body(&names[i], e.0, e.1, e.2), true)
            })
            .collect();
        let landmarks = (0..self.p.num_obstacles)
            .map(|i| Entity::landmark(format!("landmark {i}"), OBSTACLE_SIZE, true))
            .collect();
        World::new(agents, landmarks, DIM_C, self.integrator, self.action_sign)
    }

    fn agent_names(&self) -> Vec<String> {
        (0..self.pp().n_agents())
            .map(|i| {
                if self.pp().is_adversary(i) {
                    format!("adversary_{i}")
                } else {
                    format!("agent_{}", i - self.p.num_adversaries)
                }
            })
            .collect()
    }

    fn groups(&self) -> Vec<Vec<usize>> {
        vec![
            self.pp().adversaries().collect(),
            self.pp().goods().collect(),
        ]
    }

    fn teams(&self) -> Vec<(&'static str, Vec<usize>)> {
        vec![
            ("adversaries", self.pp().adversaries().collect()),
            ("good", self.pp().goods().collect()),
        ]
    }

    fn reset(&mut self, world: &mut World, rng: &mut Pcg64) {
        let n = self.pp().n_agents();
        place_uniform(world, 0..n, -1.0, 1.0, rng);
        let r = OBSTACLE_RANGE;
        place_uniform(world, n..world.entities.len(), -r, r, rng);
        world.zero_motion();
        if self.p.curriculum {
            for g in self.pp().goods() {
                world.entities[g].max_speed = Some(GOOD_MAX_SPEED * PREY_STAGE0_SPEED);
                world.entities[g].accel = Some(GOOD_ACCEL * PREY_STAGE0_SPEED);
            }
        }
    }

    fn obs_dim(&self, world: &World, agent: usize) -> usize {
        let landmarks = self
            .p
            .num_landmark_neighbors
            .unwrap_or(world.landmarks().len());
        let (others, velocities) = match self.p.num_agent_neighbors {
            Some(n) => (n, n),
            None => (
                self.pp().n_agents() - 1,
                self.p.num_good - usize::from(!self.pp().is_adversary(agent)),
            ),
        };
        4 + 2 * landmarks + 2 * others + 2 * velocities
    }

    /// Own velocity and position, obstacles and other agents relative to it, then the other
    /// good agents' velocities; with `num_*_neighbors` the nearest obstacles and agents
    /// (zero-padded), and a velocity slot per agent slot (zeros for an adversary).
    fn observation(&self, world: &World, agent: usize, out: &mut [f64]) {
        let me = &world.entities[agent];
        let mut rest = put2(out, me.vel);
        rest = put2(rest, me.pos);
        let (l, o) = (self.p.num_landmark_neighbors, self.p.num_agent_neighbors);
        let (mut rest, others) = put_neighbours(rest, world, agent, l, o);
        let velocity = |o: usize, out: &mut [f64]| {
            let v = if self.pp().is_adversary(o) {
                [0.0; 2]
            } else {
                world.entities[o].vel
            };
            put2(out, v);
        };
        match others {
            // a velocity slot per agent slot
            AgentSlots::Nearest(_) => {
                others.put(rest, 2, velocity);
            }
            // only the other good agents' velocities
            AgentSlots::All { .. } => {
                for o in self.pp().goods().filter(|&o| o != agent) {
                    rest = put2(rest, world.entities[o].vel);
                }
            }
        }
    }

    /// With `terminate_on_success`: every good agent touches an adversary.
    fn terminal(&self, world: &World) -> bool {
        self.p.terminate_on_success
            && self
                .pp()
                .goods()
                .all(|g| self.pp().adversaries().any(|a| world.is_collision(g, a)))
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let caught = self.pp().caught(world);
        for (i, r) in out.iter_mut().enumerate() {
            *r = if self.pp().is_adversary(i) {
                let mut r = 0.0;
                for _ in 0..caught {
                    r += CATCH_REWARD;
                }
                r
            } else {
                let mut r = 0.0;
                for a in self.pp().adversaries() {
                    if world.is_collision(a, i) {
                        r -= CATCH_REWARD;
                    }
                }
                for p in 0..2 {
                    r -= bound(world.entities[i].pos[p].abs(), world.exp);
                }
                r
            };
        }
    }

    fn benchmark(&self, world: &World, agent: usize) -> Vec<f64> {
        self.pp().benchmark(world, agent)
    }

    fn metric_defs(&self) -> &'static [(&'static str, Agg)] {
        &[
            ("caught", Agg::Sum),
            ("good_reward", Agg::Mean),
            ("adversary_reward", Agg::Mean),
        ]
    }

    /// caught: colliding (good, adversary) pairs; each team's mean reward per agent and step.
    fn step_metrics(&self, world: &World, rewards: &[f64], out: &mut [f64]) {
        self.pp().metrics(world, rewards, out);
    }
}
