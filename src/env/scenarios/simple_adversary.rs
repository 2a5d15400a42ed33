//! Physical deception (`simple_adversary`, `mpe-spec.md` §3.5).
//!
//! One adversary (index 0) and N good agents, N landmarks, one of which is the goal (drawn at
//! each reset, the same for everyone). The good agents know the goal and are rewarded for
//! covering it while keeping the adversary, who does not know it, away; the adversary is
//! rewarded for being near the goal. No contact forces: nobody collides.

use crate::env::scenario::{
    Agg, Common, MpeArgs, Scenario, ScenarioParams, check_counts, check_neighbours, landmark_at,
    place_uniform, predator_prey_colour, put_neighbours, put_rel, sq_dist,
};
use crate::env::world::{ActionSign, Entity, Integrator, World};
use crate::rng::Pcg64;

const AGENT_SIZE: f64 = 0.15;
const LANDMARK_SIZE: f64 = 0.08;
const DIM_C: usize = 2;

/// The scenario's parameters, exactly as `[env.simple_adversary]` in a config.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdversaryParams {
    /// Good agents and landmarks (MPE2's `N`).
    pub n_good: usize,
    /// The original MPE's `−‖adv − goal‖²` adversary reward instead of MPE2's `−‖adv − goal‖`.
    pub original_reward: bool,
    /// See only the nearest this many other agents, zero-padded, nearest first (mpe2's
    /// `num_agent_neighbors`); unset: all.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub num_agent_neighbors: Option<usize>,
    /// See only the nearest this many landmarks, zero-padded, nearest first (the goal stays
    /// seen by the good agents); unset: all (mpe2's `num_landmark_neighbors`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub num_landmark_neighbors: Option<usize>,
}

impl Default for AdversaryParams {
    fn default() -> Self {
        Self {
            n_good: 2,
            original_reward: false,
            num_agent_neighbors: None,
            num_landmark_neighbors: None,
        }
    }
}

impl ScenarioParams for AdversaryParams {
    const NAME: &'static str = "simple_adversary";

    fn check(&self) -> Result<(), (String, String)> {
        check_counts(&[("n_good", self.n_good, 1..=16)])?;
        check_neighbours(&[
            ("num_agent_neighbors", self.num_agent_neighbors),
            ("num_landmark_neighbors", self.num_landmark_neighbors),
        ])
    }

    fn build(&self, c: &Common) -> Box<dyn Scenario> {
        Box::new(SimpleAdversary::new(self, c.integrator, c.action_sign))
    }

    /// MPE's `N` (2 good agents); the original's squared-distance adversary reward.
    fn from_mpe(a: &MpeArgs<'_>) -> Option<Result<Self, (String, String)>> {
        Some((|| {
            Ok(Self {
                n_good: a.usize("N", 2)?,
                original_reward: a.original,
                num_agent_neighbors: a.opt_usize("num_agent_neighbors")?,
                num_landmark_neighbors: a.opt_usize("num_landmark_neighbors")?,
            })
        })())
    }

    fn team_colour(team: &str) -> [u8; 3] {
        predator_prey_colour(team)
    }
}

#[derive(Clone, Debug)]
pub struct SimpleAdversary {
    /// Its parameters, as `[env.simple_adversary]` gives them.
    pub p: AdversaryParams,
    pub integrator: Integrator,
    pub action_sign: ActionSign,
    /// The goal landmark of this episode (0-based among the landmarks).
    pub goal: usize,
}

impl SimpleAdversary {
    pub fn new(p: &AdversaryParams, integrator: Integrator, action_sign: ActionSign) -> Self {
        Self {
            p: p.clone(),
            integrator,
            action_sign,
            goal: 0,
        }
    }

    fn n_agents(&self) -> usize {
        self.p.n_good + 1
    }

    /// Entity index of the goal landmark.
    fn goal_entity(&self) -> usize {
        self.n_agents() + self.goal
    }
}

