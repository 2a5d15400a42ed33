//! The scenario interface ([`Scenario`], [`ScenarioParams`]) and the helpers scenarios share
//! beyond geometry (which is [`crate::env::geometry`]'s, re-exported here): the checks of their
//! parameters, mpe2's constructor arguments, the predator–prey and formation helpers.

use crate::env::world::{ActionSign, Entity, Integrator, World};
use crate::rng::Pcg64;

pub use crate::env::geometry::{
    AgentSlots, assign, body, bound, landmark_at, landmarks, matched_distances, min_dist, nearest,
    np_norm, np_sum, place_uniform, put_neighbours, put_rel, put_slots, put2, rgb, sq_dist,
};

/// How a per-step metric is folded into an episode value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Agg {
    /// Mean over the episode's steps.
    Mean,
    /// Sum over the episode's steps.
    Sum,
    /// The value at the episode's last step.
    Last,
}

/// One scenario of the particle world: make_world, reset, observation, reward, metrics.
pub trait Scenario: Send + Sync {
    /// Scenario name, as in configs and golden traces (`simple_spread`, ...).
    fn name(&self) -> &'static str;
    /// A fresh world with every entity in place (positions are set by [`Scenario::reset`]).
    fn make_world(&self) -> World;
    /// Agent names in world order.
    fn agent_names(&self) -> Vec<String>;
    /// Partition of the agents into homogeneous groups (`paper-spec.md` §1.1).
    fn groups(&self) -> Vec<Vec<usize>>;
    /// The teams, each of which a config may give its own learner (`[teams.<name>]`): a
    /// partition of the agents. Cooperative scenarios have one team, `agents`.
    fn teams(&self) -> Vec<(&'static str, Vec<usize>)> {
        vec![("agents", (0..self.agent_names().len()).collect())]
    }
    /// Draw a new initial state from `rng` (and clear any per-episode state of the scenario).
    fn reset(&mut self, world: &mut World, rng: &mut Pcg64);
    /// Called once after every world step, before rewards and observations (mpe2's
    /// `post_step`): a scenario with per-episode state (coverage counters, a step count, what
    /// a collector holds) updates it here, and may move the bodies its rules move (a
    /// picked-up treasure).
    fn on_step(&mut self, _world: &mut World) {}
    /// Whether the episode ends here in success (mpe2's `is_terminal`, e.g. `terminate_on_success`):
    /// every agent terminates, unless the step also reached `max_steps` (then it is truncated,
    /// as mpe2 decides).
    fn terminal(&self, _world: &World) -> bool {
        false
    }
    /// Observation length of `agent`.
    fn obs_dim(&self, world: &World, agent: usize) -> usize;
    /// Write the f64 observation of `agent` into `out` (length [`Scenario::obs_dim`]).
    fn observation(&self, world: &World, agent: usize, out: &mut [f64]);
    /// Every agent's reward for the current (post-step) state.
    fn rewards(&self, world: &World, out: &mut [f64]);
    /// The scenario's benchmark data of `agent` (MPE's `benchmark_data`).
    fn benchmark(&self, world: &World, agent: usize) -> Vec<f64>;
    /// Names and folding of the per-step metrics ([`Scenario::step_metrics`]).
    fn metric_defs(&self) -> &'static [(&'static str, Agg)];
    /// Per-step metric values for the current state and the rewards just computed.
    fn step_metrics(&self, world: &World, rewards: &[f64], out: &mut [f64]);
    /// Restore the per-episode state a reset drew but a golden trace does not record (a
    /// goal, a key) from the agents' recorded first observations (`obs[i]`: agent i's f64
    /// observation right after the reset), for the conformance check. Scenarios without such
    /// state have nothing to restore.
    fn restore_hidden(&mut self, _world: &World, _obs: &[Vec<f64>]) -> Result<(), String> {
        Ok(())
    }
    /// The colour (RGB) and opacity a drawing gives landmark `l` (0-based among the
    /// landmarks): MPE's dark grey unless the scenario colours its landmarks.
    fn landmark_colour(&self, _world: &World, _l: usize) -> ([u8; 3], f64) {
        ([64, 64, 64], 1.0)
    }
    /// What a drawing of the state shows beyond the world's bodies (`eamarl render`).
    fn overlay(&self) -> Overlay {
        Overlay::default()
    }
}

