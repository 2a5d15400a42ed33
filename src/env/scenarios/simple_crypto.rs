//! Covert communication (`simple_crypto_v3`, mpe2 1.1.1).
//!
//! Nobody moves. Alice (the speaker) sees a goal colour and a key and says a 4-word message;
//! Bob hears it and knows the key; Eve (the adversary) hears it without the key. Alice and Bob
//! are rewarded when Bob's word reconstructs the goal colour and Eve's does not; Eve when hers
//! does. Colours are one-hot over the 4 channels (two landmarks: the first two channels).

use crate::env::scenario::{
    Agg, Scenario, landmarks, place_uniform, predator_prey_colour, speakers,
};
use crate::env::world::{ActionSign, Integrator, World};
use crate::rng::Pcg64;

/// MPE's default entity radius.
const SIZE: f64 = 0.05;
/// Words of the channel (and length of a colour).
const DIM_C: usize = 4;
const N_LANDMARKS: usize = 2;
/// Agent indices: Eve, Bob, Alice (mpe2's order).
const EVE: usize = 0;
const BOB: usize = 1;
const ALICE: usize = 2;

crate::no_params!(
    CryptoParams,
    "simple_crypto",
    |c| SimpleCrypto {
        integrator: c.integrator,
        action_sign: c.action_sign,
        goal: 0,
        key: 0,
    },
    fn team_colour(team: &str) -> [u8; 3] {
        predator_prey_colour(team)
    }
);

#[derive(Clone, Debug)]
pub struct SimpleCrypto {
    pub integrator: Integrator,
    pub action_sign: ActionSign,
    /// The goal landmark (0-based): its colour is the message.
    pub goal: usize,
    /// The landmark whose colour is the key.
    pub key: usize,
}

/// Landmark `l`'s colour: one-hot `l` over the channels.
fn colour(l: usize) -> [f64; DIM_C] {
    let mut c = [0.0; DIM_C];
    c[l] += 1.0;
    c
}

/// `np.sum(np.square(c − target))`, left to right as numpy sums a short vector, or `None`
/// when the word `c` is all zeros (MPE does not score a silent listener).
fn error(c: &[f64], target: &[f64; DIM_C]) -> Option<f64> {
    if c.iter().all(|&x| x == 0.0) {
        return None;
    }
    let sq: Vec<f64> = c
        .iter()
        .zip(target)
        .map(|(a, b)| (a - b) * (a - b))
        .collect();
    Some(sq[1..].iter().fold(sq[0], |s, x| s + x))
}

impl Scenario for SimpleCrypto {
    fn name(&self) -> &'static str {
        "simple_crypto"
    }

    fn make_world(&self) -> World {
        let agents = speakers(&self.agent_names(), SIZE, false);
        let landmarks = landmarks(N_LANDMARKS, SIZE);
        World::new(agents, landmarks, DIM_C, self.integrator, self.action_sign)
    }

    fn agent_names(&self) -> Vec<String> {
        vec!["eve_0".into(), "bob_0".into(), "alice_0".into()]
    }

    fn groups(&self) -> Vec<Vec<usize>> {
        vec![vec![EVE], vec![BOB], vec![ALICE]]
    }

    fn teams(&self) -> Vec<(&'static str, Vec<usize>)> {
        vec![("adversaries", vec![EVE]), ("good", vec![BOB, ALICE])]
    }

    /// The goal, then the key (`np_random.integers(2)` each), then every agent and landmark
    /// `U(−1, 1)²` (positions nobody observes).
    fn reset(&mut self, world: &mut World, rng: &mut Pcg64) {
        self.goal = rng.integers_u32(N_LANDMARKS as u32) as usize;
        self.key = rng.integers_u32(N_LANDMARKS as u32) as usize;
        place_uniform(world, 0..3, -1.0, 1.0, rng);
        place_uniform(world, 3..3 + N_LANDMARKS, -1.0, 1.0, rng);
        world.zero_motion();
    }

    fn obs_dim(&self, _world: &World, agent: usize) -> usize {
        if agent == EVE { DIM_C } else { 2 * DIM_C }
    }

    /// Alice: the goal colour and the key. Bob: the key and Alice's word. Eve: Alice's word.
    fn observation(&self, world: &World, agent: usize, out: &mut [f64]) {
        let said = &world.agents[ALICE].c;
        match agent {
            ALICE => {
                out[..DIM_C].copy_from_slice(&colour(self.goal));
                out[DIM_C..].copy_from_slice(&colour(self.key));
            }
            BOB => {
                out[..DIM_C].copy_from_slice(&colour(self.key));
                out[DIM_C..].copy_from_slice(said);
            }
            _ => out.copy_from_slice(said),
        }
    }

    /// Alice and Bob: Eve's error minus Bob's; Eve: minus her error (an unscored silent word
    /// counts 0).
    fn rewards(&self, world: &World, out: &mut [f64]) {
        let goal = colour(self.goal);
        let bob = error(&world.agents[BOB].c, &goal);
        let eve = error(&world.agents[EVE].c, &goal);
        let good = match (eve, bob) {
            (Some(e), Some(b)) => e + -b,
            (Some(e), None) => e,
            (None, Some(b)) => -b,
            (None, None) => 0.0,
        };
        out[EVE] = eve.map_or(0.0, |e| -e);
        out[BOB] = good;
        out[ALICE] = good;
    }

    /// Each agent's: its word, then the goal colour.
    fn benchmark(&self, world: &World, agent: usize) -> Vec<f64> {
        let mut b = world.agents[agent].c.clone();
        b.extend(colour(self.goal));
        b
    }

    fn metric_defs(&self) -> &'static [(&'static str, Agg)] {
        &[
            ("bob_error", Agg::Mean),
            ("eve_error", Agg::Mean),
            ("good_reward", Agg::Mean),
            ("adversary_reward", Agg::Mean),
        ]
    }

    /// Bob's and Eve's squared error to the goal colour (0 for a silent word), each team's
    /// reward.
    fn step_metrics(&self, world: &World, rewards: &[f64], out: &mut [f64]) {
        let goal = colour(self.goal);
        out[0] = error(&world.agents[BOB].c, &goal).unwrap_or(0.0);
        out[1] = error(&world.agents[EVE].c, &goal).unwrap_or(0.0);
        out[2] = rewards[ALICE];
        out[3] = rewards[EVE];
    }

    /// The goal and the key: the colours Alice's first observation shows.
    fn restore_hidden(&mut self, _world: &World, obs: &[Vec<f64>]) -> Result<(), String> {
        let find = |o: &[f64]| (0..N_LANDMARKS).find(|&l| colour(l)[..] == *o);
        self.goal = find(&obs[ALICE][..DIM_C]).ok_or("Alice's goal colour is no landmark's")?;
        self.key = find(&obs[ALICE][DIM_C..]).ok_or("Alice's key is no landmark's colour")?;
        Ok(())
    }
}
