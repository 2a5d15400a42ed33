//! Multi-agent environments on the particle world, with a PettingZoo-parallel-like API.
//!
//! Observations, rewards and actions are flat per-agent blocks in a fixed agent order; the
//! [`EnvSpec`] gives each agent's offsets. Episodes are truncated after `max_steps` world
//! steps, as MPE does, or end earlier where a scenario says so (mpe2's `terminate_on_success`).

pub mod geometry;
pub mod npexp;
pub mod scenario;
pub mod scenarios;
pub mod world;

use crate::rng::Pcg64;
use scenario::{Agg, Scenario};
use world::{ActionScalar, World};

/// Static description of an environment.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvSpec {
    pub scenario: String,
    pub agent_names: Vec<String>,
    pub obs_dims: Vec<usize>,
    pub act_dims: Vec<usize>,
    /// How each agent's actor output becomes its action columns.
    pub act_heads: Vec<ActionHead>,
    /// Start of each agent's block in a flat observation vector.
    pub obs_offsets: Vec<usize>,
    /// Start of each agent's block in a flat action vector.
    pub act_offsets: Vec<usize>,
    /// Homogeneous groups of agent indices.
    pub groups: Vec<Vec<usize>>,
    /// Teams (name, members), each of which may have its own learner.
    pub teams: Vec<(String, Vec<usize>)>,
    /// Per team (as `teams`): its agents pursue one goal, so a team learner (QMIX, VDN) may
    /// train them on their summed reward. False for a team whose agents compete (the two
    /// players of a game put in one team); a team learner refuses such a team.
    pub cooperative: Vec<bool>,
    /// Per-episode metric names with their folding.
    pub metrics: Vec<(&'static str, Agg)>,
    pub max_steps: usize,
}

/// How an agent's actor output becomes its action columns.
#[derive(Clone, Debug, PartialEq)]
pub enum ActionHead {
    /// Soft categoricals, one Gumbel-softmax per segment (the segments sum to the agent's
    /// action size): MPE's actions (the world reads and executes the soft vector).
    Soft(Vec<usize>),
    /// Categoricals executed as one choice per segment: a Python env's `Discrete` /
    /// `MultiDiscrete`. The action is the one-hot of each segment's Gumbel-max sample (its
    /// argmax when greedy), which is what the env executes and what the buffer stores; the
    /// actor's gradient flows through the soft sample (straight-through Gumbel-softmax).
    Hard(Vec<usize>),
    /// Every column `tanh(x)` in [−1, 1], explored with clipped Gaussian noise (the DDPG
    /// convention): a Python env's `Box`, scaled to its bounds on the way to the env.
    Tanh,
}

impl ActionHead {
    /// A uniform action over this head's space into `out` (its columns): per segment of a
    /// categorical head the one-hot of a uniform choice (one draw each), for a bounded head
    /// every column uniform in [−1, 1) (one draw each: the env's bounds, scaled).
    pub fn uniform(&self, rng: &mut crate::rng::Pcg64, out: &mut [f32]) {
        match self {
            ActionHead::Soft(segments) | ActionHead::Hard(segments) => {
                out.fill(0.0);
                let mut at = 0;
                for &k in segments {
                    out[at + rng.below(k as u64) as usize] = 1.0;
                    at += k;
                }
            }
            ActionHead::Tanh => {
                for x in out {
                    *x = (2.0 * rng.next_double() - 1.0) as f32;
                }
            }
        }
    }
}

