//! Bring your own environment: a PettingZoo `ParallelEnv` as an [`Environment`] of eamarl's
//! trainer, stepped through Python callbacks ([`PyEnv`]). Its spaces are read in
//! [`crate::spaces`], its constructor found in [`crate::factory`], and `eamarl.train`,
//! `eamarl.evaluate` and `Policy.load` call [`crate::entry`].
//!
//! The contract, checked where it is read (each break is one Python exception, never a crash):
//! every agent of `possible_agents` has a flat `Box` observation space and a `Discrete`,
//! `MultiDiscrete` or bounded `Box` action space; every reset and step returns a dict entry for
//! every agent (eamarl's transitions are joint); observations and rewards are finite. An
//! episode ends when any agent terminates or is truncated, or after `env.max_steps` steps;
//! each agent's stored `done` is its own termination (the others still bootstrap). Each reset
//! seeds the env with a number drawn from the run's own reset RNG, so a run and its resume see
//! the same episodes.

use std::sync::{Arc, Mutex};

use numpy::PyReadonlyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use eamarl::config::PythonEnvConfig;
use eamarl::env::scenario::Agg;
use eamarl::env::{EnvError, EnvSpec, Environment, StepOutput, offsets};
use eamarl::rng::Pcg64;

use crate::spaces::{ActSpace, act_space, env_actions, obs_dim, spaces_module};

/// The Python exception that stopped a run (the env's own, or the contract break eamarl found),
/// kept for the caller to raise once training has returned.
pub type Failure = Arc<Mutex<Option<PyErr>>>;

/// Keep `e` in `failure` unless an earlier exception is there (the first one stopped the run),
/// and give the trainer its one line `msg`.
pub(crate) fn keep(failure: &Failure, e: PyErr, msg: String) -> EnvError {
    let mut slot = failure.lock().unwrap_or_else(|p| p.into_inner());
    if slot.is_none() {
        *slot = Some(e);
    }
    EnvError(msg)
}

/// The exception `failure` kept, taken out.
pub(crate) fn kept(failure: &Failure) -> Option<PyErr> {
    failure.lock().unwrap_or_else(|p| p.into_inner()).take()
}

/// A metric name that lives as long as the program (the spec's names are `&'static str`): each
/// distinct name is leaked once.
pub(crate) fn intern(name: String) -> &'static str {
    static NAMES: Mutex<Vec<&'static str>> = Mutex::new(Vec::new());
    let mut names = NAMES.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(n) = names.iter().find(|n| **n == name) {
        return n;
    }
    let n: &'static str = Box::leak(name.into_boxed_str());
    names.push(n);
    n
}

/// A PettingZoo parallel env as an eamarl environment.
pub struct PyEnv {
    env: Py<PyAny>,
    spec: EnvSpec,
    spaces: Vec<ActSpace>,
    /// Each agent's team index (the per-team reward metrics).
    team_of: Vec<usize>,
    n_teams: usize,
    /// The agents with multi-dimensional observations and their shapes (flattened row-major).
    obs_shapes: std::collections::BTreeMap<String, Vec<usize>>,
    rng: Pcg64,
    obs: Vec<f64>,
    rewards: Vec<f64>,
    /// Per agent: its `terminations` entry of the last step.
    terminated: Vec<bool>,
    metric_step: Vec<f64>,
    /// Steps in this episode, and episodes started (for error messages).
    t: usize,
    episode: usize,
    failure: Failure,
}

/// The agents `list` names, as indices into `names`, each marked in `taken`: an unknown name,
/// or an agent already taken (twice in this list, or in an earlier list of `what`), is an error.
pub(crate) fn claim(
    what: &str,
    list: &[String],
    names: &[String],
    taken: &mut [bool],
) -> PyResult<Vec<usize>> {
    let mut out = Vec::with_capacity(list.len());
    for a in list {
        let i = names.iter().position(|n| n == a).ok_or_else(|| {
            PyValueError::new_err(format!(
                "{what}: no agent {a:?} (the env's agents are {names:?})"
            ))
        })?;
        if std::mem::replace(&mut taken[i], true) {
            return Err(PyValueError::new_err(format!(
                "{what}: agent {a:?} is named twice (an agent belongs to one of them)"
            )));
        }
        out.push(i);
    }
    Ok(out)
}

