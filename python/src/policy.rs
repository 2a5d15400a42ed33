//! `eamarl.Policy`: a trained run's actors, loaded from one of its checkpoints, acting on one
//! observation row at a time (greedy or with the seeded noise `eamarl eval --seed` draws).

use std::path::Path;

use numpy::ndarray::Array1;
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;

use eamarl::algo::Learners;
use eamarl::config::Flags;
use eamarl::data::buffer::Layout;
use eamarl::env::{ActionHead, EnvSpec};
use eamarl::rng::Pcg64;

use crate::{entry, err, factory, spaces};

/// A trained run's policy: its actors, loaded from one of its checkpoints.
#[pyclass(module = "eamarl._eamarl", unsendable)]
pub struct Policy {
    learners: Learners,
    rng: Pcg64,
    spec: EnvSpec,
    /// A Python-env run's action spaces (its actions go to the env as the env takes them).
    spaces: Option<Vec<spaces::ActSpace>>,
    #[pyo3(get)]
    checkpoint: String,
    #[pyo3(get)]
    trained_episodes: usize,
    #[pyo3(get)]
    run_dir: String,
}

#[pymethods]
impl Policy {
    /// `Policy.load(run_dir, checkpoint="latest", seed=0, env_fn=None, trust_env=False)`: the
    /// run's networks from its checkpoint `latest`, `best` or a folder name, on the run's
    /// device; `seed` seeds the noise of non-greedy actions as `eamarl eval --seed` does. A run
    /// on a Python env makes its env once (`env_fn`, or with `trust_env` its recorded import
    /// path) to read the action spaces.
    #[staticmethod]
    #[pyo3(signature = (run_dir, checkpoint="latest", seed=0, env_fn=None, trust_env=false))]
    fn load(
        py: Python<'_>,
        run_dir: &str,
        checkpoint: &str,
        seed: u64,
        env_fn: Option<Py<PyAny>>,
        trust_env: bool,
    ) -> PyResult<Self> {
        let dir = Path::new(run_dir);
        let failure = crate::pyenv::Failure::default();
        let env_fn = factory::EnvFn {
            given: env_fn,
            trust: trust_env,
        };
        let second = env_fn.again(py);
        let run = entry::resolve_run(py, dir, &Flags::default(), env_fn, &failure)?;
        let spaces = entry::spaces_of(py, &run, dir, second)?;
        let spec = run.spec.clone();
        let t = eamarl::tools::eval::load_trained(&run, dir, checkpoint, Layout::new(&spec), seed)
            .map_err(|e| entry::to_py(e, &failure))?;
        Ok(Self {
            learners: t.learners,
            rng: Pcg64::derived(seed, 7),
            spec,
            spaces,
            checkpoint: t.checkpoint,
            trained_episodes: t.episodes,
            run_dir: run_dir.to_string(),
        })
    }

    /// Whether the run trained on a Python env (`env_actions` gives its actions).
    #[getter]
    fn python_env(&self) -> bool {
        self.spaces.is_some()
    }

    /// A Python-env run's flat actor output (`act`'s) as the env's actions dict: the index of
    /// each Discrete segment's largest entry, Box values scaled from [−1, 1] to the bounds.
    fn env_actions<'py>(
        &self,
        py: Python<'py>,
        flat: PyReadonlyArray1<'py, f32>,
    ) -> PyResult<Bound<'py, pyo3::types::PyDict>> {
        let spaces = self
            .spaces
            .as_ref()
            .ok_or_else(|| err("env_actions: the run trained on one of eamarl's worlds"))?;
        let flat = flat.as_slice().map_err(err)?;
        sized("env_actions", flat.len(), self.spec.total_act(), "act with")?;
        spaces::env_actions(py, &self.spec, spaces, flat)
    }

    #[getter]
    fn agent_names(&self) -> Vec<String> {
        self.spec.agent_names.clone()
    }
    #[getter]
    fn obs_dims(&self) -> Vec<usize> {
        self.spec.obs_dims.clone()
    }
    /// Per agent, its soft action segments (empty for a Box action's tanh head).
    #[getter]
    fn act_segments(&self) -> Vec<Vec<usize>> {
        self.spec
            .act_heads
            .iter()
            .map(|h| match h {
                ActionHead::Soft(s) | ActionHead::Hard(s) => s.clone(),
                ActionHead::Tanh => Vec::new(),
            })
            .collect()
    }
    #[getter]
    fn act_dims(&self) -> Vec<usize> {
        self.spec.act_dims.clone()
    }

    /// Every agent's action from the flat observations (agents in order): the softmax of its
    /// logits per action segment when `greedy`, else a Gumbel-softmax sample; flat float32.
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        observations: PyReadonlyArray1<'py, f64>,
        greedy: bool,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let obs = observations.as_slice().map_err(err)?;
        sized("observations", obs.len(), self.spec.total_obs(), "observe")?;
        if let Some(x) = obs.iter().find(|x| !x.is_finite()) {
            return Err(err(format!("observations: {x} is not a finite number")));
        }
        let mut out = vec![0.0f32; self.spec.total_act()];
        self.learners.act(obs, greedy, 0, &mut self.rng, &mut out);
        Ok(Array1::from_vec(out).into_pyarray(py))
    }
}

/// `Err` naming `what` unless it has the `want` values the run's agents `verb`.
fn sized(what: &str, got: usize, want: usize, verb: &str) -> PyResult<()> {
    if got == want {
        return Ok(());
    }
    Err(err(format!(
        "{what}: {got} values, the run's agents {verb} {want}"
    )))
}
