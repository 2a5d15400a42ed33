//! `eamarl._eamarl`: eamarl for Python. [`Worlds`]: `num_envs` copies of one scenario stepped
//! together, numpy arrays in and out; the PettingZoo environments (`eamarl.mpe.*`,
//! `eamarl.uav_mbs`) are one `Worlds` of one env, `eamarl.mpe.VecEnv` is many. [`policy::Policy`]: a
//! trained run's actors (`eamarl.Policy`). [`pyenv`] and [`entry`]: the other direction, eamarl's trainer on
//! any PettingZoo ParallelEnv (`eamarl.train`, `eamarl.evaluate`). The physics, the scenarios,
//! their seeding, the trainer and the networks are the eamarl library's (the worlds mpe2
//! 1.1.1's bit for bit); this crate only moves numbers across.

mod entry;
mod factory;
mod policy;
mod pyenv;
mod spaces;

/// See Cargo.toml: the extension's Rust allocations (burn's tensors among them) come from
/// mimalloc, which keeps freed memory for reuse; Python's and numpy's own come from the host.
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

use std::borrow::Cow;
use std::path::Path;

use numpy::ndarray::{Array1, Array2, Array3, ArrayView2};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use eamarl::config::{Flags, ScenarioKind, Source, resolve};
use eamarl::env::npexp::{Dot, Exp, svml_atan2, svml_exp};
use eamarl::env::scenario::Scenario;
use eamarl::env::{Env, EnvSpec};

/// What a step returns: observations `[num_envs, obs]` float32, rewards `[num_envs, n_agents]`
/// float64, truncated `[num_envs]`.
type Stepped<'py> = (
    Bound<'py, PyArray2<f32>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<bool>>,
);

/// One world's flat action row: float32, or float64 with, per agent, whether its values are
/// float32 ones widened.
#[derive(Clone, Copy)]
enum Row<'a> {
    F32(&'a [f32]),
    F64(&'a [f64], &'a [bool]),
}

/// `num_envs` worlds of one scenario.
#[pyclass(module = "eamarl._eamarl")]
struct Worlds {
    envs: Vec<Env>,
    spec: EnvSpec,
    /// Each agent's soft-categorical action segments (movement, then comm).
    segments: Vec<Vec<usize>>,
    /// Autoreset (VecEnv): a truncated world starts its next episode at once, its last
    /// observations kept in `final_obs`.
    autoreset: bool,
    final_obs: Vec<f32>,
    /// Per world: its agents terminated at the last step (mpe2's `terminate_on_success`).
    terminated: Vec<bool>,
    actions64: Vec<f64>,
}

