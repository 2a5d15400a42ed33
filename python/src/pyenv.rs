//! Bring your own environment: a PettingZoo `ParallelEnv` as an [`Environment`] of eamarl's
//! trainer, stepped through Python callbacks ([`PyEnv`]), and the functions `eamarl.train`,
//! `eamarl.evaluate` and `Policy.load` call for runs on such an env.
//!
//! The contract, checked where it is read (each break is one Python exception, never a crash):
//! every agent of `possible_agents` has a flat `Box` observation space and a `Discrete`,
//! `MultiDiscrete` or bounded `Box` action space; every reset and step returns a dict entry for
//! every agent (eamarl's transitions are joint); observations and rewards are finite. An
//! episode ends when any agent terminates or is truncated, or after `env.max_steps` steps;
//! each agent's stored `done` is its own termination (the others still bootstrap). Each reset
//! seeds the env with a number drawn from the run's own reset RNG, so a run and its resume see
//! the same episodes.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::exceptions::{
    PyFloatingPointError, PyKeyboardInterrupt, PyOSError, PyRuntimeError, PyValueError,
};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use eamarl::Error;
use eamarl::config::{
    EnvConfig, EnvMaker, Flags, PythonEnvConfig, Resolved, RunConfig, ScenarioKind, Source,
    resolve_with,
};
use eamarl::env::scenario::Agg;
use eamarl::env::{ActionHead, EnvError, EnvSpec, Environment, StepOutput, offsets};
use eamarl::rng::Pcg64;

/// The Python exception that stopped a run (the env's own, or the contract break eamarl found),
/// kept for the caller to raise once training has returned.
pub type Failure = Arc<Mutex<Option<PyErr>>>;

/// Keep `e` in `failure` unless an earlier exception is there (the first one stopped the run),
/// and give the trainer its one line `msg`.
fn keep(failure: &Failure, e: PyErr, msg: String) -> EnvError {
    let mut slot = failure.lock().unwrap_or_else(|p| p.into_inner());
    if slot.is_none() {
        *slot = Some(e);
    }
    EnvError(msg)
}

/// The exception `failure` kept, taken out.
fn kept(failure: &Failure) -> Option<PyErr> {
    failure.lock().unwrap_or_else(|p| p.into_inner()).take()
}

/// One agent's action space, as the env takes it.
#[derive(Clone, Debug)]
pub enum ActSpace {
    /// `Discrete(n, start)`: the index `start + argmax`.
    Discrete { n: usize, start: i64 },
    /// `MultiDiscrete(nvec, start)`: one index per segment.
    MultiDiscrete { nvec: Vec<usize>, start: Vec<i64> },
    /// `Box(low, high, (d,))`: the tanh value scaled to the bounds, in the space's dtype.
    Box {
        low: Vec<f64>,
        high: Vec<f64>,
        /// The space's numpy dtype, by name (`float32`).
        dtype: String,
    },
}

impl ActSpace {
    fn head(&self) -> ActionHead {
        match self {
            ActSpace::Discrete { n, .. } => ActionHead::Hard(vec![*n]),
            ActSpace::MultiDiscrete { nvec, .. } => ActionHead::Hard(nvec.clone()),
            ActSpace::Box { .. } => ActionHead::Tanh,
        }
    }

    /// The actor's columns for this space.
    fn dim(&self) -> usize {
        match self {
            ActSpace::Discrete { n, .. } => *n,
            ActSpace::MultiDiscrete { nvec, .. } => nvec.iter().sum(),
            ActSpace::Box { low, .. } => low.len(),
        }
    }

    /// The env's action from the actor's columns `a` (soft vectors or tanh values).
    fn to_env<'py>(&self, py: Python<'py>, a: &[f32]) -> PyResult<Bound<'py, PyAny>> {
        let argmax = |x: &[f32]| {
            x.iter()
                .enumerate()
                .fold(
                    (0, f32::NEG_INFINITY),
                    |b, (k, &v)| if v > b.1 { (k, v) } else { b },
                )
                .0 as i64
        };
        match self {
            ActSpace::Discrete { start, .. } => {
                Ok((start + argmax(a)).into_pyobject(py)?.into_any())
            }
            ActSpace::MultiDiscrete { nvec, start } => {
                let mut at = 0;
                let idx: Vec<i64> = nvec
                    .iter()
                    .zip(start)
                    .map(|(&n, &s)| {
                        let k = s + argmax(&a[at..at + n]);
                        at += n;
                        k
                    })
                    .collect();
                Ok(PyArray1::from_vec(py, idx).into_any())
            }
            ActSpace::Box { low, high, dtype } => {
                let v: Vec<f64> = a
                    .iter()
                    .zip(low.iter().zip(high))
                    .map(|(&x, (&l, &h))| (l + (x as f64 + 1.0) * 0.5 * (h - l)).clamp(l, h))
                    .collect();
                PyArray1::from_vec(py, v).call_method1("astype", (dtype.as_str(),))
            }
        }
    }
}

