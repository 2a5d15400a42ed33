//! A Rust program's own environment, trained, resumed and evaluated like eamarl's scenarios
//! (`examples/own_env.rs` shows it whole).
//!
//! The program gives its env a name and a maker ([`OwnEnv`]); a config says `[env] scenario =
//! "rust"`, `[env.rust] name = "<that name>"` and the maker's `[env.rust.params]`. The run folder
//! records exactly that (nothing else poses as the env), so the program resumes or evaluates a
//! run by giving the same `OwnEnv`: a run of another env's name is refused. The CLI cannot make
//! such an env and says so in one line.
//!
//! Resolving a run checks the env against the rules of [`Environment`]: its spec
//! ([`crate::env::EnvSpec::check`]), and that its resets draw only from its own reset RNG (what
//! checkpoints save, so that a resume is exact). Each broken rule is one line naming the config
//! and `env.rust`. While training, a step at `spec.max_steps` that ends nothing is an error too
//! ([`crate::env::Ruled`]).

use std::sync::Arc;

use crate::config::{
    ConfigError, EnvMaker, Flags, Resolved, RunConfig, ScenarioKind, Source, resolve_with,
};
use crate::env::{EnvError, Environment};

/// The function behind an [`OwnEnv`]: the run's `[env.rust.params]` and a seed in, an env reset
/// with that seed out.
pub type MakeOwn =
    dyn Fn(&toml::Table, u64) -> Result<Box<dyn Environment>, EnvError> + Send + Sync;

/// An environment of the program's own, under its name.
#[derive(Clone)]
pub struct OwnEnv {
    name: String,
    make: Arc<MakeOwn>,
}

/// Steps of the reset-RNG check (from the same state, two envs must agree on each).
const RULE_STEPS: usize = 5;

impl OwnEnv {
    /// The env called `name` (what run folders record as `[env.rust] name`), made by `make`.
    pub fn new(
        name: impl Into<String>,
        make: impl Fn(&toml::Table, u64) -> Result<Box<dyn Environment>, EnvError>
        + Send
        + Sync
        + 'static,
    ) -> Self {
        Self {
            name: name.into(),
            make: Arc::new(make),
        }
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// A run on this env: a new one from a config file (`Source::File`), or one a folder holds
    /// (`Source::Run`, to resume or evaluate it), with `flags` on top, as
    /// [`crate::config::resolve`] does for the built-in scenarios.
    pub fn resolve(&self, source: Source<'_>, flags: &Flags) -> Result<Resolved, ConfigError> {
        let (cfg, file) = match source {
            Source::File { path, set } => {
                (RunConfig::load_with(path, set)?, path.display().to_string())
            }
            Source::Run(dir) => {
                let path = dir.join("config.toml");
                (RunConfig::load(&path)?, path.display().to_string())
            }
        };
        let err = |key: &str, message: String| ConfigError {
            file: file.clone(),
            key: key.into(),
            message,
        };
        if cfg.env.scenario != ScenarioKind::Rust {
            return Err(err(
                "env.scenario",
                format!(
                    "is \"{}\": the env {:?} trains runs of scenario = \"rust\"",
                    cfg.env.scenario.name(),
                    self.name
                ),
            ));
        }
        let Some(rust) = cfg.env.rust else {
            return Err(err(
                "env.rust",
                format!(
                    "missing: name the env with [env.rust] name = {:?}",
                    self.name
                ),
            ));
        };
        if rust.name != self.name {
            return Err(err(
                "env.rust.name",
                format!(
                    "{:?} is the run's env; the env given is {:?}",
                    rust.name, self.name
                ),
            ));
        }
        let (make, params) = (self.make.clone(), rust.params);
        let maker = EnvMaker(Arc::new(move |seed| make(&params, seed)));
        let run = resolve_with(source, flags, Some(maker))?;
        if run.spec.max_steps != run.cfg.env.max_steps {
            return Err(err(
                "env.max_steps",
                format!(
                    "{}, but the env's spec.max_steps is {}: the run folder's config says how \
                     long an episode is, so the two must agree",
                    run.cfg.env.max_steps, run.spec.max_steps
                ),
            ));
        }
        check_reset_rng(&run).map_err(|m| err("env.rust", format!("{}: {m}", self.name)))?;
        Ok(run)
    }
}

/// Whether `run`'s env keeps the reset-RNG rule of [`Environment`]: two envs made with other
/// seeds agree after `reset(Some(s))`, and after a `reset(None)` from the same reset RNG, on
/// every observation and reward of a few steps.
fn check_reset_rng(run: &Resolved) -> Result<(), String> {
    let made = |seed| run.make_env(seed).map_err(|e| e.to_string());
    let (mut a, mut b) = (made(0)?, made(1)?);
    let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    let seeded = (
        bits(a.reset(Some(99)).map_err(|e| e.0)?),
        bits(b.reset(Some(99)).map_err(|e| e.0)?),
    );
    if seeded.0 != seeded.1 {
        return Err(
            "two envs reset with the same seed (reset(Some(seed))) observe differently: \
                    re-seed the reset RNG there (Pcg64::from_seed_u64(seed))"
                .into(),
        );
    }
    b.set_rng(a.rng().clone());
    let (oa, ob) = (
        bits(a.reset(None).map_err(|e| e.0)?),
        bits(b.reset(None).map_err(|e| e.0)?),
    );
    let actions = vec![0.0f32; run.spec.total_act()];
    let mut same = oa == ob;
    for _ in 0..RULE_STEPS.min(run.spec.max_steps) {
        if !same {
            break;
        }
        let sa = a.step(&actions).map_err(|e| e.0)?;
        let ra = (bits(sa.observations), bits(sa.rewards), sa.ended());
        let sb = b.step(&actions).map_err(|e| e.0)?;
        same = ra == (bits(sb.observations), bits(sb.rewards), sb.ended());
        if ra.2 {
            break;
        }
    }
    if !same {
        return Err(
            "two envs from the same reset RNG state (set_rng, then reset(None)) differ \
                    within their first steps: draw every random number of reset and step from \
                    the env's reset RNG (Environment::rng), which checkpoints save"
                .into(),
        );
    }
    Ok(())
}