/// What every scenario is built with besides its own parameters: the physics options and the
/// episode length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Common {
    pub integrator: Integrator,
    pub action_sign: ActionSign,
    pub max_steps: usize,
}

/// A scenario's parameters (its `[env.<name>]` table), which its file gives the registry
/// (`env/scenarios/mod.rs`): defaults (serde), the checks of its values, its constructor, and
/// what the tools show of it.
pub trait ScenarioParams:
    Clone + Default + PartialEq + std::fmt::Debug + serde::Serialize + serde::de::DeserializeOwned
{
    /// The scenario's name in configs, run summaries and golden traces (`simple_spread`).
    const NAME: &'static str;
    /// The first impossible value, as (key under `env.<name>`, message).
    fn check(&self) -> Result<(), (String, String)>;
    /// The scenario these parameters describe.
    fn build(&self, common: &Common) -> Box<dyn Scenario>;
    /// The parameters of an MPE / mpe2 environment made with the constructor arguments `args`
    /// (a golden trace's `env.kwargs`); `None` for a scenario that is not an MPE one.
    fn from_mpe(_args: &MpeArgs<'_>) -> Option<Result<Self, (String, String)>> {
        None
    }
    /// The parameters of the Python package's module of this scenario made with `kwargs`
    /// (`eamarl.mpe.<module>`, `eamarl.uav_mbs`: the constructor's arguments but
    /// `max_cycles`); default: mpe2's constructor arguments ([`ScenarioParams::from_mpe`]).
    /// The physics the Python package's module runs (mpe2's: its integrator and action signs).
    const PYTHON_PHYSICS: (Integrator, ActionSign) = (Integrator::Mpe2, ActionSign::Mpe2);
    fn from_python(kwargs: &serde_json::Value) -> Option<Result<Self, (String, String)>> {
        Self::from_mpe(&MpeArgs {
            kwargs,
            original: false,
        })
    }
    /// How the tables and figures call the metric column `column` (default: its name with
    /// spaces).
    fn metric_label(column: &str) -> String {
        column.replace('_', " ")
    }
    /// The colour a drawing gives the agents of `team` (MPE's: cooperative agents blue).
    fn team_colour(_team: &str) -> [u8; 3] {
        [89, 89, 217]
    }
}

/// `[env.<name>]` of a scenario whose mpe2 constructor takes no argument of its own (only the
/// episode length and the action and render modes): an empty table, nothing to check, the same
/// scenario from any mpe2 arguments. `build` makes the scenario from the [`Common`] options;
/// further items (a `team_colour`) go into the `ScenarioParams` impl.
#[macro_export]
macro_rules! no_params {
    ($params:ident, $name:literal, |$c:ident| $build:expr $(, $item:item)* $(,)?) => {
        #[doc = concat!("`[env.", $name, "]`: the scenario has no parameters (mpe2's constructor \
            takes only the episode length and the action and render modes).")]
        #[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        pub struct $params {}

        impl $crate::env::scenario::ScenarioParams for $params {
            const NAME: &'static str = $name;

            fn check(&self) -> Result<(), (String, String)> {
                Ok(())
            }

            fn build(&self, $c: &$crate::env::scenario::Common) -> Box<dyn Scenario> {
                Box::new($build)
            }

            fn from_mpe(
                _a: &$crate::env::scenario::MpeArgs<'_>,
            ) -> Option<Result<Self, (String, String)>> {
                Some(Ok(Self {}))
            }

            $($item)*
        }
    };
}

/// Counts of a scenario's parameters (agents, landmarks, …) each in its range, as
/// (key, value, range); else the (key, message) that refuses the first that is not.
pub fn check_counts(
    counts: &[(&str, usize, std::ops::RangeInclusive<usize>)],
) -> Result<(), (String, String)> {
    for (key, n, range) in counts {
        if !range.contains(n) {
            return Err((key.to_string(), format!("{n} is outside {range:?}")));
        }
    }
    Ok(())
}

