//! An experiment file ([`Experiment`]) expanded into its [`Grid`] of cells, every cell's config
//! checked (with its overrides) before anything runs.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::Error;
use crate::config::{DeviceKind, Flags, Source, resolve};

/// Seeds of an experiment: a list, or a count `n` meaning seeds 1..=n.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum Seeds {
    Count(u64),
    List(Vec<u64>),
}

/// An experiment file (TOML). Paths are relative to the folder the command runs in, like
/// `--config` of `eamarl train`.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
    /// Names the sweep (the Slurm job name).
    pub name: String,
    /// Folder the runs go in (`--runs` overrides it).
    pub runs: PathBuf,
    /// The configs of the grid, in order.
    pub configs: Vec<PathBuf>,
    /// Seeds of every cell: `[1, 2, 3]` or a count (`10` = seeds 1..=10).
    pub seeds: Seeds,
    /// Training episodes of every run (unset: each config's `train.episodes`).
    #[serde(default)]
    pub episodes: Option<usize>,
    /// Device of every run (default: each config's).
    #[serde(default)]
    pub device: Option<DeviceKind>,
    /// Compute threads of every run (default: each config's).
    #[serde(default)]
    pub threads: Option<usize>,
    /// Values set in every run's config (dotted keys: `"train.log_every" = 100`).
    #[serde(default)]
    pub set: BTreeMap<String, toml::Value>,
    /// Values to cross with the configs: each key's list is one axis of the grid
    /// (`"algo.ea.times" = [0, 1, 3]`); a run's name gains `-<last key part><value>`.
    #[serde(default)]
    pub grid: BTreeMap<String, Vec<toml::Value>>,
}

/// Command-line changes to an experiment (scale it down, put the runs elsewhere).
#[derive(Clone, Debug, Default)]
pub struct Scale {
    pub runs: Option<PathBuf>,
    pub episodes: Option<usize>,
    /// Keep the first N seeds.
    pub seeds: Option<usize>,
    /// Train every run on this device instead of the file's (or each config's).
    pub device: Option<DeviceKind>,
}

/// One run of the grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    pub name: String,
    pub config: PathBuf,
    pub seed: u64,
    /// `set` then this cell's grid values.
    pub overrides: Vec<(String, toml::Value)>,
    pub episodes: usize,
    pub device: Option<DeviceKind>,
    pub threads: Option<usize>,
}

impl Cell {
    /// What the cell sets on top of its config, as command-line flags would.
    pub fn flags(&self) -> Flags {
        Flags {
            seed: Some(self.seed),
            episodes: Some(self.episodes),
            device: self.device,
            name: Some(self.name.clone()),
            threads: self.threads,
        }
    }
}

/// The grid of an experiment file: its cells in order (seed-major: every config and override
/// of seed 1 first, so a sweep stopped half-way has all of its rows at fewer seeds).
#[derive(Clone, Debug)]
pub struct Grid {
    pub file: PathBuf,
    pub name: String,
    pub runs: PathBuf,
    pub cells: Vec<Cell>,
    pub scale: Scale,
    /// The most compute threads any new run of the grid uses (its config's, or the file's).
    pub threads_per_run: usize,
    /// The devices new runs of the grid train on (each opened before a sweep starts).
    pub devices: Vec<DeviceKind>,
}

fn bad(file: &Path, key: &str, msg: impl std::fmt::Display) -> Error {
    Error::Usage(format!("{}: {key}: {msg}", file.display()))
}

/// A grid value as it appears in a run name: `3`, `0.01`, `fresh` (other characters → `_`).
fn name_part(v: &toml::Value) -> String {
    let s = match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    };
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '.' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

impl Grid {
    /// Read an experiment file, expand its grid and check every cell's config (with its
    /// overrides) before anything runs.
    pub fn load(file: &Path, scale: Scale) -> Result<Self, Error> {
        let text = fs::read_to_string(file)
            .map_err(|e| bad(file, "(file)", format!("cannot read: {e}")))?;
        let exp: Experiment = toml::from_str(&text)
            .map_err(|e| bad(file, "(file)", e.message().replace('\n', " ")))?;
        Self::expand(file, exp, scale)
    }