/// Every agent's action as the env takes it, from the flat actor output `flat`.
pub fn env_actions<'py>(
    py: Python<'py>,
    spec: &EnvSpec,
    spaces: &[ActSpace],
    flat: &[f32],
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (i, space) in spaces.iter().enumerate() {
        let o = spec.act_offsets[i];
        d.set_item(
            &spec.agent_names[i],
            space.to_env(py, &flat[o..o + spec.act_dims[i]])?,
        )?;
    }
    Ok(d)
}

/// A metric name that lives as long as the program (the spec's names are `&'static str`): each
/// distinct name is leaked once.
fn intern(name: String) -> &'static str {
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

/// The spaces module of gymnasium, for `isinstance`.
fn spaces_module<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyModule>> {
    py.import("gymnasium.spaces")
}

/// `name`'s observation size: its space must be a flat `Box`.
fn obs_dim(spaces: &Bound<'_, PyModule>, name: &str, space: &Bound<'_, PyAny>) -> PyResult<usize> {
    if !space.is_instance(&spaces.getattr("Box")?)? {
        return Err(PyValueError::new_err(format!(
            "agent {name}: observation space {space} is not a Box: eamarl trains on flat Box \
             observations (flatten it first, e.g. with gymnasium.spaces.flatten_space and \
             gymnasium.spaces.flatten)"
        )));
    }
    let shape: Vec<usize> = space.getattr("shape")?.extract()?;
    if shape.len() != 1 || shape[0] == 0 {
        return Err(PyValueError::new_err(format!(
            "agent {name}: observation space {space} has shape {shape:?}: eamarl trains on flat \
             (one-dimensional) Box observations; flatten images and matrices first"
        )));
    }
    Ok(shape[0])
}

/// `name`'s action space as eamarl acts in it.
fn act_space(
    spaces: &Bound<'_, PyModule>,
    name: &str,
    space: &Bound<'_, PyAny>,
) -> PyResult<ActSpace> {
    let bad =
        |why: String| PyValueError::new_err(format!("agent {name}: action space {space} {why}"));
    if space.is_instance(&spaces.getattr("Discrete")?)? {
        let n: usize = space.getattr("n")?.extract()?;
        let start: i64 = space.getattr("start")?.extract()?;
        if n == 0 {
            return Err(bad("has no actions".into()));
        }
        return Ok(ActSpace::Discrete { n, start });
    }
    if space.is_instance(&spaces.getattr("MultiDiscrete")?)? {
        let nvec: Vec<usize> = space.getattr("nvec")?.call_method0("ravel")?.extract()?;
        let shape: Vec<usize> = space.getattr("shape")?.extract()?;
        if shape.len() != 1 || nvec.contains(&0) {
            return Err(bad("must be one-dimensional with no empty entry".into()));
        }
        let start: Vec<i64> = match space.getattr("start") {
            Ok(s) => s.call_method0("ravel")?.extract()?,
            Err(_) => vec![0; nvec.len()],
        };
        return Ok(ActSpace::MultiDiscrete { nvec, start });
    }
    if space.is_instance(&spaces.getattr("Box")?)? {
        let shape: Vec<usize> = space.getattr("shape")?.extract()?;
        if shape.len() != 1 || shape[0] == 0 {
            return Err(bad(format!(
                "has shape {shape:?}: Box actions must be one-dimensional"
            )));
        }
        let low: Vec<f64> = space.getattr("low")?.call_method0("ravel")?.extract()?;
        let high: Vec<f64> = space.getattr("high")?.call_method0("ravel")?.extract()?;
        if low.iter().chain(&high).any(|x| !x.is_finite())
            || low.iter().zip(&high).any(|(l, h)| l >= h)
        {
            return Err(bad(
                "needs finite bounds with low < high: eamarl's Box head is tanh scaled to them"
                    .into(),
            ));
        }
        let dtype = space.getattr("dtype")?.str()?.to_string();
        return Ok(ActSpace::Box { low, high, dtype });
    }
    Err(bad(
        "is not Discrete, MultiDiscrete or Box: eamarl acts in those only".into(),
    ))
}

