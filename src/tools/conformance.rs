//! Replays golden MPE traces (`../shared/golden/README.md`, schema 1) on our world and reports
//! the largest deviation of every quantity.

use std::path::Path;

use serde_json::Value;

use crate::env::Env;
use crate::env::npexp::Exp;
use crate::env::scenario::{Common, MpeArgs, Scenario};
use crate::env::scenarios::ScenarioKind;
use crate::env::world::{ActionSign, Integrator};

/// Absolute tolerance on forces, states, observations and benchmark values.
pub const ABS_TOL: f64 = 1e-12;
/// Relative tolerance on rewards (numpy's vectorised `exp` may differ by 1 ulp).
pub const REL_TOL: f64 = 1e-12;

/// A trace that cannot be replayed: which file, which field, what is wrong.
#[derive(Debug, thiserror::Error)]
#[error("{file}: {field}: {message}")]
pub struct TraceError {
    pub file: String,
    pub field: String,
    pub message: String,
}

/// Quantities compared at every step.
pub const QUANTITIES: [&str; 8] = [
    "applied_u",
    "applied_c",
    "pos",
    "vel",
    "c",
    "obs_f64",
    "obs_f32",
    "benchmark",
];

/// Outcome of replaying one trace.
#[derive(Clone, Debug)]
pub struct Report {
    pub file: String,
    pub scenario: String,
    pub steps: usize,
    /// Largest absolute deviation per entry of [`QUANTITIES`].
    pub max_abs: [f64; 8],
    /// Largest relative deviation of the rewards.
    pub reward_rel: f64,
    /// Truncation flags agreed at every step.
    pub flags_ok: bool,
    /// The numpy `exp` / `arctan2` the replay used: the C library's, or SVML's where that
    /// replays the trace closer (the trace was made by a numpy on an AVX-512 CPU).
    pub numpy_math: Exp,
}

impl Report {
    pub fn passed(&self) -> bool {
        self.flags_ok && self.max_abs.iter().all(|&d| d <= ABS_TOL) && self.reward_rel <= REL_TOL
    }

    /// One line: verdict, scenario, steps, then each quantity's largest deviation.
    pub fn line(&self) -> String {
        let mut s = format!(
            "{} {} ({}, {} steps):",
            if self.passed() { "PASS" } else { "FAIL" },
            self.file,
            self.scenario,
            self.steps
        );
        for (q, d) in QUANTITIES.iter().zip(&self.max_abs) {
            s += &format!(" {q}={d:.1e}");
        }
        s += &format!(" reward_rel={:.1e}", self.reward_rel);
        if self.numpy_math == Exp::Svml {
            s += " (numpy's SVML exp/arctan2)";
        }
        if !self.flags_ok {
            s += " truncation flags differ";
        }
        s
    }
}

struct Trace<'a> {
    file: &'a str,
}

impl Trace<'_> {
    fn err(&self, field: &str, message: impl Into<String>) -> TraceError {
        TraceError {
            file: self.file.to_string(),
            field: field.to_string(),
            message: message.into(),
        }
    }
    fn get<'v>(&self, v: &'v Value, path: &str) -> Result<&'v Value, TraceError> {
        path.split('.').try_fold(v, |v, k| {
            match k.parse::<usize>() {
                Ok(i) => v.get(i),
                Err(_) => v.get(k),
            }
            .ok_or_else(|| self.err(path, "missing"))
        })
    }
    fn f64(&self, v: &Value, path: &str) -> Result<f64, TraceError> {
        self.get(v, path)?
            .as_f64()
            .ok_or_else(|| self.err(path, "not a number"))
    }
    /// A number, or the numbers of a nested array (benchmark data may be a tuple of arrays), in
    /// order; `{}` (a scenario without benchmark data) is none.
    fn vec(&self, v: &Value, path: &str) -> Result<Vec<f64>, TraceError> {
        fn flat(v: &Value, out: &mut Vec<f64>) -> bool {
            match v {
                Value::Number(x) => x.as_f64().map(|x| out.push(x)).is_some(),
                // mpe2's `None` (collect_treasure's empty-handed collector)
                Value::Null => {
                    out.push(f64::NAN);
                    true
                }
                Value::Array(a) => a.iter().all(|x| flat(x, out)),
                Value::Object(o) => o.is_empty(),
                _ => false,
            }
        }
        let mut out = vec![];
        if flat(self.get(v, path)?, &mut out) {
            Ok(out)
        } else {
            Err(self.err(path, "not a number array"))
        }
    }
    fn usize(&self, v: &Value, path: &str) -> Result<usize, TraceError> {
        self.get(v, path)?
            .as_u64()
            .map(|x| x as usize)
            .ok_or_else(|| self.err(path, "not a non-negative integer"))
    }
}

