//! Cooperative communication (`simple_speaker_listener_v4`, mpe2 1.1.1).
//!
//! A speaker that cannot move sees the colour of the goal landmark and says a word (3
//! channels); a listener that cannot speak hears it, sees the three landmarks relative to
//! itself, and must go to the goal. Both get `−‖listener − goal‖²`. The two agents have
//! different roles, so EA has nothing to shuffle.

use crate::env::scenario::{Agg, Scenario, landmarks, place_uniform, put_rel, put2, rgb, sq_dist};
use crate::env::world::{ActionSign, Entity, Integrator, World};
use crate::rng::Pcg64;

const AGENT_SIZE: f64 = 0.075;
const LANDMARK_SIZE: f64 = 0.04;
/// Words of the speaker's channel.
const DIM_C: usize = 3;
const N_LANDMARKS: usize = 3;
/// The landmarks' colours (red, green, blue); the speaker sees the goal's.
const COLOURS: [[f64; 3]; N_LANDMARKS] =
    [[0.65, 0.15, 0.15], [0.15, 0.65, 0.15], [0.15, 0.15, 0.65]];
/// Entity index of the listener.
const LISTENER: usize = 1;

crate::no_params!(SpeakerListenerParams, "simple_speaker_listener", |c| {
    SimpleSpeakerListener {
        integrator: c.integrator,
        action_sign: c.action_sign,
        goal: 0,
    }
});

#[derive(Clone, Debug)]
pub struct SimpleSpeakerListener {
    pub integrator: Integrator,
    pub action_sign: ActionSign,
    /// The goal landmark of this episode (0-based among the landmarks).
    pub goal: usize,
}

impl SimpleSpeakerListener {
    fn goal_entity(&self) -> usize {
        2 + self.goal
    }
}

impl Scenario for SimpleSpeakerListener {
    fn name(&self) -> &'static str {
        "simple_speaker_listener"
    }

    fn make_world(&self) -> World {
        let mut speaker = Entity::agent("speaker_0", AGENT_SIZE);
        speaker.collide = false;
        speaker.movable = false;
        let mut listener = Entity::agent("listener_0", AGENT_SIZE);
        listener.collide = false;
        let landmarks = landmarks(N_LANDMARKS, LANDMARK_SIZE);
        World::new(
            vec![(speaker, false), (listener, true)],
            landmarks,
            DIM_C,
            self.integrator,
            self.action_sign,
        )
    }

    fn agent_names(&self) -> Vec<String> {
        vec!["speaker_0".into(), "listener_0".into()]
    }

    fn groups(&self) -> Vec<Vec<usize>> {
        vec![vec![0], vec![1]]
    }

    /// The goal (`np_random.integers(3)`), then both agents (the speaker too, though it never
    /// moves) and the landmarks `U(−1, 1)²`.
    fn reset(&mut self, world: &mut World, rng: &mut Pcg64) {
        self.goal = rng.integers_u32(N_LANDMARKS as u32) as usize;
        place_uniform(world, 0..2, -1.0, 1.0, rng);
        place_uniform(world, 2..2 + N_LANDMARKS, -1.0, 1.0, rng);
        world.zero_motion();
    }

    fn obs_dim(&self, _world: &World, agent: usize) -> usize {
        if agent == 0 {
            3
        } else {
            2 + 2 * N_LANDMARKS + DIM_C
        }
    }

    /// The speaker: the goal's colour. The listener: its velocity, the landmarks relative to
    /// itself, the speaker's word.
    fn observation(&self, world: &World, agent: usize, out: &mut [f64]) {
        if agent == 0 {
            out.copy_from_slice(&COLOURS[self.goal]);
            return;
        }
        let me = &world.entities[agent];
        let mut rest = put2(out, me.vel);
        for l in world.landmarks() {
            rest = put_rel(rest, me.pos, l.pos);
        }
        rest.copy_from_slice(&world.agents[0].c);
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let r = -sq_dist(world, LISTENER, self.goal_entity());
        out.iter_mut().for_each(|o| *o = r);
    }

    /// Each agent's: the reward.
    fn benchmark(&self, world: &World, _agent: usize) -> Vec<f64> {
        vec![-sq_dist(world, LISTENER, self.goal_entity())]
    }

    fn metric_defs(&self) -> &'static [(&'static str, Agg)] {
        &[("goal_distance", Agg::Mean), ("reward", Agg::Mean)]
    }

    fn step_metrics(&self, world: &World, rewards: &[f64], out: &mut [f64]) {
        out[0] = world.dist(LISTENER, self.goal_entity());
        out[1] = rewards[0];
    }

    /// The goal: the landmark whose colour the speaker's first observation shows.
    fn restore_hidden(&mut self, _world: &World, obs: &[Vec<f64>]) -> Result<(), String> {
        self.goal = COLOURS
            .iter()
            .position(|c| c[..] == obs[0][..])
            .ok_or("the speaker's goal colour is no landmark's")?;
        Ok(())
    }

    fn landmark_colour(&self, _world: &World, l: usize) -> ([u8; 3], f64) {
        (rgb(COLOURS[l]), 1.0)
    }
}