impl EnvSpec {
    /// The first rule of a spec this one breaks, as one line (what [`Environment`] requires of
    /// its spec): per-agent lists of one length, offsets laid end to end, groups and teams each
    /// a partition of the agents (one `cooperative` flag per team), at least one metric,
    /// `max_steps` ≥ 1.
    pub fn check(&self) -> Result<(), String> {
        let n = self.n_agents();
        let name = &self.scenario;
        if n == 0 {
            return Err(format!("{name}: the spec has no agents"));
        }
        for (what, len) in [
            ("obs_dims", self.obs_dims.len()),
            ("act_dims", self.act_dims.len()),
            ("act_heads", self.act_heads.len()),
            ("obs_offsets", self.obs_offsets.len()),
            ("act_offsets", self.act_offsets.len()),
        ] {
            if len != n {
                return Err(format!(
                    "{name}: spec.{what} has {len} entries for {n} agents"
                ));
            }
        }
        if self.obs_offsets != offsets(&self.obs_dims)
            || self.act_offsets != offsets(&self.act_dims)
        {
            return Err(format!(
                "{name}: spec.obs_offsets / act_offsets are not the dims laid end to end \
                 (env::offsets)"
            ));
        }
        let partition = |what: &str, sets: Vec<&Vec<usize>>| {
            let mut seen = vec![0usize; n];
            for &i in sets.iter().flat_map(|s| s.iter()) {
                match seen.get_mut(i) {
                    Some(c) => *c += 1,
                    None => return Err(format!("{name}: spec.{what} names agent {i} of {n}")),
                }
            }
            match seen.iter().position(|&c| c != 1) {
                Some(i) => Err(format!(
                    "{name}: spec.{what} hold agent {i} {} times: they must cover every agent once",
                    seen[i]
                )),
                None => Ok(()),
            }
        };
        partition("groups", self.groups.iter().collect())?;
        partition("teams", self.teams.iter().map(|(_, m)| m).collect())?;
        if self.cooperative.len() != self.teams.len() {
            return Err(format!(
                "{name}: spec.cooperative has {} entries for {} teams",
                self.cooperative.len(),
                self.teams.len()
            ));
        }
        if self.metrics.is_empty() {
            return Err(format!(
                "{name}: spec.metrics is empty: an env reports at least one per-episode metric"
            ));
        }
        if self.max_steps == 0 {
            return Err(format!("{name}: spec.max_steps is 0"));
        }
        Ok(())
    }

    pub fn n_agents(&self) -> usize {
        self.agent_names.len()
    }
    pub fn total_obs(&self) -> usize {
        self.obs_dims.iter().sum()
    }
    pub fn total_act(&self) -> usize {
        self.act_dims.iter().sum()
    }
}

/// The start of each block of sizes `dims` laid end to end (a spec's offsets).
pub fn offsets(dims: &[usize]) -> Vec<usize> {
    dims.iter()
        .scan(0, |acc, d| {
            let o = *acc;
            *acc += d;
            Some(o)
        })
        .collect()
}

/// Result of one [`Env::step`], borrowing the env's buffers.
#[derive(Debug)]
pub struct StepOutput<'a> {
    /// Flat f64 observations of all agents ([`EnvSpec::obs_offsets`]).
    pub observations: &'a [f64],
    pub rewards: &'a [f64],
    /// Per agent: it reached a terminal state (its `done` in the buffer: its value is not
    /// bootstrapped past this step; MPE never terminates). The episode ends when any agent
    /// terminates, and the others' transitions still bootstrap.
    pub terminated: &'a [bool],
    /// The episode was cut off (MPE: it reached `max_steps`).
    pub truncated: bool,
}

impl StepOutput<'_> {
    /// Whether the episode ends here: some agent terminated, or it was truncated.
    pub fn ended(&self) -> bool {
        self.truncated || self.terminated.iter().any(|&t| t)
    }
}

/// An environment failed (a Python env raised, or broke the contract eamarl trains on): what
/// and where, in one line.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct EnvError(pub String);