/// mpe2's neighbour limits (`num_agent_neighbors`, `num_landmark_neighbors`): unset, or
/// 1..=64; else the (key, message) that refuses the first that is not.
pub fn check_neighbours(limits: &[(&str, Option<usize>)]) -> Result<(), (String, String)> {
    let set: Vec<_> = limits
        .iter()
        .filter_map(|&(key, n)| n.map(|n| (key, n, 1..=64)))
        .collect();
    check_counts(&set)
}

/// A `[0, 1]` weight (`local_ratio`) or the (key, message) that refuses it.
pub fn check_ratio(key: &str, x: f64) -> Result<(), (String, String)> {
    if (0.0..=1.0).contains(&x) {
        Ok(())
    } else {
        Err((key.into(), format!("{x} is outside [0, 1]")))
    }
}

/// The speaking agents of MPE's communication scenarios (crypto, reference): named `names`, of
/// radius `size`, colliding with nothing, none silent; `movable: false` pins them too.
pub fn speakers(names: &[String], size: f64, movable: bool) -> Vec<(Entity, bool)> {
    names
        .iter()
        .map(|n| {
            let mut e = Entity::agent(n, size);
            e.collide = false;
            e.movable = movable;
            (e, false)
        })
        .collect()
}

/// The agents of a predator–prey scenario (tag, world_comm): the adversaries first, then the
/// good agents, as MPE orders them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PredatorPrey {
    pub adversaries: usize,
    pub good: usize,
}

impl PredatorPrey {
    pub fn n_agents(self) -> usize {
        self.adversaries + self.good
    }

    pub fn is_adversary(self, i: usize) -> bool {
        i < self.adversaries
    }

    /// The adversaries' indices.
    pub fn adversaries(self) -> std::ops::Range<usize> {
        0..self.adversaries
    }

    /// The good agents' indices.
    pub fn goods(self) -> std::ops::Range<usize> {
        self.adversaries..self.n_agents()
    }

    /// Colliding (good, adversary) pairs in the world: how many were caught.
    pub fn caught(self, world: &World) -> usize {
        self.goods()
            .map(|g| {
                self.adversaries()
                    .filter(|&a| world.is_collision(g, a))
                    .count()
            })
            .sum()
    }

    /// The benchmark data of `agent`: the good agents it touches if it is an adversary, else 0.
    pub fn benchmark(self, world: &World, agent: usize) -> Vec<f64> {
        let hits = if self.is_adversary(agent) {
            self.goods()
                .filter(|&g| world.is_collision(g, agent))
                .count()
        } else {
            0
        };
        vec![hits as f64]
    }

    /// The per-step metrics: caught pairs, the good agents' mean reward, the adversaries' mean
    /// reward.
    pub fn metrics(self, world: &World, rewards: &[f64], out: &mut [f64]) {
        let (adv, good) = rewards.split_at(self.adversaries);
        out[0] = self.caught(world) as f64;
        out[1] = good.iter().sum::<f64>() / good.len() as f64;
        out[2] = adv.iter().sum::<f64>() / adv.len() as f64;
    }
}

/// MPE's predator-prey colours: predators/adversaries red, prey/good agents green.
pub fn predator_prey_colour(team: &str) -> [u8; 3] {
    match team {
        "predators" | "adversaries" => [217, 89, 89],
        _ => [89, 217, 89],
    }
}

/// The predator-prey scenarios' team rewards by team (MPE's `agent` is the prey, `adversary`
/// the predators).
pub fn predator_prey_label(column: &str) -> String {
    match column {
        "agent_reward" => "prey reward".into(),
        "adversary_reward" => "predator reward".into(),
        _ => column.replace('_', " "),
    }
}