impl Scenario for SimpleAdversary {
    fn name(&self) -> &'static str {
        "simple_adversary"
    }

    fn make_world(&self) -> World {
        let names = self.agent_names();
        let agents = (0..self.n_agents())
            .map(|i| {
                let mut e = Entity::agent(&names[i], AGENT_SIZE);
                // accel unset: MPE's default sensitivity 5
                e.collide = false;
                (e, true)
            })
            .collect();
        let landmarks = (0..self.p.n_good)
            .map(|i| Entity::landmark(format!("landmark {i}"), LANDMARK_SIZE, false))
            .collect();
        World::new(agents, landmarks, DIM_C, self.integrator, self.action_sign)
    }

    fn agent_names(&self) -> Vec<String> {
        std::iter::once("adversary_0".to_string())
            .chain((0..self.p.n_good).map(|i| format!("agent_{i}")))
            .collect()
    }

    fn groups(&self) -> Vec<Vec<usize>> {
        vec![vec![0], (1..self.n_agents()).collect()]
    }

    fn teams(&self) -> Vec<(&'static str, Vec<usize>)> {
        vec![
            ("adversaries", vec![0]),
            ("good", (1..self.n_agents()).collect()),
        ]
    }

    /// The goal first (MPE2's `np_random.choice` over the landmarks: a buffered 32-bit draw),
    /// then agents and landmarks `U(−1, 1)²`.
    fn reset(&mut self, world: &mut World, rng: &mut Pcg64) {
        self.goal = rng.integers_u32(self.p.n_good as u32) as usize;
        let n = self.n_agents();
        place_uniform(world, 0..n, -1.0, 1.0, rng);
        place_uniform(world, n..world.entities.len(), -1.0, 1.0, rng);
        world.zero_motion();
    }

    fn obs_dim(&self, _world: &World, agent: usize) -> usize {
        let landmarks = self.p.num_landmark_neighbors.unwrap_or(self.p.n_good);
        let others = self.p.num_agent_neighbors.unwrap_or(self.n_agents() - 1);
        let base = 2 * landmarks + 2 * others;
        if agent == 0 { base } else { base + 2 }
    }

    /// Good agents: the goal, the landmarks and the other agents relative to itself (all, or
    /// with `num_*_neighbors` the nearest, zero-padded); the adversary the same without the
    /// goal. No own velocity or position.
    fn observation(&self, world: &World, agent: usize, out: &mut [f64]) {
        let me = world.entities[agent].pos;
        let mut rest = out;
        if agent != 0 {
            rest = put_rel(rest, me, world.entities[self.goal_entity()].pos);
        }
        let (l, o) = (self.p.num_landmark_neighbors, self.p.num_agent_neighbors);
        put_neighbours(rest, world, agent, l, o);
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let g = self.goal_entity();
        let adv_d2 = sq_dist(world, 0, g);
        // good agents: −min over good of ‖g − goal‖ + Σ over adversaries of ‖adv − goal‖
        let adv_rew = 0.0 + adv_d2.sqrt();
        let pos_rew = -(1..self.n_agents())
            .map(|a| sq_dist(world, a, g).sqrt())
            .fold(f64::INFINITY, f64::min);
        for (i, r) in out.iter_mut().enumerate() {
            *r = if i == 0 {
                match self.p.original_reward {
                    true => -adv_d2,
                    false => -adv_d2.sqrt(),
                }
            } else {
                pos_rew + adv_rew
            };
        }
    }

    /// Adversary: its squared distance to the goal; good agent: its squared distance to each
    /// landmark, then to the goal.
    fn benchmark(&self, world: &World, agent: usize) -> Vec<f64> {
        let g = self.goal_entity();
        if agent == 0 {
            vec![sq_dist(world, 0, g)]
        } else {
            let n = self.n_agents();
            (n..world.entities.len())
                .chain(std::iter::once(g))
                .map(|l| sq_dist(world, agent, l))
                .collect()
        }
    }

    fn metric_defs(&self) -> &'static [(&'static str, Agg)] {
        &[
            ("adversary_goal_distance", Agg::Mean),
            ("good_goal_distance", Agg::Mean),
            ("good_reward", Agg::Mean),
            ("adversary_reward", Agg::Mean),
        ]
    }

    /// The adversary's distance to the goal, the nearest good agent's, each team's mean
    /// reward.
    fn step_metrics(&self, world: &World, rewards: &[f64], out: &mut [f64]) {
        let g = self.goal_entity();
        out[0] = sq_dist(world, 0, g).sqrt();
        out[1] = (1..self.n_agents())
            .map(|a| sq_dist(world, a, g).sqrt())
            .fold(f64::INFINITY, f64::min);
        out[2] = rewards[1..].iter().sum::<f64>() / self.p.n_good as f64;
        out[3] = rewards[0];
    }

    /// The goal: the landmark a good agent's first observation (goal − own position) points
    /// at.
    fn restore_hidden(&mut self, world: &World, obs: &[Vec<f64>]) -> Result<(), String> {
        self.goal = landmark_at(world, 1, &obs[1][..2])
            .ok_or("no landmark is where the good agent's goal observation points")?;
        Ok(())
    }
}