/// What the training loop and evaluation step: eamarl's particle worlds ([`Env`]), through
/// the Python package any PettingZoo parallel env, or a Rust program's own
/// ([`crate::run::own::OwnEnv`]). Observations, rewards and actions are flat blocks as [`EnvSpec`]
/// lays them out; actions are what the actors output (soft vectors, tanh values), each env
/// turning them into its own kind of action.
///
/// The rules an environment keeps (the library checks each, with one line naming it):
/// - its spec passes [`EnvSpec::check`] (teams cover every agent, at least one metric, …);
/// - an episode ends by the step `spec.max_steps` at the latest: that step returns
///   `truncated` (or some agent terminated before);
/// - every random draw of `reset` and `step` comes from the env's own reset RNG, the one
///   [`Environment::rng`] returns and [`Environment::set_rng`] replaces: checkpoints save it,
///   so a resumed run redoes the same resets. `reset(Some(seed))` re-seeds it first
///   (`Pcg64::from_seed_u64(seed)`), so the same seed gives the same episode whatever came
///   before;
/// - `step_metrics` returns one value per `spec.metrics` entry.
///
/// # Example
///
/// A built-in scenario behind the trait, as a run makes it: reset with a seed, then every
/// agent's action (flat, `spec.act_offsets`) each step until the episode ends. A Rust user's
/// own env implements the same methods (`examples/own_env.rs` trains one).
///
/// ```
/// use eamarl::config::RunConfig;
///
/// let text = "name = \"doc\"\n[env]\nscenario = \"simple_spread\"\n";
/// let run = RunConfig::from_toml(text, "doc.toml")?.resolve("doc.toml")?;
/// let mut env = run.make_env(7)?;
/// let spec = env.spec().clone();
/// assert_eq!((spec.n_agents(), spec.total_act()), (3, 15)); // 3 agents, 5 movement choices each
/// let first = env.reset(Some(7))?.to_vec();
/// assert_eq!(first.len(), spec.total_obs());
/// assert_eq!(env.reset(Some(7))?, &first[..], "the same seed, the same episode");
/// let (mut steps, mut reward) = (0, 0.0);
/// loop {
///     let out = env.step(&vec![0.2f32; spec.total_act()])?;
///     reward += out.rewards.iter().sum::<f64>();
///     steps += 1;
///     if out.ended() {
///         break;
///     }
/// }
/// assert_eq!(steps, spec.max_steps); // spread's episodes are truncated at 25 steps
/// assert!(reward < 0.0); // its reward is minus the distances (and collisions)
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub trait Environment: Send {
    fn spec(&self) -> &EnvSpec;
    /// Start a new episode: `Some(seed)` re-seeds the reset RNG first, `None` continues its
    /// stream. Returns the flat observations.
    fn reset(&mut self, seed: Option<u64>) -> Result<&[f64], EnvError>;
    /// Apply every agent's action (flat, [`EnvSpec::act_offsets`]) and advance one step.
    fn step(&mut self, actions: &[f32]) -> Result<StepOutput<'_>, EnvError>;
    /// The current flat observations.
    fn observations(&self) -> &[f64];
    /// Per-step metric values for the last step ([`EnvSpec::metrics`]).
    fn step_metrics(&mut self) -> &[f64];
    /// The reset RNG (saved in checkpoints, so that a resume redoes the same reset).
    fn rng(&self) -> &Pcg64;
    fn set_rng(&mut self, rng: Pcg64);
    /// The particle world behind it, for drawing (`None`: not one of eamarl's worlds).
    fn particles(&self) -> Option<&Env> {
        None
    }
}

/// An environment held to the episode-length rule of [`Environment`]: a step that reaches
/// `spec.max_steps` without ending the episode is an error naming the env, not an episode that
/// runs on. Every env a run makes is wrapped in one ([`crate::config::Resolved::make_env`]).
pub struct Ruled {
    inner: Box<dyn Environment>,
    /// Steps into the current episode.
    t: usize,
    max_steps: usize,
    name: String,
}

impl Ruled {
    pub fn new(inner: Box<dyn Environment>) -> Self {
        let spec = inner.spec();
        Self {
            t: 0,
            max_steps: spec.max_steps,
            name: spec.scenario.clone(),
            inner,
        }
    }
}

impl Environment for Ruled {
    fn spec(&self) -> &EnvSpec {
        self.inner.spec()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<&[f64], EnvError> {
        self.t = 0;
        self.inner.reset(seed)
    }
    fn step(&mut self, actions: &[f32]) -> Result<StepOutput<'_>, EnvError> {
        self.t += 1;
        let out = self.inner.step(actions)?;
        if self.t >= self.max_steps && !out.ended() {
            return Err(EnvError(format!(
                "{}: step {} of an episode ended nothing: an Environment truncates its \
                 episodes at spec.max_steps = {}",
                self.name, self.t, self.max_steps
            )));
        }
        Ok(out)
    }
    fn observations(&self) -> &[f64] {
        self.inner.observations()
    }
    fn step_metrics(&mut self) -> &[f64] {
        self.inner.step_metrics()
    }
    fn rng(&self) -> &Pcg64 {
        self.inner.rng()
    }
    fn set_rng(&mut self, rng: Pcg64) {
        self.inner.set_rng(rng)
    }
    fn particles(&self) -> Option<&Env> {
        self.inner.particles()
    }
}