/// Build the scenario a trace was recorded with.
fn scenario_of(t: &Trace, d: &Value) -> Result<(Box<dyn Scenario>, usize, bool), TraceError> {
    let module = t
        .get(d, "env.module")?
        .as_str()
        .ok_or_else(|| t.err("env.module", "not a string"))?;
    let kw = t.get(d, "env.kwargs")?;
    let original = t.get(d, "package.name")?.as_str() == Some("multiagent-particle-envs");
    let (integrator, action_sign) = if original {
        (Integrator::Original, ActionSign::Original)
    } else {
        (Integrator::Mpe2, ActionSign::Mpe2)
    };
    let max_steps = if original {
        t.usize(kw, "max_episode_len")?
    } else {
        t.usize(kw, "max_cycles")?
    };
    let name = module.rsplit('.').next().unwrap_or(module);
    let common = Common {
        integrator,
        action_sign,
        max_steps,
    };
    let args = MpeArgs {
        kwargs: kw,
        original,
    };
    let scenario = ScenarioKind::from_name(name)
        .and_then(|k| k.from_mpe(&args, &common))
        .ok_or_else(|| {
            let mpe: Vec<&str> = ScenarioKind::ALL
                .iter()
                .filter(|k| k.from_mpe(&args, &common).is_some())
                .map(|k| k.name())
                .collect();
            t.err(
                "env.module",
                format!(
                    "scenario {module:?} is not supported (supported: {})",
                    mpe.join(", ")
                ),
            )
        })?
        .map_err(|(field, message)| t.err(&field, message))?;
    Ok((scenario, max_steps, original))
}

fn dev(max: &mut f64, got: &[f64], want: &[f64]) {
    if got.len() != want.len() {
        *max = f64::INFINITY;
        return;
    }
    for (g, w) in got.iter().zip(want) {
        // NaN stands for mpe2's `None` on both sides
        let d = if g.is_nan() && w.is_nan() {
            0.0
        } else {
            (g - w).abs()
        };
        if d > *max || d.is_nan() {
            *max = if d.is_nan() { f64::INFINITY } else { d };
        }
    }
}

/// The SHA-256 that a `SHA256SUMS` file (sha256sum's format) beside `path` lists for it.
fn listed_checksum(path: &Path) -> Option<String> {
    let name = path.file_name()?.to_str()?;
    let sums = std::fs::read_to_string(path.with_file_name("SHA256SUMS")).ok()?;
    sums.lines().find_map(|l| {
        let (hash, file) = l.split_once(|c: char| c.is_whitespace())?;
        (file.trim_start().trim_start_matches('*') == name).then(|| hash.to_ascii_lowercase())
    })
}

/// Replay one golden trace file. When a `SHA256SUMS` beside it lists the file, its checksum
/// is verified first. A trace whose rewards the C library's `exp` / `atan2` do not replay
/// exactly is replayed again with SVML's (numpy's on AVX-512 CPUs), and the closer replay
/// reported.
pub fn check_file(path: &Path) -> Result<Report, TraceError> {
    let file = path.display().to_string();
    let t = Trace { file: &file };
    let bytes = std::fs::read(path).map_err(|e| t.err("(file)", format!("cannot read: {e}")))?;
    if let Some(want) = listed_checksum(path)
        && crate::run::checkpoint::sha256_hex(&bytes) != want
    {
        return Err(t.err(
            "(file)",
            "checksum differs from the one in SHA256SUMS beside it (modified or corrupt trace)",
        ));
    }
    let text =
        String::from_utf8(bytes).map_err(|_| t.err("(file)", "cannot read: not UTF-8 text"))?;
    let d: Value =
        serde_json::from_str(&text).map_err(|e| t.err("(file)", format!("not valid JSON: {e}")))?;
    match t.get(&d, "schema_version")?.as_u64() {
        Some(1) => {}
        _ => return Err(t.err("schema_version", "only schema_version 1 is understood")),
    }
    let libm = replay(&t, &d, Exp::Libm)?;
    if libm.reward_rel == 0.0 {
        return Ok(libm);
    }
    let svml = replay(&t, &d, Exp::Svml)?;
    Ok(if svml.reward_rel < libm.reward_rel {
        svml
    } else {
        libm
    })
}