/// The agents `list` names, as indices into `names`, each marked in `taken`: an unknown name,
/// or an agent already taken (twice in this list, or in an earlier list of `what`), is an error.
fn claim(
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
        for n in &names {
            let os = env.call_method1("observation_space", (n,))?;
            let as_ = env.call_method1("action_space", (n,))?;
            obs_dims.push(obs_dim(&spaces_mod, n, &os)?);
            spaces.push(act_space(&spaces_mod, n, &as_)?);
            obs_spaces.push(os);
            act_spaces.push(as_);
        }
        // groups: named, disjoint, each of one observation and one action space
        let mut grouped = vec![false; names.len()];
        let mut groups = Vec::new();
        for g in &cfg.groups {
            let idx = claim("groups", g, &names, &mut grouped)?;
            for &i in &idx {
                let j = idx[0];
                for (what, s) in [("observation", &obs_spaces), ("action", &act_spaces)] {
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
        // teams: a partition of the agents, one team by default
        let teams: Vec<(String, Vec<usize>)> = if cfg.teams.is_empty() {
            vec![("agents".to_string(), (0..names.len()).collect())]
        } else {
            let mut teamed = vec![false; names.len()];
            let mut out = Vec::new();
            for (t, members) in &cfg.teams {
                out.push((t.clone(), claim("teams", members, &names, &mut teamed)?));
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
        let mut team_of = vec![0; names.len()];
        for (k, (_, members)) in teams.iter().enumerate() {
            for &i in members {
                team_of[i] = k;
            }
        }
        let mut metrics = vec![("reward", Agg::Sum)];
        if teams.len() > 1 {
            metrics.extend(
                teams
                    .iter()
                    .map(|(t, _)| (intern(format!("{t}_reward")), Agg::Sum)),
            );
        }
        metrics.push(("length", Agg::Sum));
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
fn kwargs_dict<'py>(py: Python<'py>, kwargs: &toml::Table) -> PyResult<Bound<'py, PyDict>> {
    let text = serde_json::to_string(kwargs).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let d = py.import("json")?.call_method1("loads", (text,))?;
    Ok(d.cast_into::<PyDict>()?)
}

/// The object an import path `module:attribute.attribute` names.
fn import_factory<'py>(py: Python<'py>, path: &str) -> PyResult<Bound<'py, PyAny>> {
    let (module, attr) = path
        .split_once(':')
        .ok_or_else(|| PyValueError::new_err(format!("{path:?} is not module:attribute")))?;
    let found = (|| {
        let mut obj = py.import(module)?.into_any();
        for part in attr.split('.') {
            obj = obj.getattr(part)?;
        }
        Ok::<_, PyErr>(obj)
    })();
    found.map_err(|e| {
        PyValueError::new_err(format!(
            "env.python.factory = {path:?}: cannot import it ({e}); pass env_fn= (the env's \
             constructor) to resume or evaluate this run"
        ))
    })
}

/// Where a Python env run's constructor comes from: the caller's own (`env_fn=`), or the import
/// path the run folder recorded, which is imported only with the caller's consent
/// (`trust_env=True`): a run folder is data, and that path and its kwargs may name any code.
pub struct EnvFn {
    pub given: Option<Py<PyAny>>,
    pub trust: bool,
}

impl EnvFn {
    /// The caller's own constructor (a new run: nothing recorded is imported).
    pub fn given(f: Option<Py<PyAny>>) -> Self {
        Self {
            given: f,
            trust: false,
        }
    }

    /// The same source again (for a second use of it).
    pub fn again(&self, py: Python<'_>) -> Self {
        Self {
            given: self.given.as_ref().map(|f| f.clone_ref(py)),
            trust: self.trust,
        }
    }
}

/// A Python env run's `[env.python]` and its constructor: `env_fn` where given, else the
/// import path `config` records, imported only when the caller trusts it (else a ValueError
/// naming what is recorded; nothing is imported).
fn factory_of(
    py: Python<'_>,
    env: &EnvConfig,
    env_fn: EnvFn,
    config: &Path,
) -> PyResult<(PythonEnvConfig, Py<PyAny>)> {
    let cfg = env
        .python
        .clone()
        .ok_or_else(|| PyValueError::new_err("env.python: missing"))?;
    let factory = match env_fn {
        EnvFn { given: Some(f), .. } => f,
        EnvFn { trust: true, .. } => import_factory(py, &cfg.factory)?.unbind(),
        EnvFn { trust: false, .. } => return Err(PyValueError::new_err(cfg.untrusted(config))),
    };
    Ok((cfg, factory))
}

/// The maker of a Python env run (see [`factory_of`]); the failures it meets go to `failure`.
fn python_maker(
    py: Python<'_>,
    env: &EnvConfig,
    env_fn: EnvFn,
    config: &Path,
    failure: Failure,
) -> PyResult<EnvMaker> {
    let (cfg, factory) = factory_of(py, env, env_fn, config)?;
    let max_steps = env.max_steps;
    Ok(EnvMaker(Arc::new(move |seed| {
        Python::attach(|py| {
            PyEnv::new(py, factory.bind(py), &cfg, max_steps, seed, failure.clone())
                .map(|e| Box::new(e) as Box<dyn Environment>)
                .map_err(|e| {
                    let msg = e.value(py).to_string();
                    keep(&failure, e, msg)
                })
        })
    })))
}

/// A Python exception for `e`: the env's own exception where the env failed, else by kind.
pub fn to_py(e: Error, failure: &Failure) -> PyErr {
    if matches!(e, Error::Env(_))
        && let Some(original) = kept(failure)
    {
        return original;
    }
    let msg = e.to_string();
    match e {
        Error::Env(_) => PyRuntimeError::new_err(msg),
        Error::Diverged(_) => PyFloatingPointError::new_err(msg),
        Error::Interrupted(_) => PyKeyboardInterrupt::new_err(msg),
        Error::Io { .. } => PyOSError::new_err(msg),
        _ => PyValueError::new_err(msg),
    }
}

/// A config error, or the env's own exception when making the env failed while resolving.
fn config_err(e: eamarl::config::ConfigError, failure: &Failure) -> PyErr {
    kept(failure).unwrap_or_else(|| PyValueError::new_err(e.to_string()))
}

/// The run in `dir` resolved, with a maker for its Python env (`env_fn`, or with consent its
/// recorded import path) when it has one.
pub fn resolve_run(
    py: Python<'_>,
    dir: &Path,
    flags: &Flags,
    env_fn: EnvFn,
    failure: &Failure,
) -> PyResult<Resolved> {
    let path = dir.join("config.toml");
    let cfg = RunConfig::load(&path).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let maker = match cfg.env.scenario {
        ScenarioKind::Python => Some(python_maker(py, &cfg.env, env_fn, &path, failure.clone())?),
        _ => None,
    };
    resolve_with(Source::Run(dir), flags, maker).map_err(|e| config_err(e, failure))
}

/// Run `f` on a thread of its own while this (the interpreter's main) thread waits with the
/// GIL released, checking for signals: a Ctrl-C sets `stop`, which ends training at the next
/// episode boundary with a checkpoint.
fn detached<R: Send>(py: Python<'_>, stop: &AtomicBool, f: impl FnOnce() -> R + Send) -> R {
    std::thread::scope(|s| {
        let h = s.spawn(f);
        while !h.is_finished() {
            py.detach(|| std::thread::sleep(Duration::from_millis(20)));
            if py.check_signals().is_err() {
                stop.store(true, Ordering::SeqCst);
            }
        }
        h.join().unwrap_or_else(|p| std::panic::resume_unwind(p))
    })
}

/// `eamarl.train`'s work: a new run of `env_fn` (its `[env]` from `env_json`, a JSON
/// `EnvConfig`) configured by the file `config` and `overrides`, or with `resume` the run in
/// `run_dir` continued. Returns the run's summary as JSON.
#[pyfunction]
#[pyo3(signature = (env_fn, env_json, config, overrides, run_dir, resume, force, progress,
                    seed=None, episodes=None, device=None, threads=None, trust_env=false))]