/// The array's values row after row: borrowed when numpy laid it out that way (what the Python
/// side passes), one copy otherwise; not a copy per world per step.
fn contiguous<T: Copy>(a: ArrayView2<'_, T>) -> Cow<'_, [T]> {
    match a.to_slice() {
        Some(s) => Cow::Borrowed(s),
        None => Cow::Owned(a.iter().copied().collect()),
    }
}

pub(crate) fn err(e: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// The scenario `module` (an mpe2 module name like `simple_spread_v3`, or `uav_mbs`) made with
/// `kwargs` (JSON: mpe2's constructor arguments, or `[env.uav_mbs]`'s keys), and its steps per
/// episode.
fn build(module: &str, kwargs: &serde_json::Value) -> PyResult<(Box<dyn Scenario>, usize)> {
    let kind = ScenarioKind::from_name(module)
        .ok_or_else(|| err(format!("{module}: not one of eamarl's scenarios")))?;
    let max_steps = kwargs
        .get("max_cycles")
        .and_then(|v| v.as_u64())
        .ok_or_else(|| err(format!("{module}: max_cycles must be a positive integer")))?
        as usize;
    let scenario = kind
        .from_python(kwargs, max_steps)
        .ok_or_else(|| {
            err(format!(
                "{module}: not one of the Python package's scenarios"
            ))
        })?
        .map_err(|(k, m)| {
            err(format!(
                "{module}: {}: {m}",
                k.trim_start_matches("env.kwargs.")
            ))
        })?;
    Ok((scenario, max_steps))
}

impl Worlds {
    fn of(envs: Vec<Env>, autoreset: bool) -> Self {
        let spec = envs[0].spec().clone();
        let d = spec.total_obs();
        let w = &envs[0].world;
        Self {
            segments: (0..spec.n_agents()).map(|i| w.action_segments(i)).collect(),
            final_obs: vec![0.0; envs.len() * d],
            terminated: vec![false; envs.len()],
            actions64: vec![0.0; spec.total_act()],
            envs,
            spec,
            autoreset,
        }
    }

    fn n(&self) -> usize {
        self.spec.n_agents()
    }

    /// Observations of every world as f32 (`.astype(float32)`, as mpe2 returns them).
    fn observations(&self) -> Array2<f32> {
        let d = self.spec.total_obs();
        let mut out = Array2::<f32>::zeros((self.envs.len(), d));
        for (k, env) in self.envs.iter().enumerate() {
            for (o, x) in out.row_mut(k).iter_mut().zip(env.observations()) {
                *o = *x as f32;
            }
        }
        out
    }

    /// Step world `k` with its flat action row (each agent's part in the row's scalar type;
    /// with `Row::F64`'s flag set, that agent's values are float32 widened and go back to
    /// float32), its rewards into row `k` of `rewards`, then autoreset it if asked. Returns
    /// whether it was truncated.
    fn step_row(&mut self, k: usize, row: Row<'_>, rewards: &mut Array2<f64>) -> bool {
        let env = &mut self.envs[k];
        for i in 0..self.spec.n_agents() {
            let span = self.spec.act_offsets[i]..self.spec.act_offsets[i] + self.spec.act_dims[i];
            match row {
                Row::F32(a) => env.set_action(i, &a[span]),
                Row::F64(a, narrow) if narrow[i] => {
                    let x: Vec<f32> = a[span].iter().map(|v| *v as f32).collect();
                    env.set_action(i, &x);
                }
                Row::F64(a, _) => env.set_action(i, &a[span]),
            }
        }
        let out = env.advance();
        rewards
            .row_mut(k)
            .iter_mut()
            .zip(out.rewards)
            .for_each(|(o, x)| *o = *x);
        let truncated = out.truncated;
        let terminated = out.terminated.iter().any(|&t| t);
        self.terminated[k] = terminated;
        if (truncated || terminated) && self.autoreset {
            let d = self.spec.total_obs();
            for (o, x) in self.final_obs[k * d..(k + 1) * d]
                .iter_mut()
                .zip(env.observations())
            {
                *o = *x as f32;
            }
            env.reset(None);
        }
        truncated
    }

    fn outputs<'py>(
        &self,
        py: Python<'py>,
        rewards: Array2<f64>,
        truncated: Array1<bool>,
    ) -> Stepped<'py> {
        (
            self.observations().into_pyarray(py),
            rewards.into_pyarray(py),
            truncated.into_pyarray(py),
        )
    }
}

#[pymethods]
impl Worlds {
    /// `Worlds(module, kwargs_json, num_envs, seed, autoreset, exp)`: every world made with the
    /// same arguments; world k reset with `seed + k`. `exp` ("libm" or "svml") is the `np.exp`
    /// and `np.arctan2` to reproduce (the boundary penalty, simple_formation's ring;
    /// `eamarl._env` asks the installed numpy); `dot` ("fused" or "plain") how its
    /// `np.linalg.norm` sums (formation, line, collect_treasure).
    #[new]
    #[pyo3(signature = (module, kwargs_json, num_envs, seed, autoreset=false, exp="libm", dot="fused"))]
    fn new(
        module: &str,
        kwargs_json: &str,
        num_envs: usize,
        seed: u64,
        autoreset: bool,
        exp: &str,
        dot: &str,
    ) -> PyResult<Self> {
        let dot = match dot {
            "fused" => Dot::Fused,
            "plain" => Dot::Plain,
            other => {
                return Err(err(format!(
                    "dot must be \"fused\" or \"plain\", not {other:?}"
                )));
            }
        };
        let exp = match exp {
            "libm" => Exp::Libm,
            "svml" => Exp::Svml,
            other => {
                return Err(err(format!(
                    "exp must be \"libm\" or \"svml\", not {other:?}"
                )));
            }
        };
        if num_envs == 0 {
            return Err(err("num_envs must be at least 1"));
        }
        let kwargs: serde_json::Value = serde_json::from_str(kwargs_json).map_err(err)?;
        let mut envs = Vec::with_capacity(num_envs);
        for k in 0..num_envs {
            let (scenario, max_steps) = build(module, &kwargs)?;
            let mut env = Env::new(scenario, max_steps, seed.wrapping_add(k as u64));
            env.world.exp = exp;
            env.world.dot = dot;
            envs.push(env);
        }
        Ok(Self::of(envs, autoreset))
    }

    /// One world of the run in `run_dir`, as its config makes it (its scenario, parameters and
    /// physics: `eamarl eval`'s world), reset with `seed`.
    #[staticmethod]
    fn from_run(run_dir: &str, seed: u64) -> PyResult<Self> {
        let run = resolve(Source::Run(Path::new(run_dir)), &Flags::default()).map_err(err)?;
        Ok(Self::of(vec![run.cfg.env.make(seed).map_err(err)?], false))
    }