/// The keyword arguments of an MPE (`original`) or mpe2 environment constructor, as a golden
/// trace records them; errors are (key, message) with the key as `env.kwargs.<name>`.
pub struct MpeArgs<'a> {
    pub kwargs: &'a serde_json::Value,
    /// The original MPE (openai's multiagent-particle-envs) rather than mpe2.
    pub original: bool,
}

impl MpeArgs<'_> {
    fn key(name: &str) -> String {
        format!("env.kwargs.{name}")
    }

    /// A whole-number argument, or `default` where the constructor was not given it.
    pub fn usize(&self, name: &str, default: usize) -> Result<usize, (String, String)> {
        match self.kwargs.get(name) {
            None => Ok(default),
            Some(v) => v
                .as_u64()
                .map(|x| x as usize)
                .ok_or_else(|| (Self::key(name), "not a non-negative integer".to_string())),
        }
    }

    /// A true/false argument, or `default` where the constructor was not given it.
    pub fn bool(&self, name: &str, default: bool) -> Result<bool, (String, String)> {
        match self.kwargs.get(name) {
            None => Ok(default),
            Some(v) => v
                .as_bool()
                .ok_or_else(|| (Self::key(name), "not true or false".to_string())),
        }
    }

    /// A whole-number argument that may be absent or `None` (null).
    pub fn opt_usize(&self, name: &str) -> Result<Option<usize>, (String, String)> {
        match self.kwargs.get(name) {
            None | Some(serde_json::Value::Null) => Ok(None),
            Some(_) => self.usize(name, 0).map(Some),
        }
    }

    /// A number argument the constructor must have been given.
    pub fn f64(&self, name: &str) -> Result<f64, (String, String)> {
        self.kwargs
            .get(name)
            .ok_or_else(|| (Self::key(name), "missing".to_string()))?
            .as_f64()
            .ok_or_else(|| (Self::key(name), "not a number".to_string()))
    }
}

/// Scenario state that is not a body of the world: points of interest (UAV-MBS's PoIs, with
/// whether each is covered now) and the radius each agent covers.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overlay {
    pub points: Vec<([f64; 2], bool)>,
    pub agent_radius: Option<f64>,
}

/// The matched-target scenarios' state (formation, line): each agent's distance to the target
/// an optimal assignment matched it to in the latest state (mpe2's `global_reward` matches once
/// per step), and what both scenarios compute from it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Matching {
    dists: Vec<f64>,
}

impl Matching {
    /// Formation's and line's metrics: the mean matched distance, whether every agent is
    /// within 0.05 of its target at the episode's end, the shared reward.
    pub const METRICS: &'static [(&'static str, Agg)] = &[
        ("distance", Agg::Mean),
        ("success", Agg::Last),
        ("reward", Agg::Mean),
    ];

    /// Success: every agent within this of its matched target (`terminate_on_success`).
    pub const SUCCESS: f64 = 0.05;

    /// A new episode: nothing matched yet.
    pub fn clear(&mut self) {
        self.dists.clear();
    }

    /// Match the agents to `targets` in the world's new state.
    pub fn update(&mut self, world: &World, targets: &[[f64; 2]]) {
        self.dists = matched_distances(world, targets);
    }

    /// mpe2's formation reward: `−mean(clip(d, 0, 2))`, shared by every agent
    /// (`local_ratio = 0`: `g·(1 − 0) + 0·0`).
    pub fn reward(&self) -> f64 {
        let clipped: Vec<f64> = self.dists.iter().map(|x| x.clamp(0.0, 2.0)).collect();
        let g = -(np_sum(&clipped) / self.dists.len() as f64);
        g * (1.0 - 0.0) + 0.0 * 0.0
    }

    /// Every agent within [`Matching::SUCCESS`] of its matched target.
    pub fn success(&self) -> bool {
        self.dists.iter().all(|&d| d < Self::SUCCESS)
    }

    /// [`Matching::METRICS`] now, with the step's `rewards`.
    pub fn metrics(&self, rewards: &[f64], out: &mut [f64]) {
        out[0] = self.dists.iter().sum::<f64>() / self.dists.len() as f64;
        out[1] = f64::from(u8::from(self.success()));
        out[2] = rewards[0];
    }
}