#[allow(clippy::too_many_arguments)]
pub fn train(
    py: Python<'_>,
    env_fn: Option<Py<PyAny>>,
    env_json: Option<&str>,
    config: Option<&str>,
    overrides: Vec<String>,
    run_dir: &str,
    resume: bool,
    force: bool,
    progress: bool,
    seed: Option<u64>,
    episodes: Option<usize>,
    device: Option<&str>,
    threads: Option<usize>,
    trust_env: bool,
) -> PyResult<String> {
    let failure: Failure = Arc::default();
    let dir = Path::new(run_dir);
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .ok_or_else(|| PyValueError::new_err(format!("run_dir {run_dir:?} names no folder")))?;
    let runs_root = dir.parent().map(Path::to_path_buf).unwrap_or_default();
    let device = device
        .map(|d| {
            toml::Value::String(d.to_string()).try_into().map_err(|_| {
                PyValueError::new_err(format!("device {d:?}: not a device eamarl knows"))
            })
        })
        .transpose()?;
    let flags = Flags {
        seed,
        episodes,
        device,
        name: None,
        threads,
    };
    let run = if resume {
        let env_fn = EnvFn {
            given: env_fn,
            trust: trust_env,
        };
        resolve_run(py, dir, &flags, env_fn, &failure)?
    } else {
        let env: EnvConfig = serde_json::from_str(env_json.unwrap_or("null"))
            .map_err(|e| PyValueError::new_err(format!("env: {e}")))?;
        let parsed = overrides
            .iter()
            .map(|o| eamarl::config::parse_override(o))
            .collect::<Result<Vec<_>, String>>()
            .map_err(PyValueError::new_err)?;
        let cfg =
            RunConfig::for_python_env(config.map(Path::new), "eamarl.train", &name, &env, &parsed)
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let maker = python_maker(
            py,
            &cfg.env,
            EnvFn::given(env_fn),
            Path::new("eamarl.train"),
            failure.clone(),
        )?;
        let mut cfg = cfg;
        cfg.seed = seed.unwrap_or(cfg.seed);
        cfg.train.episodes = episodes.unwrap_or(cfg.train.episodes);
        cfg.device = device.unwrap_or(cfg.device);
        cfg.threads = threads.unwrap_or(cfg.threads);
        cfg.fix_anneal();
        cfg.resolve_with("eamarl.train", Some(maker))
            .map_err(|e| config_err(e, &failure))?
    };
    let stop = Arc::new(AtomicBool::new(false));
    let opts = eamarl::run::train::TrainOptions {
        runs_root,
        resume,
        force,
        progress,
        stop: Some(stop.clone()),
    };
    let threads = run.cfg.threads;
    let out = detached(py, &stop, || {
        eamarl::on_worker(threads, || eamarl::run::train::train(&run, &opts))
    });
    let summary = out.and_then(|r| r).map_err(|e| to_py(e, &failure))?;
    serde_json::to_string(&summary).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// The env constructor's import path a run folder records (`[env.python] factory`), or `None`
/// for a run on one of eamarl's worlds; read only, nothing imported (for `python -m eamarl
/// --env`, which must match it).
#[pyfunction]
pub fn recorded_env(run_dir: &str) -> PyResult<Option<String>> {
    let path = Path::new(run_dir).join("config.toml");
    let cfg = RunConfig::load(&path).map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(cfg.env.python.map(|p| p.factory))
}

/// `eamarl.evaluate`'s work: `eamarl eval` on the run in `run_dir` (its Python env made by
/// `env_fn` or its recorded import path). Returns the report as JSON.
#[pyfunction]
#[pyo3(signature = (run_dir, env_fn=None, checkpoint="latest", episodes=100, seed=0, greedy=true,
                    trust_env=false))]
