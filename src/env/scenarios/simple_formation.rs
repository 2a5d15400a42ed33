//! Agents in a ring (`simple_formation_v1`, mpe2 1.1.1, after "Learning Transferable
//! Cooperative Behavior in Multi-Agent Teams").
//!
//! N agents (size 0.05, colliding, silent) must stand evenly spaced on the circle of radius
//! 0.5 around one landmark. Each agent sees its velocity, its position and the landmark
//! relative to itself. At every step the ring's points start at the smallest angle at which
//! an agent stands around the landmark; the agents are matched to them by an optimal
//! assignment (scipy's `linear_sum_assignment`) and all share
//! `−mean(clip(matched distance, 0, 2))`.

use serde::{Deserialize, Serialize};

use crate::env::scenario::{
    Agg, Common, Matching, MpeArgs, Scenario, ScenarioParams, check_counts, place_uniform, put_rel,
    put2,
};
use crate::env::world::{ActionSign, Entity, Integrator, World};
use crate::rng::Pcg64;

const AGENT_SIZE: f64 = 0.05;
const LANDMARK_SIZE: f64 = 0.03;
/// The ring's radius.
const TARGET_RADIUS: f64 = 0.5;

/// `[env.simple_formation]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FormationParams {
    /// Agents (mpe2's `N`).
    pub n_agents: usize,
    /// End the episode once every agent is within 0.05 of its matched point.
    pub terminate_on_success: bool,
}

impl Default for FormationParams {
    fn default() -> Self {
        Self {
            n_agents: 4,
            terminate_on_success: false,
        }
    }
}

impl ScenarioParams for FormationParams {
    const NAME: &'static str = "simple_formation";

    fn check(&self) -> Result<(), (String, String)> {
        check_counts(&[("n_agents", self.n_agents, 1..=16)])
    }

    fn build(&self, c: &Common) -> Box<dyn Scenario> {
        Box::new(SimpleFormation {
            p: self.clone(),
            integrator: c.integrator,
            action_sign: c.action_sign,
            matched: Matching::default(),
        })
    }

    fn from_mpe(a: &MpeArgs<'_>) -> Option<Result<Self, (String, String)>> {
        Some((|| {
            Ok(Self {
                n_agents: a.usize("N", 4)?,
                terminate_on_success: a.bool("terminate_on_success", false)?,
            })
        })())
    }
}

#[derive(Clone, Debug)]
pub struct SimpleFormation {
    pub p: FormationParams,
    pub integrator: Integrator,
    pub action_sign: ActionSign,
    /// Each agent's distance to its matched ring point after the latest step.
    matched: Matching,
}

impl SimpleFormation {
    /// The ring's points now, as mpe2 computes them: from the smallest angle (in [0, 2π), by
    /// numpy's `arctan2`) of an agent around the landmark, `2π / N` apart.
    fn targets(&self, world: &World) -> Vec<[f64; 2]> {
        let n = self.p.n_agents;
        let two_pi = 2.0 * std::f64::consts::PI;
        let sep = two_pi / n as f64;
        let l = world.entities[n].pos;
        let theta_min = world.entities[..n]
            .iter()
            .map(|a| {
                let angle = world.exp.atan2(a.pos[1] - l[1], a.pos[0] - l[0]);
                if angle < 0.0 { angle + two_pi } else { angle }
            })
            .fold(f64::INFINITY, f64::min);
        (0..n)
            .map(|i| {
                let theta = theta_min + i as f64 * sep;
                [
                    l[0] + TARGET_RADIUS * theta.cos(),
                    l[1] + TARGET_RADIUS * theta.sin(),
                ]
            })
            .collect()
    }
}

impl Scenario for SimpleFormation {
    fn name(&self) -> &'static str {
        "simple_formation"
    }

    fn make_world(&self) -> World {
        let agents = (0..self.p.n_agents)
            .map(|i| (Entity::agent(format!("agent_{i}"), AGENT_SIZE), true))
            .collect();
        let landmark = Entity::landmark("landmark_0", LANDMARK_SIZE, false);
        World::new(agents, vec![landmark], 0, self.integrator, self.action_sign)
    }

    fn agent_names(&self) -> Vec<String> {
        (0..self.p.n_agents).map(|i| format!("agent_{i}")).collect()
    }

    /// Every agent can take any point of the ring.
    fn groups(&self) -> Vec<Vec<usize>> {
        vec![(0..self.p.n_agents).collect()]
    }

    /// Agents anywhere in the square, the landmark near the centre.
    fn reset(&mut self, world: &mut World, rng: &mut Pcg64) {
        let n = self.p.n_agents;
        place_uniform(world, 0..n, -1.0, 1.0, rng);
        place_uniform(world, n..n + 1, -0.5, 0.5, rng);
        world.zero_motion();
        self.matched.clear();
    }

    fn obs_dim(&self, _world: &World, _agent: usize) -> usize {
        6
    }

    /// Its velocity and position, the landmark relative to itself.
    fn observation(&self, world: &World, agent: usize, out: &mut [f64]) {
        let me = &world.entities[agent];
        let mut rest = put2(out, me.vel);
        rest = put2(rest, me.pos);
        put_rel(rest, me.pos, world.entities[self.p.n_agents].pos);
    }

    /// The matching of the new state, once per step (mpe2's `global_reward`).
    fn on_step(&mut self, world: &mut World) {
        self.matched.update(world, &self.targets(world));
    }

    fn rewards(&self, _world: &World, out: &mut [f64]) {
        out.fill(self.matched.reward());
    }

    /// mpe2's simple_formation has no benchmark data.
    fn benchmark(&self, _world: &World, _agent: usize) -> Vec<f64> {
        vec![]
    }

    /// With `terminate_on_success`: every agent within 0.05 of its matched point.
    fn terminal(&self, _world: &World) -> bool {
        self.p.terminate_on_success && self.matched.success()
    }

    fn metric_defs(&self) -> &'static [(&'static str, Agg)] {
        Matching::METRICS
    }

    fn step_metrics(&self, _world: &World, rewards: &[f64], out: &mut [f64]) {
        self.matched.metrics(rewards, out);
    }
}