/// Replay the parsed trace `d` with `numpy_math` as the world's `exp` / `atan2`.
fn replay(t: &Trace<'_>, d: &Value, numpy_math: Exp) -> Result<Report, TraceError> {
    let (scenario, max_steps, original) = scenario_of(t, d)?;
    let scenario_name = scenario.name().to_string();
    // an mpe2 trace's reset seed draws what the trace does not record the way mpe2 did (the
    // line's targets) and leaves the reset RNG where mpe2's was (collect_treasure draws
    // respawns from it); the original MPE reset from numpy's global MT19937, not reproduced
    let seed = if original {
        0
    } else {
        t.get(d, "env.reset_seed")?
            .as_u64()
            .ok_or_else(|| t.err("env.reset_seed", "not a non-negative integer"))?
    };
    let mut env = Env::new(scenario, max_steps, seed);
    env.world.exp = numpy_math;
    let names: Vec<String> = t
        .get(d, "agent_order")?
        .as_array()
        .ok_or_else(|| t.err("agent_order", "not an array"))?
        .iter()
        .map(|v| v.as_str().unwrap_or("").to_string())
        .collect();
    check_static(t, d, &env, &names)?;
    let mut r = Replayed::default();
    load_state(t, &mut env, t.get(d, "initial.state")?, "initial.state")?;
    // what the reset drew that the trace does not record (a goal, a key): the scenario
    // finds it in the recorded first observations
    let first: Vec<Vec<f64>> = names
        .iter()
        .map(|name| t.vec(d, &format!("initial.obs_f64.{name}")))
        .collect::<Result<_, _>>()?;
    env.restore_hidden(&first)
        .map_err(|m| t.err("initial.obs_f64", &m))?;
    env.observe();
    for (i, want) in first.iter().enumerate() {
        dev(&mut r.max_abs[5], env.obs(i), want);
    }
    let steps = t
        .get(d, "steps")?
        .as_array()
        .ok_or_else(|| t.err("steps", "not an array"))?;
    for k in 0..steps.len() {
        r.step(t, d, k, &mut env, &names, original)?;
    }
    Ok(Report {
        file: t.file.to_string(),
        scenario: scenario_name,
        steps: steps.len(),
        max_abs: r.max_abs,
        reward_rel: r.reward_rel,
        flags_ok: r.flags_ok,
        numpy_math,
    })
}

/// The trace's agents (`names`, in its order) and landmarks must be the world's: the same
/// count, sizes, accelerations, speeds, observation and action sizes.
fn check_static(t: &Trace<'_>, d: &Value, env: &Env, names: &[String]) -> Result<(), TraceError> {
    let spec = env.spec();
    if names.len() != spec.n_agents() {
        let m = format!(
            "{} agents, the scenario has {}",
            names.len(),
            spec.n_agents()
        );
        return Err(t.err("agent_order", m));
    }
    for (i, name) in names.iter().enumerate() {
        let p = format!("static.agents.{i}");
        let a = t.get(d, &p)?;
        let e = &env.world.entities[i];
        let opt = |k: &str| a.get(k).and_then(Value::as_f64);
        if t.f64(a, "size")? != e.size || opt("accel") != e.accel || opt("max_speed") != e.max_speed
        {
            let m = format!("agent {name:?} differs from this simulator's scenario");
            return Err(t.err(&p, m));
        }
        for (k, dims) in [
            ("obs_dims", &spec.obs_dims),
            ("action_dims", &spec.act_dims),
        ] {
            let key = format!("{k}.{name}");
            let v = t
                .usize(t.get(d, k)?, name)
                .map_err(|_| t.err(&key, "missing"))?;
            if v != dims[i] {
                return Err(t.err(&key, format!("{v}, the scenario has {}", dims[i])));
            }
        }
    }
    let n_lm = env.world.landmarks().len();
    let lms = t.get(d, "static.landmarks")?.as_array().map_or(0, Vec::len);
    if lms != n_lm {
        let m = format!("{lms} landmarks, the scenario has {n_lm}");
        return Err(t.err("static.landmarks", m));
    }
    Ok(())
}

