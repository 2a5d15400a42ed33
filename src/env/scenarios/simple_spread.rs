//! Cooperative navigation (`simple_spread`, `mpe-spec.md` §3.2, `paper-spec.md` §3.1).
//!
//! N agents (size 0.15, colliding, silent) and N landmarks (size 0.05, not colliding). Each
//! agent sees its velocity, position, every landmark and every other agent relative to itself,
//! and the other agents' (always zero) comm states.

use serde::{Deserialize, Serialize};

use crate::env::scenario::{
    Agg, Common, MpeArgs, Scenario, ScenarioParams, check_counts, check_neighbours, check_ratio,
    min_dist, place_uniform, put_neighbours, put2,
};
use crate::env::world::{ActionSign, Entity, Integrator, World};
use crate::rng::Pcg64;

/// Agent radius.
const AGENT_SIZE: f64 = 0.15;
/// Landmark radius.
const LANDMARK_SIZE: f64 = 0.05;
/// A landmark is occupied when its nearest agent is closer than this.
const OCCUPIED_DIST: f64 = 0.1;
/// Communication channels of the world (agents are silent).
const DIM_C: usize = 2;
/// The paper's collision weight R2.
const PAPER_R2: f64 = -2.0;

/// Which reward the agents receive.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SpreadReward {
    /// openai MPE: every agent gets `Σ_i (−D − C_i)`, self-collision counted.
    Original,
    /// MPE2: `−D·(1 − local_ratio) − (collisions without self)·local_ratio`.
    Mpe2,
    /// The paper: `r_i = −D + R2·C_i`, R2 = −2, self counted, not summed.
    Paper,
    /// PIC's team reward (its `simple_spread_n*`): `−D − (colliding ordered pairs, self not
    /// counted)`, the same for every agent.
    Team,
}

/// The scenario's parameters, exactly as `[env.simple_spread]` in a config.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpreadParams {
    /// Agents (and landmarks).
    pub n_agents: usize,
    /// `original`, `mpe2` or `paper`.
    pub reward: SpreadReward,
    /// Weight of the local term in the `mpe2` reward.
    pub local_ratio: f64,
    /// Benchmark collision count includes the self pair (MPE); false = mpe2 1.1.
    pub benchmark_self: bool,
    /// End the episode (every agent terminated) once each landmark has an agent within 0.1
    /// (mpe2's `terminate_on_success`).
    pub terminate_on_success: bool,
    /// mpe2's `curriculum`: its stage 0, no collision penalty. mpe2 1.1.1 never leaves stage
    /// 0 (its `BaseScenario.curriculum_stage` property discards every stage set, so
    /// `advance_curriculum` changes nothing); nor does eamarl.
    pub curriculum: bool,
    /// See only the nearest this many other agents (positions and comm, zero-padded to that
    /// many slots), nearest first; unset: all, in index order (mpe2's `num_agent_neighbors`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub num_agent_neighbors: Option<usize>,
    /// See only the nearest this many landmarks, zero-padded, nearest first; unset: all
    /// (mpe2's `num_landmark_neighbors`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub num_landmark_neighbors: Option<usize>,
    /// Agents and landmarks start uniformly in `[−R, R]²` (MPE: 1; PIC's worlds: 1.5 to 3).
    pub spawn_range: f64,
    /// Landmarks start at least this far apart (0: anywhere): each is drawn again until it is
    /// (at most 1000 times), as PIC spaces its landmarks by a Poisson-disc sample (0.675).
    pub landmark_spacing: f64,
    /// Observe the other agents' comm states (always zero: the agents are silent), as MPE does;
    /// false leaves them out, as PIC's worlds do.
    pub observe_comm: bool,
}

impl Default for SpreadParams {
    fn default() -> Self {
        Self {
            n_agents: 3,
            reward: SpreadReward::Paper,
            local_ratio: 0.5,
            benchmark_self: true,
            terminate_on_success: false,
            curriculum: false,
            num_agent_neighbors: None,
            num_landmark_neighbors: None,
            spawn_range: 1.0,
            landmark_spacing: 0.0,
            observe_comm: true,
        }
    }
}

impl ScenarioParams for SpreadParams {
    const NAME: &'static str = "simple_spread";