    /// The scenario's per-step metrics of world `k` after its latest step (`metric_defs` says
    /// how `eamarl` folds each into an episode value).
    #[pyo3(signature = (k=0))]
    fn step_metrics(&mut self, k: usize) -> PyResult<Vec<f64>> {
        let env = self
            .envs
            .get_mut(k)
            .ok_or_else(|| err(format!("no world {k}")))?;
        Ok(env.step_metrics().to_vec())
    }

    /// Every agent's benchmark data in world `k` after its latest step (mpe2's
    /// `benchmark_data`, flat: the Python module gives it mpe2's shape).
    #[pyo3(signature = (k=0))]
    fn benchmark(&self, k: usize) -> PyResult<Vec<Vec<f64>>> {
        let env = self
            .envs
            .get(k)
            .ok_or_else(|| err(format!("no world {k}")))?;
        Ok((0..self.spec.n_agents())
            .map(|i| env.benchmark(i))
            .collect())
    }

    /// `(name, "mean" | "sum" | "last")` of each per-step metric: how an episode folds it.
    #[getter]
    fn metric_defs(&self) -> Vec<(String, String)> {
        self.spec
            .metrics
            .iter()
            .map(|(n, a)| (n.to_string(), format!("{a:?}").to_lowercase()))
            .collect()
    }

    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }
    #[getter]
    fn agent_names(&self) -> Vec<String> {
        self.spec.agent_names.clone()
    }
    #[getter]
    fn obs_dims(&self) -> Vec<usize> {
        self.spec.obs_dims.clone()
    }
    /// Per agent, the length of its continuous action (`Box(0, 1, (n,))`).
    #[getter]
    fn act_dims(&self) -> Vec<usize> {
        self.spec.act_dims.clone()
    }
    /// Per agent, its `Discrete(n)`: the product of its action segments.
    #[getter]
    fn discrete_sizes(&self) -> Vec<usize> {
        self.segments.iter().map(|s| s.iter().product()).collect()
    }
    #[getter]
    fn max_steps(&self) -> usize {
        self.spec.max_steps
    }
    /// Homogeneous groups of agent indices (EA's shuffle is valid inside each).
    #[getter]
    fn groups(&self) -> Vec<Vec<usize>> {
        self.spec.groups.clone()
    }
    /// Steps taken in each world's current episode.
    #[getter]
    fn steps(&self) -> Vec<usize> {
        self.envs.iter().map(|e| e.t()).collect()
    }

    /// Start a new episode in world `k` (every world when `k` is None): `seed` re-seeds its
    /// reset stream (world k of several gets `seed + k`), None continues it (mpe2's `reset()`).
    /// Returns every world's observations, `[num_envs, sum of obs dims]` float32.
    #[pyo3(signature = (seed=None, k=None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        k: Option<usize>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let which: Vec<usize> = match k {
            Some(k) if k >= self.envs.len() => return Err(err(format!("no world {k}"))),
            Some(k) => vec![k],
            None => (0..self.envs.len()).collect(),
        };
        for k in which {
            self.envs[k].reset(seed.map(|s| s.wrapping_add(k as u64)));
        }
        Ok(self.observations().into_pyarray(py))
    }

    /// Step every world with discrete actions, `[num_envs, n_agents]` integers (agent i's in
    /// `0..discrete_sizes[i]`: movement `a mod 5`, then the comm word, as mpe2 decodes them).
    /// Returns (observations `[num_envs, obs]` float32, rewards `[num_envs, n_agents]` float64,
    /// truncated `[num_envs]` bool); with autoreset the observations of a truncated world are
    /// its next episode's first, its last ones in `final_observations()`.
    fn step_discrete<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray2<'py, i64>,
    ) -> PyResult<Stepped<'py>> {
        let n = self.n();
        let e = self.envs.len();
        if actions.shape() != [e, n] {
            return Err(err(format!(
                "actions: shape {:?}, expected [{e}, {n}]",
                actions.shape()
            )));
        }
        let a = actions.as_array();
        let mut rewards = Array2::<f64>::zeros((e, n));
        let mut truncated = Array1::<bool>::from_elem(e, false);
        let mut flat = std::mem::take(&mut self.actions64);
        let wide = vec![false; n];
        for k in 0..e {
            flat.fill(0.0);
            for i in 0..n {
                let size: usize = self.segments[i].iter().product();
                let mut v = a[[k, i]];
                if v < 0 || v as usize >= size {
                    self.actions64 = flat;
                    return Err(err(format!(
                        "action of {} is {v}, outside Discrete({size})",
                        self.spec.agent_names[i]
                    )));
                }
                let mut at = self.spec.act_offsets[i];
                for &seg in &self.segments[i] {
                    flat[at + (v as usize % seg)] = 1.0;
                    v /= seg as i64;
                    at += seg;
                }
            }
            truncated[k] = self.step_row(k, Row::F64(&flat, &wide), &mut rewards);
        }
        self.actions64 = flat;
        Ok(self.outputs(py, rewards, truncated))
    }

    /// Step every world with continuous actions, `[num_envs, sum of act dims]`, float32 or
    /// float64, each agent's kept in its dtype as mpe2 does (it subtracts float32 actions in
    /// float32): a float64 array with `float32_agents[i]` true holds agent i's float32 values
    /// widened. Clipping to the Box is the caller's (the Python side clips as mpe2's wrapper).
    #[pyo3(signature = (actions, float32_agents=None))]
    fn step_continuous<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
        float32_agents: Option<Vec<bool>>,
    ) -> PyResult<Stepped<'py>> {
        let n = self.n();
        let e = self.envs.len();
        let d = self.spec.total_act();
        let shape_err = |s: &[usize]| err(format!("actions: shape {s:?}, expected [{e}, {d}]"));
        let mut rewards = Array2::<f64>::zeros((e, n));
        let mut truncated = Array1::<bool>::from_elem(e, false);
        if let Ok(a32) = actions.extract::<PyReadonlyArray2<'py, f32>>() {
            if a32.shape() != [e, d] {
                return Err(shape_err(a32.shape()));
            }
            let rows = contiguous(a32.as_array());
            for k in 0..e {
                let row = &rows[k * d..(k + 1) * d];
                truncated[k] = self.step_row(k, Row::F32(row), &mut rewards);
            }
        } else {
            let a64 = actions.extract::<PyReadonlyArray2<'py, f64>>().map_err(|_| {
                err("actions: expected a float32 or float64 array of [num_envs, sum of act dims]")
            })?;
            if a64.shape() != [e, d] {
                return Err(shape_err(a64.shape()));
            }
            let narrow = float32_agents.unwrap_or_else(|| vec![false; n]);
            if narrow.len() != n {
                return Err(err(format!(
                    "float32_agents: {} entries for {n} agents",
                    narrow.len()
                )));
            }
            let rows = contiguous(a64.as_array());
            for k in 0..e {
                let row = &rows[k * d..(k + 1) * d];
                truncated[k] = self.step_row(k, Row::F64(row, &narrow), &mut rewards);
            }
        }
        Ok(self.outputs(py, rewards, truncated))
    }

    /// Per world, whether its agents terminated at the last step (an episode that ended in
    /// success, mpe2's `terminate_on_success`; a truncated one is not terminated).
    fn terminated<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        Array1::from_vec(self.terminated.clone()).into_pyarray(py)
    }

    /// The last observations of the worlds whose episode the latest step ended (autoreset), as
    /// `[num_envs, obs]` float32 (rows of the other worlds hold older values).
    fn final_observations<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        let d = self.spec.total_obs();
        Array2::from_shape_vec((self.envs.len(), d), self.final_obs.clone())
            .expect("final_obs holds num_envs × obs")
            .into_pyarray(py)
    }

    /// World `k` drawn as `eamarl render` draws it: `[size, size, 3]` uint8.
    #[pyo3(signature = (k=0, size=700))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        k: usize,
        size: u32,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        let env = self
            .envs
            .get(k)
            .ok_or_else(|| err(format!("no world {k}")))?;
        let px = eamarl::tools::render::rgb_frame(env, size).map_err(err)?;
        let s = size as usize;
        Ok(Array3::from_shape_vec((s, s, 3), px)
            .expect("size × size × 3 bytes")
            .into_pyarray(py))
    }
}

