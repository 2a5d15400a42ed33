//! Agents in a line (`simple_line_v1`, mpe2 1.1.1, after "Learning Transferable Cooperative
//! Behavior in Multi-Agent Teams").
//!
//! N agents (size 0.03, colliding, silent) must spread evenly along the segment between two
//! landmarks placed 1.25 apart in a random direction. Each agent sees its velocity, its
//! position and both landmarks relative to itself. The agents are matched to the N evenly
//! spaced target points by an optimal assignment (scipy's `linear_sum_assignment`), and all
//! share `−mean(clip(matched distance, 0, 2))`.

use serde::{Deserialize, Serialize};

use crate::env::scenario::{
    Agg, Common, Matching, MpeArgs, Scenario, ScenarioParams, check_counts, place_uniform, put_rel,
    put2,
};
use crate::env::world::{ActionSign, Entity, Integrator, World};
use crate::rng::Pcg64;

const AGENT_SIZE: f64 = 0.03;
const LANDMARK_SIZE: f64 = 0.02;
/// The landmarks' separation; the targets fill it evenly.
const TOTAL_SEP: f64 = 1.25;

/// `[env.simple_line]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LineParams {
    /// Agents (mpe2's `N`).
    pub n_agents: usize,
    /// End the episode once every agent is within 0.05 of its matched target.
    pub terminate_on_success: bool,
}

impl Default for LineParams {
    fn default() -> Self {
        Self {
            n_agents: 4,
            terminate_on_success: false,
        }
    }
}

impl ScenarioParams for LineParams {
    const NAME: &'static str = "simple_line";

    fn check(&self) -> Result<(), (String, String)> {
        check_counts(&[("n_agents", self.n_agents, 1..=16)])
    }

    fn build(&self, c: &Common) -> Box<dyn Scenario> {
        Box::new(SimpleLine {
            p: self.clone(),
            integrator: c.integrator,
            action_sign: c.action_sign,
            targets: vec![],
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
pub struct SimpleLine {
    pub p: LineParams,
    pub integrator: Integrator,
    pub action_sign: ActionSign,
    /// This episode's evenly spaced target points (drawn by the reset).
    targets: Vec<[f64; 2]>,
    /// Each agent's distance to its matched target after the latest step.
    matched: Matching,
}

impl SimpleLine {
    /// The targets from landmark 0 along `dir`, `1.25 / (N − 1)` apart, as mpe2 computes them
    /// (`p0 + i·sep·dir`).
    fn place_targets(&mut self, p0: [f64; 2], dir: [f64; 2]) {
        let n = self.p.n_agents;
        let sep = if n > 1 {
            TOTAL_SEP / (n - 1) as f64
        } else {
            0.0
        };
        self.targets = (0..n)
            .map(|i| {
                let k = i as f64 * sep;
                [p0[0] + k * dir[0], p0[1] + k * dir[1]]
            })
            .collect();
    }
}

impl Scenario for SimpleLine {
    fn name(&self) -> &'static str {
        "simple_line"
    }

    fn make_world(&self) -> World {
        let agents = (0..self.p.n_agents)
            .map(|i| (Entity::agent(format!("agent_{i}"), AGENT_SIZE), true))
            .collect();
        let landmarks = (0..2)
            .map(|i| Entity::landmark(format!("landmark_{i}"), LANDMARK_SIZE, false))
            .collect();
        World::new(agents, landmarks, 0, self.integrator, self.action_sign)
    }

    fn agent_names(&self) -> Vec<String> {
        (0..self.p.n_agents).map(|i| format!("agent_{i}")).collect()
    }

    /// Every agent can take any place in the line.
    fn groups(&self) -> Vec<Vec<usize>> {
        vec![(0..self.p.n_agents).collect()]
    }

    /// Agents anywhere in the square, landmark 0 near the centre, landmark 1 1.25 from it at a
    /// random angle, turned by 5° steps until it is inside the square.
    fn reset(&mut self, world: &mut World, rng: &mut Pcg64) {
        let n = self.p.n_agents;
        place_uniform(world, 0..n, -1.0, 1.0, rng);
        place_uniform(world, n..n + 1, -0.25, 0.25, rng);
        let p0 = world.entities[n].pos;
        let mut theta = rng.uniform(0.0, 2.0 * std::f64::consts::PI);
        let step = 5.0 * (std::f64::consts::PI / 180.0); // np.radians(5)
        let at = |theta: f64| {
            let dir = [theta.cos(), theta.sin()];
            (
                dir,
                [p0[0] + TOTAL_SEP * dir[0], p0[1] + TOTAL_SEP * dir[1]],
            )
        };
        let (mut dir, mut loc) = at(theta);
        while !(loc[0].abs() < 1.0 && loc[1].abs() < 1.0) {
            theta += step;
            (dir, loc) = at(theta);
        }
        world.entities[n + 1].pos = loc;
        world.zero_motion();
        self.place_targets(p0, dir);
        self.matched.clear();
    }

    fn obs_dim(&self, _world: &World, _agent: usize) -> usize {
        8
    }

    /// Its velocity and position, both landmarks relative to itself.
    fn observation(&self, world: &World, agent: usize, out: &mut [f64]) {
        let me = &world.entities[agent];
        let mut rest = put2(out, me.vel);
        rest = put2(rest, me.pos);
        let n = self.p.n_agents;
        rest = put_rel(rest, me.pos, world.entities[n].pos);
        put_rel(rest, me.pos, world.entities[n + 1].pos);
    }

    /// The matching of the new state, once per step (mpe2's `global_reward`).
    fn on_step(&mut self, world: &mut World) {
        self.matched.update(world, &self.targets);
    }

    fn rewards(&self, _world: &World, out: &mut [f64]) {
        out.fill(self.matched.reward());
    }

    /// mpe2's simple_line has no benchmark data.
    fn benchmark(&self, _world: &World, _agent: usize) -> Vec<f64> {
        vec![]
    }

    /// With `terminate_on_success`: every agent within 0.05 of its matched target.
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