    fn check(&self) -> Result<(), (String, String)> {
        check_counts(&[("n_agents", self.n_agents, 1..=32)])?;
        check_neighbours(&[
            ("num_agent_neighbors", self.num_agent_neighbors),
            ("num_landmark_neighbors", self.num_landmark_neighbors),
        ])?;
        check_ratio("local_ratio", self.local_ratio)?;
        if !(self.spawn_range > 0.0 && self.spawn_range <= 100.0) {
            let m = format!("{} is outside (0, 100]", self.spawn_range);
            return Err(("spawn_range".into(), m));
        }
        let most = 2.0 * self.spawn_range;
        if !(0.0..=most).contains(&self.landmark_spacing) {
            let m = format!("{} is outside [0, 2·spawn_range]", self.landmark_spacing);
            return Err(("landmark_spacing".into(), m));
        }
        Ok(())
    }

    fn build(&self, c: &Common) -> Box<dyn Scenario> {
        Box::new(SimpleSpread::new(self, c.integrator, c.action_sign))
    }

    /// MPE's `N` (3); the original's summed reward without a local term and counting the
    /// self-collision in its benchmark, or mpe2's `local_ratio` reward without it.
    fn from_mpe(a: &MpeArgs<'_>) -> Option<Result<Self, (String, String)>> {
        Some((|| {
            Ok(Self {
                n_agents: a.usize("N", 3)?,
                reward: if a.original {
                    SpreadReward::Original
                } else {
                    SpreadReward::Mpe2
                },
                local_ratio: if a.original {
                    0.0
                } else {
                    a.f64("local_ratio")?
                },
                benchmark_self: a.original,
                terminate_on_success: a.bool("terminate_on_success", false)?,
                curriculum: a.bool("curriculum", false)?,
                num_agent_neighbors: a.opt_usize("num_agent_neighbors")?,
                num_landmark_neighbors: a.opt_usize("num_landmark_neighbors")?,
                ..Self::default()
            })
        })())
    }
}

#[derive(Clone, Debug)]
pub struct SimpleSpread {
    /// Its parameters, as `[env.simple_spread]` gives them.
    pub p: SpreadParams,
    pub integrator: Integrator,
    pub action_sign: ActionSign,
}

impl SimpleSpread {
    pub fn new(p: &SpreadParams, integrator: Integrator, action_sign: ActionSign) -> Self {
        Self {
            p: p.clone(),
            integrator,
            action_sign,
        }
    }

    /// The comm values observed per other agent.
    fn comm_width(&self) -> usize {
        if self.p.observe_comm { DIM_C } else { 0 }
    }

    /// Collisions are penalised unless the curriculum's stage 0 suspends the penalty.
    fn collision_penalty(&self) -> bool {
        !self.p.curriculum
    }

    /// `C_i`: agents colliding with `i`, self included when `with_self` (none while the
    /// curriculum suspends the penalty).
    fn penalised_collisions(&self, world: &World, i: usize, with_self: bool) -> usize {
        if self.collision_penalty() {
            self.collisions(world, i, with_self)
        } else {
            0
        }
    }

    /// `C_i`: agents colliding with `i`, self included when `with_self`.
    fn collisions(&self, world: &World, i: usize, with_self: bool) -> usize {
        (0..self.p.n_agents)
            .filter(|&a| (with_self || a != i) && world.is_collision(a, i))
            .count()
    }

    /// `(−D, per-landmark min distances summed, occupied landmarks)`, accumulated as the
    /// reference does (`0 − m_0 − m_1 − …`).
    fn landmark_terms(&self, world: &World) -> (f64, f64, usize) {
        let n = self.p.n_agents;
        let (mut neg, mut sum, mut occ) = (0.0, 0.0, 0);
        for l in n..2 * n {
            let m = min_dist(world, l, 0..n);
            neg -= m;
            sum += m;
            occ += usize::from(m < OCCUPIED_DIST);
        }
        (neg, sum, occ)
    }
}

