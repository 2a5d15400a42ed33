//! What `eamarl.train`, `eamarl.evaluate` and `Policy.load` call for runs on a Python env:
//! the run resolved with the env's maker, trained or evaluated with the GIL released (Ctrl-C
//! stops at the next episode), the env's exception raised where the run stopped on it.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, PoisonError};
use std::time::Duration;

use pyo3::exceptions::{
    PyFloatingPointError, PyKeyboardInterrupt, PyOSError, PyRuntimeError, PyValueError,
};
use pyo3::prelude::*;

use eamarl::Error;
use eamarl::config::{EnvConfig, Flags, Resolved, RunConfig, ScenarioKind, Source, resolve_with};

use crate::factory::{EnvFn, factory_of, python_maker};
use crate::pyenv::{Failure, PyEnv, kept};
use crate::spaces::ActSpace;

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
pub(crate) fn config_err(e: eamarl::config::ConfigError, failure: &Failure) -> PyErr {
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
        ScenarioKind::Python => Some(python_maker(py, &cfg.env, env_fn, &path, failure.clone())?.0),
        _ => None,
    };
    resolve_with(Source::Run(dir), flags, maker).map_err(|e| config_err(e, failure))
}

/// Run `f` on a thread of its own while this (the interpreter's main) thread waits with the
/// GIL released, checking for signals: a Ctrl-C sets `stop`, which ends training at the next
/// episode boundary with a checkpoint.
pub(crate) fn detached<R: Send>(
    py: Python<'_>,
    stop: &AtomicBool,
    f: impl FnOnce() -> R + Send,
) -> R {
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
        let mut cfg =
            RunConfig::for_python_env(config.map(Path::new), "eamarl.train", &name, &env, &parsed)
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let (maker, shapes) = python_maker(
            py,
            &cfg.env,
            EnvFn::given(env_fn),
            Path::new("eamarl.train"),
            failure.clone(),
        )?;
        cfg.seed = seed.unwrap_or(cfg.seed);
        cfg.train.episodes = episodes.unwrap_or(cfg.train.episodes);
        cfg.device = device.unwrap_or(cfg.device);
        cfg.threads = threads.unwrap_or(cfg.threads);
        cfg.fix_anneal();
        let mut run = cfg
            .resolve_with("eamarl.train", Some(maker))
            .map_err(|e| config_err(e, &failure))?;
        // resolving made the env once (for its spec): the run records the shapes it flattens
        let made = shapes
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .clone();
        if let (Some(p), Some(s)) = (run.cfg.env.python.as_mut(), made) {
            p.obs_shapes = s;
        }
        run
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