/// The EA groups of `cfg`: named, disjoint, each of one observation and one action space; the
/// agents of no group each a group of one.
fn groups_of(
    cfg: &PythonEnvConfig,
    names: &[String],
    obs_spaces: &[Bound<'_, PyAny>],
    act_spaces: &[Bound<'_, PyAny>],
) -> PyResult<Vec<Vec<usize>>> {
    let mut grouped = vec![false; names.len()];
    let mut groups = Vec::new();
    for g in &cfg.groups {
        let idx = claim("groups", g, names, &mut grouped)?;
        for &i in &idx {
            let j = idx[0];
            for (what, s) in [("observation", obs_spaces), ("action", act_spaces)] {
                if !s[i].eq(&s[j])? {
                    return Err(PyValueError::new_err(format!(
                        "groups: {:?} and {:?} have different {what} spaces ({} vs {}): EA \
                         shuffles only interchangeable agents",
                        names[j], names[i], s[j], s[i]
                    )));
                }
            }
        }
        groups.push(idx);
    }
    groups.extend((0..names.len()).filter(|&i| !grouped[i]).map(|i| vec![i]));
    Ok(groups)
}

/// The teams of `cfg` (a partition of the agents, one team by default) and whether each is
/// cooperative (not named in `competitive`).
#[allow(clippy::type_complexity)]
fn teams_of(
    cfg: &PythonEnvConfig,
    names: &[String],
) -> PyResult<(Vec<(String, Vec<usize>)>, Vec<bool>)> {
    let teams: Vec<(String, Vec<usize>)> = if cfg.teams.is_empty() {
        vec![("agents".to_string(), (0..names.len()).collect())]
    } else {
        let mut teamed = vec![false; names.len()];
        let mut out = Vec::new();
        for (t, members) in &cfg.teams {
            out.push((t.clone(), claim("teams", members, names, &mut teamed)?));
        }
        if let Some(i) = teamed.iter().position(|t| !t) {
            return Err(PyValueError::new_err(format!(
                "teams: agent {:?} is in no team (teams must cover every agent)",
                names[i]
            )));
        }
        out
    };
    let mut cooperative = vec![true; teams.len()];
    for t in &cfg.competitive {
        let Some(k) = teams.iter().position(|(name, _)| name == t) else {
            let known: Vec<&str> = teams.iter().map(|(name, _)| name.as_str()).collect();
            return Err(PyValueError::new_err(format!(
                "competitive: {t:?} is not a team (the teams are {})",
                known.join(", ")
            )));
        };
        cooperative[k] = false;
    }
    Ok((teams, cooperative))
}

/// A Python env's metrics: the summed reward, each team's with several teams, the length.
fn metrics_of(teams: &[(String, Vec<usize>)]) -> Vec<(&'static str, Agg)> {
    let mut metrics = vec![("reward", Agg::Sum)];
    if teams.len() > 1 {
        let each = teams
            .iter()
            .map(|(t, _)| (intern(format!("{t}_reward")), Agg::Sum));
        metrics.extend(each);
    }
    metrics.push(("length", Agg::Sum));
    metrics
}

impl PyEnv {
    /// `factory(**kwargs)`, checked against the contract, its spec built from `cfg` (groups and
    /// teams by agent name) and `max_steps`, reset with `seed`.
    pub fn new(
        py: Python<'_>,
        factory: &Bound<'_, PyAny>,
        cfg: &PythonEnvConfig,
        max_steps: usize,
        seed: u64,
        failure: Failure,
    ) -> PyResult<Self> {
        let kwargs = kwargs_dict(py, &cfg.kwargs)?;
        let env = factory.call((), Some(&kwargs))?;
        let names: Vec<String> = env
            .getattr("possible_agents")
            .map_err(|_| {
                PyValueError::new_err(format!(
                    "{}: the env has no possible_agents: eamarl trains on PettingZoo ParallelEnvs",
                    cfg.factory
                ))
            })?
            .extract()?;
        if names.is_empty() {
            return Err(PyValueError::new_err(format!(
                "{}: possible_agents is empty",
                cfg.factory
            )));
        }
        let spaces_mod = spaces_module(py)?;
        let mut obs_spaces = Vec::with_capacity(names.len());
        let mut act_spaces = Vec::with_capacity(names.len());
        let (mut obs_dims, mut spaces) = (Vec::new(), Vec::new());
        let mut shapes = std::collections::BTreeMap::new();
        for n in &names {
            let os = env.call_method1("observation_space", (n,))?;
            let as_ = env.call_method1("action_space", (n,))?;
            let (dim, shape) = obs_dim(&spaces_mod, n, &os)?;
            if shape.len() != 1 {
                shapes.insert(n.clone(), shape);
            }
            obs_dims.push(dim);
            spaces.push(act_space(&spaces_mod, n, &as_)?);
            obs_spaces.push(os);
            act_spaces.push(as_);
        }
        // the shapes flattened must be the ones the run recorded (where it recorded any)
        if !cfg.obs_shapes.is_empty() && cfg.obs_shapes != shapes {
            return Err(PyValueError::new_err(format!(
                "{}: the env's multi-dimensional observations are {shapes:?}, the run recorded \
                 {:?} (env.python.obs_shapes): not the env it was trained on",
                cfg.factory, cfg.obs_shapes
            )));
        }
        let groups = groups_of(cfg, &names, &obs_spaces, &act_spaces)?;
        let (teams, cooperative) = teams_of(cfg, &names)?;
        let mut team_of = vec![0; names.len()];
        for (k, (_, members)) in teams.iter().enumerate() {
            for &i in members {
                team_of[i] = k;
            }
        }
        let metrics = metrics_of(&teams);
        let act_dims: Vec<usize> = spaces.iter().map(ActSpace::dim).collect();
        let spec = EnvSpec {
            scenario: "python".into(),
            obs_offsets: offsets(&obs_dims),
            act_offsets: offsets(&act_dims),
            agent_names: names,
            act_heads: spaces.iter().map(ActSpace::head).collect(),
            obs_dims,
            act_dims,
            groups,
            teams,
            cooperative,
            metrics,
            max_steps,
        };
        let n = spec.n_agents();
        let mut me = Self {
            env: env.unbind(),
            obs: vec![0.0; spec.total_obs()],
            rewards: vec![0.0; n],
            terminated: vec![false; n],
            metric_step: vec![0.0; spec.metrics.len()],
            n_teams: spec.teams.len(),
            spec,
            spaces,
            team_of,
            obs_shapes: shapes,
            rng: Pcg64::from_seed_u64(seed),
            t: 0,
            episode: 0,
            failure,
        };
        me.reset_py(py, Some(seed))?;
        Ok(me)
    }

    pub fn spaces(&self) -> &[ActSpace] {
        &self.spaces
    }

    /// The agents whose observations are multi-dimensional, with their shapes (what a new run
    /// records as `env.python.obs_shapes`).
    pub fn obs_shapes(&self) -> &std::collections::BTreeMap<String, Vec<usize>> {
        &self.obs_shapes
    }

    /// Where the env is, for error messages.
    fn at(&self) -> String {
        if self.t == 0 {
            format!("reset of episode {}", self.episode)
        } else {
            format!("episode {}, step {}", self.episode, self.t)
        }
    }

    /// Read the observations dict `obs` (every agent, flat, finite) into `self.obs`.
    fn read_obs(&mut self, py: Python<'_>, obs: &Bound<'_, PyAny>, from: &str) -> PyResult<()> {
        let d = self.agent_dict(obs, from, "observations")?;
        let np = py.import("numpy")?;
        let f64_ = np.getattr("float64")?;
        for i in 0..self.spec.n_agents() {
            let name = &self.spec.agent_names[i];
            let v = d.get_item(name)?.ok_or_else(|| {
                PyValueError::new_err(format!("{}: {from}: no observation of {name}", self.at()))
            })?;
            let a = np
                .call_method1("asarray", (v, &f64_))?
                .call_method0("ravel")?;
            let a: PyReadonlyArray1<'_, f64> = a.extract()?;
            let a = a.as_slice()?;
            let (o, dim) = (self.spec.obs_offsets[i], self.spec.obs_dims[i]);
            if a.len() != dim {
                return Err(PyValueError::new_err(format!(
                    "{}: {from} gave agent {name} an observation of {} values; its space has {dim}",
                    self.at(),
                    a.len()
                )));
            }
            if let Some(x) = a.iter().find(|x| !x.is_finite()) {
                return Err(PyValueError::new_err(format!(
                    "{}: {from} gave agent {name} an observation holding {x}: eamarl needs finite \
                     observations",
                    self.at()
                )));
            }
            self.obs[o..o + dim].copy_from_slice(a);
        }
        Ok(())
    }

    /// `v` as a dict with exactly this env's agents as keys.
    fn agent_dict<'a, 'py>(
        &self,
        v: &'a Bound<'py, PyAny>,
        from: &str,
        what: &str,
    ) -> PyResult<&'a Bound<'py, PyDict>> {
        let d = v.cast::<PyDict>().map_err(|_| {
            PyValueError::new_err(format!(
                "{}: {from} returned {what} as {}, not a dict of agents",
                self.at(),
                v.get_type()
            ))
        })?;
        let mut missing = Vec::new();
        for name in &self.spec.agent_names {
            if !d.contains(name)? {
                missing.push(name.as_str());
            }
        }
        if !missing.is_empty() || d.len() != self.spec.n_agents() {
            let keys: Vec<String> = d.keys().iter().map(|k| k.to_string()).collect();
            return Err(PyValueError::new_err(format!(
                "{}: {from} returned {what} for the agents {keys:?}, but eamarl's agents are {:?} \
                 (every agent must be there every step of an episode: eamarl's transitions are \
                 joint)",
                self.at(),
                self.spec.agent_names
            )));
        }
        Ok(d)
    }

    fn reset_py(&mut self, py: Python<'_>, seed: Option<u64>) -> PyResult<()> {
        if let Some(s) = seed {
            self.rng = Pcg64::from_seed_u64(s);
        }
        let env_seed = self.rng.next_u32_numpy();
        self.episode += 1;
        self.t = 0;
        let kw = PyDict::new(py);
        kw.set_item("seed", env_seed)?;
        let out = self.env.bind(py).call_method("reset", (), Some(&kw))?;
        let obs = match out.cast::<PyTuple>() {
            Ok(t) if t.len() == 2 => t.get_item(0)?,
            _ => {
                return Err(PyValueError::new_err(format!(
                    "{}: reset returned {}, not (observations, infos)",
                    self.at(),
                    out.get_type()
                )));
            }
        };
        self.read_obs(py, &obs, "reset")
    }

    /// One step (each agent's termination into `terminated`); returns whether the episode was
    /// truncated (any agent's truncation, or `max_steps`).
    fn step_py(&mut self, py: Python<'_>, actions: &[f32]) -> PyResult<bool> {
        let act = env_actions(py, &self.spec, &self.spaces, actions)?;
        self.t += 1;
        let out = self.env.bind(py).call_method1("step", (act,))?;
        let t = match out.cast::<PyTuple>() {
            Ok(t) if t.len() == 5 => t,
            _ => {
                return Err(PyValueError::new_err(format!(
                    "{}: step returned {}, not (observations, rewards, terminations, \
                     truncations, infos)",
                    self.at(),
                    out.get_type()
                )));
            }
        };
        self.read_obs(py, &t.get_item(0)?, "step")?;
        let rew = t.get_item(1)?;
        let rew = self.agent_dict(&rew, "step", "rewards")?;
        for i in 0..self.spec.n_agents() {
            let name = &self.spec.agent_names[i];
            let r: f64 = match rew.get_item(name)? {
                Some(r) => r.extract()?,
                None => {
                    return Err(PyValueError::new_err(format!(
                        "{}: step: no reward for {name}",
                        self.at()
                    )));
                }
            };
            if !r.is_finite() {
                return Err(PyValueError::new_err(format!(
                    "{}: step gave agent {name} the reward {r}: eamarl needs finite rewards",
                    self.at()
                )));
            }
            self.rewards[i] = r;
        }
        let term = t.get_item(2)?;
        let term = self.agent_dict(&term, "step", "terminations")?;
        for i in 0..self.spec.n_agents() {
            let name = &self.spec.agent_names[i];
            self.terminated[i] = match term.get_item(name)? {
                Some(f) => f.is_truthy()?,
                None => false,
            };
        }
        let trunc = t.get_item(3)?;
        let mut truncated = self.t >= self.spec.max_steps;
        for (_, f) in self.agent_dict(&trunc, "step", "truncations")?.iter() {
            truncated |= f.is_truthy()?;
        }
        Ok(truncated)
    }

    /// `Err` for the trainer, the Python exception kept for the caller to raise.
    fn fail(&self, py: Python<'_>, e: PyErr) -> EnvError {
        let msg = match e.is_instance_of::<PyValueError>(py) {
            true => e.value(py).to_string(),
            false => format!("{}: the env raised {}", self.at(), e),
        };
        keep(&self.failure, e, msg)
    }
}

impl Drop for PyEnv {
    fn drop(&mut self) {
        Python::attach(|py| {
            let _ = self.env.bind(py).call_method0("close");
        });
    }
}

impl Environment for PyEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: Option<u64>) -> Result<&[f64], EnvError> {
        Python::attach(|py| self.reset_py(py, seed).map_err(|e| self.fail(py, e)))?;
        Ok(&self.obs)
    }

    fn step(&mut self, actions: &[f32]) -> Result<StepOutput<'_>, EnvError> {
        let truncated =
            Python::attach(|py| self.step_py(py, actions).map_err(|e| self.fail(py, e)))?;
        Ok(StepOutput {
            observations: &self.obs,
            rewards: &self.rewards,
            terminated: &self.terminated,
            truncated,
        })
    }

    fn observations(&self) -> &[f64] {
        &self.obs
    }

    /// The step's reward summed over all agents, then per team (more than one team), then 1
    /// (summed into the episode's length).
    fn step_metrics(&mut self) -> &[f64] {
        self.metric_step[0] = self.rewards.iter().sum();
        if self.n_teams > 1 {
            for k in 0..self.n_teams {
                self.metric_step[1 + k] = 0.0;
            }
            for (i, r) in self.rewards.iter().enumerate() {
                self.metric_step[1 + self.team_of[i]] += r;
            }
        }
        *self.metric_step.last_mut().expect("length is a metric") = 1.0;
        &self.metric_step
    }

    fn rng(&self) -> &Pcg64 {
        &self.rng
    }

    fn set_rng(&mut self, rng: Pcg64) {
        self.rng = rng;
    }
}

/// The constructor's keyword arguments as a Python dict (through JSON: TOML's values are
/// JSON's, and Python's `json` gives int, float, bool, str, list and dict back).
pub(crate) fn kwargs_dict<'py>(
    py: Python<'py>,
    kwargs: &toml::Table,
) -> PyResult<Bound<'py, PyDict>> {
    let text = serde_json::to_string(kwargs).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let d = py.import("json")?.call_method1("loads", (text,))?;
    Ok(d.cast_into::<PyDict>()?)
}