/// `np.linalg.norm([x, y])` fused and plain ([`Dot`]), for `eamarl._env`'s probe.
#[pyfunction]
fn norm_variants(x: f64, y: f64) -> (f64, f64) {
    (Dot::Fused.norm2([x, y]), Dot::Plain.norm2([x, y]))
}

/// `(C library exp(x), SVML exp(x))`: the two `np.exp` a numpy may compute, for probing which
/// one the installed numpy uses.
#[pyfunction]
fn exp_variants(x: f64) -> (f64, f64) {
    (x.exp(), svml_exp(x))
}

/// `(C library atan2(y, x), SVML atan2(y, x))`: the two `np.arctan2` a numpy may compute.
#[pyfunction]
fn atan2_variants(y: f64, x: f64) -> (f64, f64) {
    (y.atan2(x), svml_atan2(y, x))
}

#[pymodule]
fn _eamarl(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Worlds>()?;
    m.add_class::<policy::Policy>()?;
    m.add_function(wrap_pyfunction!(exp_variants, m)?)?;
    m.add_function(wrap_pyfunction!(norm_variants, m)?)?;
    m.add_function(wrap_pyfunction!(atan2_variants, m)?)?;
    m.add_function(wrap_pyfunction!(entry::train, m)?)?;
    m.add_function(wrap_pyfunction!(entry::evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(entry::recorded_env, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
