//! Where a Python-env run's env comes from: the `env_fn` the caller passes, or, with consent, the
//! import path its config records (a run folder is data: its factory is imported only when
//! asked), and the maker the trainer calls with a seed.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex, PoisonError};

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use eamarl::config::{EnvConfig, EnvMaker, PythonEnvConfig};
use eamarl::env::Environment;

use crate::pyenv::{Failure, PyEnv, keep};

/// The object an import path `module:attribute.attribute` names.
pub(crate) fn import_factory<'py>(py: Python<'py>, path: &str) -> PyResult<Bound<'py, PyAny>> {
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
pub(crate) fn factory_of(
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

/// The shapes of the multi-dimensional observations of the envs a maker made: the first env's
/// (what a new run records as `env.python.obs_shapes`), which every later env must match.
pub(crate) type Shapes = Arc<Mutex<Option<BTreeMap<String, Vec<usize>>>>>;

/// The maker of a Python env run (see [`factory_of`]) and the shapes its envs observe in; the
/// failures it meets go to `failure`.
pub(crate) fn python_maker(
    py: Python<'_>,
    env: &EnvConfig,
    env_fn: EnvFn,
    config: &Path,
    failure: Failure,
) -> PyResult<(EnvMaker, Shapes)> {
    let (cfg, factory) = factory_of(py, env, env_fn, config)?;
    let max_steps = env.max_steps;
    let shapes = Shapes::default();
    let first = shapes.clone();
    let maker = EnvMaker(Arc::new(move |seed| {
        Python::attach(|py| {
            // checked against what the run recorded (if it did) as the env is made, then against
            // the first env made; the lock is not held while Python runs (it may switch threads)
            let env = PyEnv::new(py, factory.bind(py), &cfg, max_steps, seed, failure.clone())
                .and_then(|e| {
                    let mut first = first.lock().unwrap_or_else(PoisonError::into_inner);
                    match first.as_ref() {
                        None => *first = Some(e.obs_shapes().clone()),
                        Some(s) if s != e.obs_shapes() => {
                            return Err(PyValueError::new_err(format!(
                                "{}: the env's multi-dimensional observations are {:?}, its \
                                 first env's were {s:?}: the constructor makes different envs",
                                cfg.factory,
                                e.obs_shapes()
                            )));
                        }
                        Some(_) => {}
                    }
                    Ok(e)
                });
            env.map(|e| Box::new(e) as Box<dyn Environment>)
                .map_err(|e| {
                    let msg = e.value(py).to_string();
                    keep(&failure, e, msg)
                })
        })
    }));
    Ok((maker, shapes))
}