impl Scenario for SimpleSpread {
    fn name(&self) -> &'static str {
        "simple_spread"
    }

    fn make_world(&self) -> World {
        let agents = (0..self.p.n_agents)
            .map(|i| (Entity::agent(format!("agent_{i}"), AGENT_SIZE), true))
            .collect();
        let landmarks = (0..self.p.n_agents)
            .map(|i| Entity::landmark(format!("landmark {i}"), LANDMARK_SIZE, false))
            .collect();
        World::new(agents, landmarks, DIM_C, self.integrator, self.action_sign)
    }

    fn agent_names(&self) -> Vec<String> {
        (0..self.p.n_agents).map(|i| format!("agent_{i}")).collect()
    }

    fn groups(&self) -> Vec<Vec<usize>> {
        vec![(0..self.p.n_agents).collect()]
    }

    /// Agents, then landmarks, uniformly in `[−R, R]²`; with `landmark_spacing` each landmark
    /// drawn again while it is nearer than that to an earlier one.
    fn reset(&mut self, world: &mut World, rng: &mut Pcg64) {
        let (n, r) = (self.p.n_agents, self.p.spawn_range);
        place_uniform(world, 0..n, -r, r, rng);
        let spacing = self.p.landmark_spacing;
        for l in n..2 * n {
            for _ in 0..1000 {
                place_uniform(world, l..l + 1, -r, r, rng);
                if spacing == 0.0 || (n..l).all(|e| world.dist(e, l) >= spacing) {
                    break;
                }
            }
        }
        world.zero_motion();
    }

    fn obs_dim(&self, _world: &World, _agent: usize) -> usize {
        let n = self.p.n_agents;
        let landmarks = self.p.num_landmark_neighbors.unwrap_or(n);
        let others = self.p.num_agent_neighbors.unwrap_or(n - 1);
        4 + 2 * landmarks + (2 + self.comm_width()) * others
    }

    /// Its velocity and position, the landmarks and the other agents relative to itself, the
    /// other agents' (always zero) comm states: all of them in index order, or with
    /// `num_*_neighbors` the nearest that many, nearest first, zero-padded to that many slots.
    fn observation(&self, world: &World, agent: usize, out: &mut [f64]) {
        let me = &world.entities[agent];
        let mut rest = put2(out, me.vel);
        rest = put2(rest, me.pos);
        let (l, o) = (self.p.num_landmark_neighbors, self.p.num_agent_neighbors);
        let (rest, others) = put_neighbours(rest, world, agent, l, o);
        others.put(rest, self.comm_width(), |o, out| {
            out.copy_from_slice(&world.agents[o].c[..out.len()])
        });
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let (global, _, _) = self.landmark_terms(world);
        match self.p.reward {
            SpreadReward::Original => {
                let mut total = 0.0;
                for i in 0..self.p.n_agents {
                    let mut r = global;
                    for _ in 0..self.penalised_collisions(world, i, true) {
                        r -= 1.0;
                    }
                    total += r;
                }
                out.iter_mut().for_each(|r| *r = total);
            }
            SpreadReward::Mpe2 => {
                for (i, r) in out.iter_mut().enumerate() {
                    let mut local = 0.0;
                    if self.collision_penalty() {
                        for a in 0..self.p.n_agents {
                            local -= if a != i && world.is_collision(a, i) {
                                1.0
                            } else {
                                0.0
                            };
                        }
                    }
                    *r = global * (1.0 - self.p.local_ratio) + local * self.p.local_ratio;
                }
            }
            SpreadReward::Paper => {
                for (i, r) in out.iter_mut().enumerate() {
                    *r = global + PAPER_R2 * self.penalised_collisions(world, i, true) as f64;
                }
            }
            SpreadReward::Team => {
                let pairs: usize = (0..self.p.n_agents)
                    .map(|i| self.penalised_collisions(world, i, false))
                    .sum();
                out.fill(global - pairs as f64);
            }
        }
    }

    fn benchmark(&self, world: &World, agent: usize) -> Vec<f64> {
        let (neg, sum, occ) = self.landmark_terms(world);
        let with_self = self.p.benchmark_self;
        let col = self.collisions(world, agent, with_self);
        let mut rew = neg;
        for _ in 0..col {
            rew -= 1.0;
        }
        vec![rew, col as f64, sum, occ as f64]
    }

    /// With `terminate_on_success`: every landmark has an agent within 0.1.
    fn terminal(&self, world: &World) -> bool {
        let n = self.p.n_agents;
        self.p.terminate_on_success && (n..2 * n).all(|l| min_dist(world, l, 0..n) < OCCUPIED_DIST)
    }

    fn metric_defs(&self) -> &'static [(&'static str, Agg)] {
        &[
            ("distance", Agg::Mean),
            ("collision", Agg::Sum),
            ("reward", Agg::Mean),
        ]
    }

    fn step_metrics(&self, world: &World, rewards: &[f64], out: &mut [f64]) {
        let (_, sum, _) = self.landmark_terms(world);
        out[0] = sum / self.p.n_agents as f64;
        out[1] = (0..self.p.n_agents)
            .map(|i| self.collisions(world, i, true))
            .sum::<usize>() as f64;
        out[2] = rewards.iter().sum::<f64>() / rewards.len() as f64;
    }
}