impl Environment for Env {
    fn spec(&self) -> &EnvSpec {
        Env::spec(self)
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<&[f64], EnvError> {
        Ok(Env::reset(self, seed))
    }
    fn step(&mut self, actions: &[f32]) -> Result<StepOutput<'_>, EnvError> {
        Ok(Env::step(self, actions))
    }
    fn observations(&self) -> &[f64] {
        Env::observations(self)
    }
    fn step_metrics(&mut self) -> &[f64] {
        Env::step_metrics(self)
    }
    fn rng(&self) -> &Pcg64 {
        Env::rng(self)
    }
    fn set_rng(&mut self, rng: Pcg64) {
        Env::set_rng(self, rng)
    }
    fn particles(&self) -> Option<&Env> {
        Some(self)
    }
}

/// An environment: one scenario on one world, with its own seeded reset RNG.
pub struct Env {
    scenario: Box<dyn Scenario>,
    pub world: World,
    spec: EnvSpec,
    rng: Pcg64,
    obs: Vec<f64>,
    rewards: Vec<f64>,
    /// Per agent: terminated at the last step (all or none: a scenario's `terminal`).
    terminated: Vec<bool>,
    metric_step: Vec<f64>,
    t: usize,
}

impl Env {
    pub fn new(scenario: Box<dyn Scenario>, max_steps: usize, seed: u64) -> Self {
        let world = scenario.make_world();
        let n = world.n_agents();
        let obs_dims: Vec<usize> = (0..n).map(|i| scenario.obs_dim(&world, i)).collect();
        let act_dims: Vec<usize> = (0..n).map(|i| world.action_dim(i)).collect();
        let act_heads = (0..n)
            .map(|i| ActionHead::Soft(world.action_segments(i)))
            .collect();
        let spec = EnvSpec {
            scenario: scenario.name().to_string(),
            agent_names: scenario.agent_names(),
            obs_offsets: offsets(&obs_dims),
            act_offsets: offsets(&act_dims),
            obs_dims,
            act_dims,
            act_heads,
            groups: scenario.groups(),
            teams: scenario
                .teams()
                .into_iter()
                .map(|(t, m)| (t.to_string(), m))
                .collect(),
            // every team of an MPE scenario pursues one goal: spread's agents cover the
            // landmarks together, tag's predators catch and its prey flee as sides
            cooperative: vec![true; scenario.teams().len()],
            metrics: scenario.metric_defs().to_vec(),
            max_steps,
        };
        let mut env = Self {
            obs: vec![0.0; spec.total_obs()],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            metric_step: vec![0.0; spec.metrics.len()],
            scenario,
            world,
            spec,
            rng: Pcg64::from_seed_u64(seed),
            t: 0,
        };
        env.reset(Some(seed));
        env
    }

    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    pub fn scenario(&self) -> &dyn Scenario {
        self.scenario.as_ref()
    }

    /// Let the scenario restore what its reset drew but a trace does not record from the
    /// agents' recorded first observations ([`Scenario::restore_hidden`]).
    pub fn restore_hidden(&mut self, first_obs: &[Vec<f64>]) -> Result<(), String> {
        self.scenario.restore_hidden(&self.world, first_obs)
    }

    /// The reset RNG (saved in checkpoints).
    pub fn rng(&self) -> &Pcg64 {
        &self.rng
    }

    pub fn set_rng(&mut self, rng: Pcg64) {
        self.rng = rng;
    }

    /// Steps taken in the current episode.
    pub fn t(&self) -> usize {
        self.t
    }

