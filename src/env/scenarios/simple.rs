//! One agent and one landmark (`simple_v3`, mpe2 1.1.1): MPE's single-agent sanity check.
//!
//! The agent (not colliding, silent) sees its velocity and the landmark relative to itself and
//! is rewarded `−‖agent − landmark‖²`.

use crate::env::scenario::{Agg, Scenario, place_uniform, put_rel, put2, rgb, sq_dist};
use crate::env::world::{ActionSign, Entity, Integrator, World};
use crate::rng::Pcg64;

/// MPE's default entity radius.
const SIZE: f64 = 0.05;

crate::no_params!(SimpleParams, "simple", |c| Simple {
    integrator: c.integrator,
    action_sign: c.action_sign,
});

#[derive(Clone, Debug)]
pub struct Simple {
    pub integrator: Integrator,
    pub action_sign: ActionSign,
}

impl Scenario for Simple {
    fn name(&self) -> &'static str {
        "simple"
    }

    fn make_world(&self) -> World {
        let mut agent = Entity::agent("agent_0", SIZE);
        agent.collide = false;
        let landmark = Entity::landmark("landmark 0", SIZE, false);
        World::new(
            vec![(agent, true)],
            vec![landmark],
            0,
            self.integrator,
            self.action_sign,
        )
    }

    fn agent_names(&self) -> Vec<String> {
        vec!["agent_0".into()]
    }

    fn groups(&self) -> Vec<Vec<usize>> {
        vec![vec![0]]
    }

    fn reset(&mut self, world: &mut World, rng: &mut Pcg64) {
        place_uniform(world, 0..2, -1.0, 1.0, rng);
        world.zero_motion();
    }

    fn obs_dim(&self, _world: &World, _agent: usize) -> usize {
        4
    }

    /// Its velocity, the landmark relative to itself.
    fn observation(&self, world: &World, agent: usize, out: &mut [f64]) {
        let me = &world.entities[agent];
        let rest = put2(out, me.vel);
        put_rel(rest, me.pos, world.entities[1].pos);
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        out[0] = -sq_dist(world, 0, 1);
    }

    /// mpe2's simple has no benchmark data.
    fn benchmark(&self, _world: &World, _agent: usize) -> Vec<f64> {
        vec![]
    }

    fn metric_defs(&self) -> &'static [(&'static str, Agg)] {
        &[("distance", Agg::Mean), ("reward", Agg::Mean)]
    }

    fn step_metrics(&self, world: &World, rewards: &[f64], out: &mut [f64]) {
        out[0] = world.dist(0, 1);
        out[1] = rewards[0];
    }

    /// The landmark red, as mpe2 draws it.
    fn landmark_colour(&self, _world: &World, _l: usize) -> ([u8; 3], f64) {
        (rgb([0.75, 0.25, 0.25]), 1.0)
    }
}