/// Put the recorded state `st` (at `at` in the trace) into the world: every agent's position,
/// velocity and communication, every landmark's position.
fn load_state(t: &Trace<'_>, env: &mut Env, st: &Value, at: &str) -> Result<(), TraceError> {
    let n = env.world.n_agents();
    for i in 0..n {
        let p = format!("{at}.agents.{i}");
        let field = |f: &str| {
            t.vec(st, &format!("agents.{i}.{f}"))
                .map_err(|_| t.err(&p, format!("bad {f}")))
        };
        let (pos, vel, c) = (field("p_pos")?, field("p_vel")?, field("c")?);
        env.world.entities[i].pos = [pos[0], pos[1]];
        env.world.entities[i].vel = [vel[0], vel[1]];
        if c.len() != env.world.dim_c {
            return Err(t.err(&p, "comm state has the wrong length"));
        }
        env.world.agents[i].c = c;
    }
    for l in 0..env.world.landmarks().len() {
        let pos = t.vec(st, &format!("landmarks.{l}.p_pos"))?;
        env.world.entities[n + l].pos = [pos[0], pos[1]];
    }
    Ok(())
}

/// The largest deviations of a replay so far ([`Report`]'s fields).
struct Replayed {
    /// applied u, applied c, position, velocity, communication, float64 and the env's
    /// observations, benchmark data.
    max_abs: [f64; 8],
    /// The largest relative reward error.
    reward_rel: f64,
    /// Every truncation flag as recorded.
    flags_ok: bool,
}

impl Default for Replayed {
    fn default() -> Self {
        Self {
            max_abs: [0.0; 8],
            reward_rel: 0.0,
            flags_ok: true,
        }
    }
}

impl Replayed {
    /// Step `k` of the trace: its recorded actions applied, then every recorded number of
    /// every agent compared with the world's.
    fn step(
        &mut self,
        t: &Trace<'_>,
        d: &Value,
        k: usize,
        env: &mut Env,
        names: &[String],
        original: bool,
    ) -> Result<(), TraceError> {
        let spec = env.spec().clone();
        let sp = |q: &str, name: &str| format!("steps.{k}.{q}.{name}");
        let mut actions = Vec::with_capacity(spec.total_act());
        for (i, name) in names.iter().enumerate() {
            let a = t.vec(d, &sp("actions", name))?;
            if a.len() != spec.act_dims[i] {
                let m = format!("length {}, expected {}", a.len(), spec.act_dims[i]);
                return Err(t.err(&sp("actions", name), m));
            }
            actions.extend(a);
        }
        let truncated = env.step(&actions).truncated;
        let want_trunc = t
            .get(d, &format!("steps.{k}.truncations"))?
            .as_object()
            .is_some_and(|m| !m.is_empty() && m.values().all(|v| v.as_bool() == Some(true)));
        if truncated != want_trunc {
            self.flags_ok = false;
        }
        let max = &mut self.max_abs;
        for (i, name) in names.iter().enumerate() {
            let w = &env.world;
            dev(
                &mut max[0],
                &w.agents[i].u,
                &t.vec(d, &sp("applied_u", name))?,
            );
            let want_c = t.vec(d, &sp("applied_c", name))?;
            let got_c = if w.agents[i].silent {
                vec![0.0; want_c.len()]
            } else {
                w.agents[i].ac.clone()
            };
            dev(&mut max[1], &got_c, &want_c);
            let sa = |f: &str| t.vec(d, &format!("steps.{k}.state.agents.{i}.{f}"));
            dev(&mut max[2], &w.entities[i].pos, &sa("p_pos")?);
            dev(&mut max[3], &w.entities[i].vel, &sa("p_vel")?);
            dev(&mut max[4], &w.agents[i].c, &sa("c")?);
            let o = env.obs(i);
            dev(&mut max[5], o, &t.vec(d, &sp("obs_f64", name))?);
            // MPE2 hands out float32 observations; the original MPE float64 ones.
            let o32: Vec<f64> = if original {
                o.to_vec()
            } else {
                o.iter().map(|&x| x as f32 as f64).collect()
            };
            dev(&mut max[6], &o32, &t.vec(d, &sp("obs", name))?);
            let bench = t.vec(d, &sp("benchmark_data", name))?;
            dev(&mut max[7], &env.benchmark(i), &bench);
            let want_r = t.f64(d, &sp("rewards", name))?;
            let got_r = env.rewards()[i];
            let rel = (got_r - want_r).abs() / want_r.abs().max(1e-300);
            let rel = if got_r == want_r {
                0.0
            } else if rel.is_nan() {
                f64::INFINITY
            } else {
                rel
            };
            self.reward_rel = self.reward_rel.max(rel);
        }
        Ok(())
    }
}
