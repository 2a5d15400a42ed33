//! Cooperative reference (`simple_reference_v3`, mpe2 1.1.1).
//!
//! Two agents and three coloured landmarks. Each agent is told a goal landmark (its colour)
//! for the *other* agent, and can only get it there by saying so: both move and speak
//! (a 10-word channel), neither collides. Agent i's own term is `−‖other − goal_i‖`; mpe2
//! blends it with the mean of both (`local_ratio`), as in simple_spread.

use serde::{Deserialize, Serialize};

use crate::env::scenario::{
    Agg, Common, MpeArgs, Scenario, ScenarioParams, check_ratio, landmarks, place_uniform, put_rel,
    put2, rgb, speakers,
};
use crate::env::world::{ActionSign, Integrator, World};
use crate::rng::Pcg64;

/// MPE's default entity radius.
const SIZE: f64 = 0.05;
/// Words of the communication channel.
const DIM_C: usize = 10;
const N_LANDMARKS: usize = 3;
/// The landmarks' colours (red, green, blue), which the agents see.
const COLOURS: [[f64; 3]; N_LANDMARKS] =
    [[0.75, 0.25, 0.25], [0.25, 0.75, 0.25], [0.25, 0.25, 0.75]];

/// The scenario's parameters, exactly as `[env.simple_reference]` in a config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ReferenceParams {
    /// Weight of the agent's own term; `1 − local_ratio` goes to the two agents' mean.
    pub local_ratio: f64,
}

impl Default for ReferenceParams {
    fn default() -> Self {
        Self { local_ratio: 0.5 }
    }
}

impl ScenarioParams for ReferenceParams {
    const NAME: &'static str = "simple_reference";

    fn check(&self) -> Result<(), (String, String)> {
        check_ratio("local_ratio", self.local_ratio)
    }

    fn build(&self, c: &Common) -> Box<dyn Scenario> {
        Box::new(SimpleReference {
            p: self.clone(),
            integrator: c.integrator,
            action_sign: c.action_sign,
            goals: [0; 2],
        })
    }

    /// mpe2's `local_ratio` (0.5).
    fn from_mpe(a: &MpeArgs<'_>) -> Option<Result<Self, (String, String)>> {
        Some(match a.kwargs.get("local_ratio") {
            None => Ok(Self::default()),
            Some(_) => a.f64("local_ratio").map(|local_ratio| Self { local_ratio }),
        })
    }
}

#[derive(Clone, Debug)]
pub struct SimpleReference {
    /// Its parameters, as `[env.simple_reference]` gives them.
    pub p: ReferenceParams,
    pub integrator: Integrator,
    pub action_sign: ActionSign,
    /// Per agent: the landmark (0-based) it wants the *other* agent at.
    pub goals: [usize; 2],
}

impl SimpleReference {
    /// Agent i's own term: `−‖other − goal_i‖`.
    fn own(&self, world: &World, i: usize) -> f64 {
        -world.dist(1 - i, 2 + self.goals[i])
    }
}

impl Scenario for SimpleReference {
    fn name(&self) -> &'static str {
        "simple_reference"
    }

    fn make_world(&self) -> World {
        let agents = speakers(&self.agent_names(), SIZE, true);
        let landmarks = landmarks(N_LANDMARKS, SIZE);
        World::new(agents, landmarks, DIM_C, self.integrator, self.action_sign)
    }

    fn agent_names(&self) -> Vec<String> {
        vec!["agent_0".into(), "agent_1".into()]
    }

    /// The two agents have the same role (each speaks the other's goal), so EA may swap them.
    fn groups(&self) -> Vec<Vec<usize>> {
        vec![vec![0, 1]]
    }

    /// Agent 0's goal for agent 1, agent 1's for agent 0 (`np_random.integers(3)` each), then
    /// agents and landmarks `U(−1, 1)²`.
    fn reset(&mut self, world: &mut World, rng: &mut Pcg64) {
        for g in &mut self.goals {
            *g = rng.integers_u32(N_LANDMARKS as u32) as usize;
        }
        place_uniform(world, 0..2, -1.0, 1.0, rng);
        place_uniform(world, 2..2 + N_LANDMARKS, -1.0, 1.0, rng);
        world.zero_motion();
    }

    fn obs_dim(&self, _world: &World, _agent: usize) -> usize {
        2 + 2 * N_LANDMARKS + 3 + DIM_C
    }

    /// Its velocity, the landmarks relative to itself, the colour of its goal (for the other
    /// agent), the other agent's word.
    fn observation(&self, world: &World, agent: usize, out: &mut [f64]) {
        let me = &world.entities[agent];
        let mut rest = put2(out, me.vel);
        for l in world.landmarks() {
            rest = put_rel(rest, me.pos, l.pos);
        }
        rest[..3].copy_from_slice(&COLOURS[self.goals[agent]]);
        rest[3..3 + DIM_C].copy_from_slice(&world.agents[1 - agent].c);
    }

    /// `mean·(1 − local_ratio) + own·local_ratio`, the mean as Python's `sum(…) / 2`.
    fn rewards(&self, world: &World, out: &mut [f64]) {
        let own = [self.own(world, 0), self.own(world, 1)];
        let mean = (0.0 + own[0] + own[1]) / 2.0;
        let r = self.p.local_ratio;
        for (o, own) in out.iter_mut().zip(own) {
            *o = mean * (1.0 - r) + own * r;
        }
    }

    /// mpe2's simple_reference has no benchmark data.
    fn benchmark(&self, _world: &World, _agent: usize) -> Vec<f64> {
        vec![]
    }

    fn metric_defs(&self) -> &'static [(&'static str, Agg)] {
        &[("goal_distance", Agg::Mean), ("reward", Agg::Mean)]
    }

    /// Each agent's distance to the goal the other gives it, averaged; the mean reward.
    fn step_metrics(&self, world: &World, rewards: &[f64], out: &mut [f64]) {
        out[0] = -(self.own(world, 0) + self.own(world, 1)) / 2.0;
        out[1] = (rewards[0] + rewards[1]) / 2.0;
    }

    /// Each agent's goal: the landmark whose colour its first observation shows.
    fn restore_hidden(&mut self, _world: &World, obs: &[Vec<f64>]) -> Result<(), String> {
        let at = 2 + 2 * N_LANDMARKS;
        for (i, g) in self.goals.iter_mut().enumerate() {
            *g = COLOURS
                .iter()
                .position(|c| c[..] == obs[i][at..at + 3])
                .ok_or_else(|| format!("agent {i}'s goal colour is no landmark's"))?;
        }
        Ok(())
    }

    fn landmark_colour(&self, _world: &World, l: usize) -> ([u8; 3], f64) {
        (rgb(COLOURS[l]), 1.0)
    }
}