    /// Start a new episode. `Some(seed)` re-seeds the reset RNG (as MPE2's `reset(seed)`),
    /// `None` continues its stream. Returns the flat observations.
    pub fn reset(&mut self, seed: Option<u64>) -> &[f64] {
        if let Some(s) = seed {
            self.rng = Pcg64::from_seed_u64(s);
        }
        self.scenario.reset(&mut self.world, &mut self.rng);
        self.t = 0;
        self.observe();
        &self.obs
    }

    /// Recompute the observations from the current world state.
    pub fn observe(&mut self) {
        for i in 0..self.spec.n_agents() {
            let o = self.spec.obs_offsets[i];
            let out = &mut self.obs[o..o + self.spec.obs_dims[i]];
            self.scenario.observation(&self.world, i, out);
        }
    }

    /// Apply every agent's action (flat, [`EnvSpec::act_offsets`]) and advance one step.
    pub fn step<S: ActionScalar>(&mut self, actions: &[S]) -> StepOutput<'_> {
        for i in 0..self.spec.n_agents() {
            let o = self.spec.act_offsets[i];
            self.set_action(i, &actions[o..o + self.spec.act_dims[i]]);
        }
        self.advance()
    }

    /// Set agent `i`'s action (its [`EnvSpec::act_dims`] entries) for the next [`Env::advance`];
    /// each agent's in its own scalar type, as mpe2 takes each agent's array as given.
    pub fn set_action<S: ActionScalar>(&mut self, i: usize, action: &[S]) {
        self.world.set_action(i, action);
    }

    /// Advance one step with the actions set by [`Env::set_action`].
    pub fn advance(&mut self) -> StepOutput<'_> {
        self.world.step();
        self.scenario.on_step(&mut self.world);
        self.t += 1;
        self.scenario.rewards(&self.world, &mut self.rewards);
        self.observe();
        let truncated = self.t >= self.spec.max_steps;
        let terminal = !truncated && self.scenario.terminal(&self.world);
        self.terminated.iter_mut().for_each(|d| *d = terminal);
        StepOutput {
            observations: &self.obs,
            rewards: &self.rewards,
            terminated: &self.terminated,
            truncated,
        }
    }

    pub fn observations(&self) -> &[f64] {
        &self.obs
    }

    pub fn obs(&self, agent: usize) -> &[f64] {
        let o = self.spec.obs_offsets[agent];
        &self.obs[o..o + self.spec.obs_dims[agent]]
    }

    pub fn rewards(&self) -> &[f64] {
        &self.rewards
    }

    pub fn benchmark(&self, agent: usize) -> Vec<f64> {
        self.scenario.benchmark(&self.world, agent)
    }

    /// Per-step metric values for the last step ([`EnvSpec::metrics`]).
    pub fn step_metrics(&mut self) -> &[f64] {
        self.scenario
            .step_metrics(&self.world, &self.rewards, &mut self.metric_step);
        &self.metric_step
    }
}

/// Folds per-step metric values into per-episode values.
#[derive(Clone, Debug)]
pub struct EpisodeMetrics {
    aggs: Vec<Agg>,
    acc: Vec<f64>,
    steps: usize,
}

impl EpisodeMetrics {
    pub fn new(spec: &EnvSpec) -> Self {
        Self {
            aggs: spec.metrics.iter().map(|m| m.1).collect(),
            acc: vec![0.0; spec.metrics.len()],
            steps: 0,
        }
    }

    pub fn add_step(&mut self, values: &[f64]) {
        for ((a, v), agg) in self.acc.iter_mut().zip(values).zip(&self.aggs) {
            match agg {
                Agg::Last => *a = *v,
                Agg::Mean | Agg::Sum => *a += v,
            }
        }
        self.steps += 1;
    }

    /// The episode's values; resets the accumulator.
    pub fn finish(&mut self) -> Vec<f64> {
        let steps = self.steps.max(1) as f64;
        let out = self
            .acc
            .iter()
            .zip(&self.aggs)
            .map(|(v, agg)| match agg {
                Agg::Mean => v / steps,
                Agg::Sum | Agg::Last => *v,
            })
            .collect();
        self.acc.iter_mut().for_each(|a| *a = 0.0);
        self.steps = 0;
        out
    }
}