    /// The cells of `exp` (read from `file`).
    pub fn expand(file: &Path, exp: Experiment, scale: Scale) -> Result<Self, Error> {
        let mut seeds: Vec<u64> = match &exp.seeds {
            Seeds::Count(n) => (1..=*n).collect(),
            Seeds::List(v) => v.clone(),
        };
        if seeds.is_empty() {
            return Err(bad(file, "seeds", "no seeds"));
        }
        if seeds.iter().collect::<BTreeSet<_>>().len() != seeds.len() {
            return Err(bad(file, "seeds", "a seed is listed twice"));
        }
        if let Some(n) = scale.seeds {
            if n == 0 {
                return Err(Error::Usage("--seeds must be at least 1".into()));
            }
            seeds.truncate(n);
        }
        let episodes = scale.episodes.or(exp.episodes);
        if episodes == Some(0) {
            return Err(bad(file, "episodes", "must be at least 1"));
        }
        if exp.configs.is_empty() {
            return Err(bad(file, "configs", "no configs"));
        }
        if let Some(t) = exp.threads
            && t == 0
        {
            return Err(bad(file, "threads", "must be at least 1"));
        }
        for (k, vs) in &exp.grid {
            if vs.is_empty() {
                return Err(bad(file, &format!("grid.{k}"), "an empty list"));
            }
        }
        // the grid's value combinations, the last key varying fastest
        let mut combos: Vec<Vec<(String, toml::Value)>> = vec![vec![]];
        for (k, vs) in &exp.grid {
            combos = combos
                .into_iter()
                .flat_map(|c| {
                    vs.iter().map(move |v| {
                        let mut c = c.clone();
                        c.push((k.clone(), v.clone()));
                        c
                    })
                })
                .collect();
        }
        let fixed: Vec<(String, toml::Value)> = exp
            .set
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        let mut cells = Vec::new();
        let mut names = BTreeMap::new();
        let mut threads_per_run = 1;
        let mut devices = Vec::new();
        let device = scale.device.or(exp.device);
        for &seed in &seeds {
            for config in &exp.configs {
                for combo in &combos {
                    let overrides: Vec<_> = fixed.iter().chain(combo).cloned().collect();
                    let flags = Flags {
                        seed: Some(seed),
                        episodes,
                        device,
                        threads: exp.threads,
                        ..Default::default()
                    };
                    // every cell must be a valid run before any is trained
                    let source = Source::File {
                        path: config,
                        set: &overrides,
                    };
                    let run = resolve(source, &flags)
                        .map_err(|e| Error::Usage(format!("{}: configs: {e}", file.display())))?;
                    let cfg = &run.cfg;
                    threads_per_run = threads_per_run.max(cfg.threads);
                    if !devices.contains(&cfg.device) {
                        devices.push(cfg.device);
                    }
                    let mut name = cfg.name.clone();
                    for (k, v) in combo {
                        let last = k.rsplit('.').next().unwrap_or(k);
                        name += &format!("-{last}{}", name_part(v));
                    }
                    name += &format!("-s{seed}");
                    if let Some(prev) = names.insert(name.clone(), config.clone()) {
                        return Err(bad(
                            file,
                            "configs",
                            format!(
                                "two cells are both named {name} ({} and {}): give the configs different names",
                                prev.display(),
                                config.display()
                            ),
                        ));
                    }
                    crate::config::check_name(&name).map_err(|m| bad(file, "configs", m))?;
                    cells.push(Cell {
                        name,
                        config: config.clone(),
                        seed,
                        overrides,
                        episodes: cfg.train.episodes,
                        device,
                        threads: exp.threads,
                    });
                }
            }
        }
        Ok(Self {
            file: file.to_path_buf(),
            name: exp.name,
            runs: scale.runs.clone().unwrap_or(exp.runs),
            cells,
            scale,
            threads_per_run,
            devices,
        })
    }

    /// The run folder of a cell.
    pub fn dir(&self, cell: &Cell) -> PathBuf {
        self.runs.join(&cell.name)
    }

    /// The flags that reproduce this grid's scaling in another `eamarl sweep` (a cell).
    pub(super) fn scale_args(&self) -> Vec<String> {
        let mut a = vec![];
        if let Some(r) = &self.scale.runs {
            a.extend(["--runs".to_string(), absolute(r).display().to_string()]);
        }
        if let Some(e) = self.scale.episodes {
            a.extend(["--episodes".to_string(), e.to_string()]);
        }
        if let Some(s) = self.scale.seeds {
            a.extend(["--seeds".to_string(), s.to_string()]);
        }
        if let Some(d) = self.scale.device {
            a.extend(["--device".to_string(), d.to_string()]);
        }
        a
    }
}

/// `p` as an absolute path (as it is when that fails).
pub(super) fn absolute(p: &Path) -> PathBuf {
    std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf())
}