#[allow(clippy::too_many_arguments)]
pub fn evaluate(
    py: Python<'_>,
    run_dir: &str,
    env_fn: Option<Py<PyAny>>,
    checkpoint: &str,
    episodes: usize,
    seed: u64,
    greedy: bool,
    trust_env: bool,
) -> PyResult<String> {
    let failure: Failure = Arc::default();
    let dir = Path::new(run_dir);
    let env_fn = EnvFn {
        given: env_fn,
        trust: trust_env,
    };
    let run = resolve_run(py, dir, &Flags::default(), env_fn, &failure)?;
    let e = eamarl::tools::eval::Episodes {
        policy: eamarl::tools::eval::Policy::Trained,
        checkpoint: checkpoint.to_string(),
        episodes,
        seed,
        greedy,
    };
    let stop = AtomicBool::new(false);
    let report = detached(py, &stop, || eamarl::tools::eval::eval(&run, Some(dir), &e))
        .map_err(|e| to_py(e, &failure))?;
    serde_json::to_string(&report).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// The action spaces a Python-env run acts in (for `Policy`; `None` for eamarl's worlds): its
/// env made once (by `env_fn`, or with consent its recorded import path) to read them.
pub fn spaces_of(
    py: Python<'_>,
    run: &Resolved,
    dir: &Path,
    env_fn: EnvFn,
) -> PyResult<Option<Vec<ActSpace>>> {
    if run.cfg.env.scenario != ScenarioKind::Python {
        return Ok(None);
    }
    let config = dir.join("config.toml");
    let (cfg, factory) = factory_of(py, &run.cfg.env, env_fn, &config)?;
    let env = PyEnv::new(
        py,
        factory.bind(py),
        &cfg,
        run.cfg.env.max_steps,
        0,
        Arc::default(),
    )?;
    Ok(Some(env.spaces().to_vec()))
}
