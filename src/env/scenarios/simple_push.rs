//! Keep-away (`simple_push_v3`, mpe2 1.1.1).
//!
//! One adversary (index 0) and one good agent, two landmarks, one of which is the goal (drawn
//! at each reset). The good agent knows the goal and is rewarded for being near it; the
//! adversary, who does not know it, is rewarded for keeping the good agent away from it while
//! being near it itself. The agents collide with each other (pushing is the game); landmarks
//! do not.

use crate::env::scenario::{
    Agg, Scenario, landmark_at, landmarks, place_uniform, predator_prey_colour, put_rel, put2, rgb,
};
use crate::env::world::{ActionSign, Entity, Integrator, World};
use crate::rng::Pcg64;

/// MPE's default entity radius.
const SIZE: f64 = 0.05;
/// Communication channels of the world (both agents are silent).
const DIM_C: usize = 2;
/// Agents; the landmarks' entity indices start here.
const N_AGENTS: usize = 2;
const N_LANDMARKS: usize = 2;

crate::no_params!(
    PushParams,
    "simple_push",
    |c| SimplePush {
        integrator: c.integrator,
        action_sign: c.action_sign,
        goal: 0,
    },
    fn team_colour(team: &str) -> [u8; 3] {
        predator_prey_colour(team)
    }
);

#[derive(Clone, Debug)]
pub struct SimplePush {
    pub integrator: Integrator,
    pub action_sign: ActionSign,
    /// The goal landmark of this episode (0-based among the landmarks).
    pub goal: usize,
}

/// Landmark `l`'s colour: `0.1` grey with `0.8` more in channel `l + 1` (green, blue).
fn landmark_colour(l: usize) -> [f64; 3] {
    let mut c = [0.1, 0.1, 0.1];
    c[l + 1] += 0.8;
    c
}

impl SimplePush {
    fn goal_entity(&self) -> usize {
        N_AGENTS + self.goal
    }

    /// The good agent's colour: grey with `0.5` more in the goal's channel (its observation
    /// shows it).
    fn good_colour(&self) -> [f64; 3] {
        let mut c = [0.25, 0.25, 0.25];
        c[self.goal + 1] += 0.5;
        c
    }
}

impl Scenario for SimplePush {
    fn name(&self) -> &'static str {
        "simple_push"
    }

    fn make_world(&self) -> World {
        let agents = self
            .agent_names()
            .iter()
            .map(|n| (Entity::agent(n, SIZE), true))
            .collect();
        let landmarks = landmarks(N_LANDMARKS, SIZE);
        World::new(agents, landmarks, DIM_C, self.integrator, self.action_sign)
    }

    fn agent_names(&self) -> Vec<String> {
        vec!["adversary_0".into(), "agent_0".into()]
    }

    fn groups(&self) -> Vec<Vec<usize>> {
        vec![vec![0], vec![1]]
    }

    fn teams(&self) -> Vec<(&'static str, Vec<usize>)> {
        vec![("adversaries", vec![0]), ("good", vec![1])]
    }

    /// The goal first (`np_random.integers(2)`: a buffered 32-bit draw), then agents and
    /// landmarks `U(−1, 1)²`.
    fn reset(&mut self, world: &mut World, rng: &mut Pcg64) {
        self.goal = rng.integers_u32(N_LANDMARKS as u32) as usize;
        place_uniform(world, 0..N_AGENTS, -1.0, 1.0, rng);
        place_uniform(world, N_AGENTS..N_AGENTS + N_LANDMARKS, -1.0, 1.0, rng);
        world.zero_motion();
    }

    fn obs_dim(&self, _world: &World, agent: usize) -> usize {
        if agent == 0 { 8 } else { 19 }
    }

    /// The good agent: its velocity, the goal relative to itself, its own colour (which names
    /// the goal), the landmarks relative to itself, their colours, the adversary relative to
    /// itself. The adversary: its velocity, the landmarks and the good agent relative to
    /// itself.
    fn observation(&self, world: &World, agent: usize, out: &mut [f64]) {
        let me = &world.entities[agent];
        let mut rest = put2(out, me.vel);
        if agent == 1 {
            rest = put_rel(rest, me.pos, world.entities[self.goal_entity()].pos);
            rest[..3].copy_from_slice(&self.good_colour());
            rest = &mut rest[3..];
        }
        for l in world.landmarks() {
            rest = put_rel(rest, me.pos, l.pos);
        }
        if agent == 1 {
            for l in 0..N_LANDMARKS {
                rest[..3].copy_from_slice(&landmark_colour(l));
                rest = &mut rest[3..];
            }
        }
        put_rel(rest, me.pos, world.entities[1 - agent].pos);
    }

    /// Good agent: `−‖agent − goal‖`; adversary: the good agent's distance to the goal minus
    /// its own.
    fn rewards(&self, world: &World, out: &mut [f64]) {
        let g = self.goal_entity();
        let good = world.dist(1, g);
        out[0] = good - world.dist(g, 0);
        out[1] = -good;
    }

    /// mpe2's simple_push has no benchmark data.
    fn benchmark(&self, _world: &World, _agent: usize) -> Vec<f64> {
        vec![]
    }

    fn metric_defs(&self) -> &'static [(&'static str, Agg)] {
        &[
            ("good_goal_distance", Agg::Mean),
            ("adversary_goal_distance", Agg::Mean),
            ("good_reward", Agg::Mean),
            ("adversary_reward", Agg::Mean),
        ]
    }

    fn step_metrics(&self, world: &World, rewards: &[f64], out: &mut [f64]) {
        let g = self.goal_entity();
        out[0] = world.dist(1, g);
        out[1] = world.dist(0, g);
        out[2] = rewards[1];
        out[3] = rewards[0];
    }

    /// The goal: the landmark the good agent's first observation (goal − own position, after
    /// its velocity) points at.
    fn restore_hidden(&mut self, world: &World, obs: &[Vec<f64>]) -> Result<(), String> {
        self.goal = landmark_at(world, 1, &obs[1][2..4])
            .ok_or("no landmark is where the good agent's goal observation points")?;
        Ok(())
    }

    fn landmark_colour(&self, _world: &World, l: usize) -> ([u8; 3], f64) {
        (rgb(landmark_colour(l)), 1.0)
    }
}
