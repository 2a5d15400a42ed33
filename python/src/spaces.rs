//! A PettingZoo env's spaces as eamarl reads them: a flat `Box` observation per agent, and
//! its action space ([`ActSpace`]: `Discrete`, `MultiDiscrete` or a bounded `Box`) as the
//! actor's head and as the env takes an action.

use numpy::PyArray1;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use eamarl::env::{ActionHead, EnvSpec};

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
    pub(crate) fn head(&self) -> ActionHead {
        match self {
            ActSpace::Discrete { n, .. } => ActionHead::Hard(vec![*n]),
            ActSpace::MultiDiscrete { nvec, .. } => ActionHead::Hard(nvec.clone()),
            ActSpace::Box { .. } => ActionHead::Tanh,
        }
    }

    /// The actor's columns for this space.
    pub(crate) fn dim(&self) -> usize {
        match self {
            ActSpace::Discrete { n, .. } => *n,
            ActSpace::MultiDiscrete { nvec, .. } => nvec.iter().sum(),
            ActSpace::Box { low, .. } => low.len(),
        }
    }

    /// The env's action from the actor's columns `a` (soft vectors or tanh values).
    pub(crate) fn to_env<'py>(&self, py: Python<'py>, a: &[f32]) -> PyResult<Bound<'py, PyAny>> {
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

/// The spaces module of gymnasium, for `isinstance`.
pub(crate) fn spaces_module<'py>(py: Python<'py>) -> PyResult<Bound<'py, PyModule>> {
    py.import("gymnasium.spaces")
}

/// `name`'s observation space as eamarl reads it: a `Box` of any shape, flattened row-major
/// (numpy's C order, as `ravel` reads it); its size and its shape.
pub(crate) fn obs_dim(
    spaces: &Bound<'_, PyModule>,
    name: &str,
    space: &Bound<'_, PyAny>,
) -> PyResult<(usize, Vec<usize>)> {
    if !space.is_instance(&spaces.getattr("Box")?)? {
        return Err(PyValueError::new_err(format!(
            "agent {name}: observation space {space} is not a Box: eamarl trains on Box \
             observations of any shape (flatten it first, e.g. with \
             gymnasium.spaces.flatten_space and gymnasium.spaces.flatten)"
        )));
    }
    let shape: Vec<usize> = space.getattr("shape")?.extract()?;
    let size: usize = shape.iter().product();
    if size == 0 {
        return Err(PyValueError::new_err(format!(
            "agent {name}: observation space {space} has shape {shape:?}: it holds no value"
        )));
    }
    Ok((size, shape))
}

/// `name`'s action space as eamarl acts in it.
pub(crate) fn act_space(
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
