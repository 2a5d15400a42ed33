//! What goes on top of a config file: `--set` overrides (dotted key, TOML value), as if the
//! file had said so, and the command-line [`Flags`].

use std::path::Path;

use crate::config::parse::read_table;
use crate::config::tables::{ConfigError, RunConfig};
use crate::device::DeviceKind;
use crate::env::scenarios::EnvConfig;

/// The command-line flags that override a config (`None`: keep the config's).
#[derive(Clone, Debug, Default)]
pub struct Flags {
    pub seed: Option<u64>,
    pub episodes: Option<usize>,
    pub device: Option<DeviceKind>,
    pub name: Option<String>,
    pub threads: Option<usize>,
}

impl Flags {
    /// Put the given flags on `cfg`; returns the names of those given (`--seed`, …), for the
    /// source that errors name.
    pub fn apply(&self, cfg: &mut RunConfig) -> Vec<&'static str> {
        let mut given = Vec::new();
        if let Some(s) = self.seed {
            cfg.seed = s;
            given.push("--seed");
        }
        if let Some(e) = self.episodes {
            cfg.train.episodes = e;
            given.push("--episodes");
        }
        if let Some(d) = self.device {
            cfg.device = d;
            given.push("--device");
        }
        if let Some(n) = &self.name {
            cfg.name = n.clone();
            given.push("--name");
        }
        if let Some(t) = self.threads {
            cfg.threads = t;
            given.push("--threads");
        }
        given
    }
}

impl RunConfig {
    /// Read a config file and apply `overrides` (dotted key, TOML value) on top of it, as if
    /// the file had said so; errors name the file and the key (`file with --set k=v: k: …`).
    pub fn load_with(
        path: &Path,
        overrides: &[(String, toml::Value)],
    ) -> Result<Self, ConfigError> {
        if overrides.is_empty() {
            return Self::load(path);
        }
        let file = path.display().to_string();
        Self::with_overrides(read_table(path)?, &file, overrides)
    }

    /// A new run's configuration on a Python env (what `eamarl.train` trains): the config file
    /// `base` (or the defaults) with `name`, its `[env]` replaced by `env`, then `overrides`
    /// (dotted key, TOML value) applied; errors name `base` (or `source`) and the key.
    pub fn for_python_env(
        base: Option<&Path>,
        source: &str,
        name: &str,
        env: &EnvConfig,
        overrides: &[(String, toml::Value)],
    ) -> Result<Self, ConfigError> {
        let file = base.map_or_else(|| source.to_string(), |p| p.display().to_string());
        let mut table = match base {
            Some(path) => read_table(path)?,
            None => toml::Table::new(),
        };
        table.insert("name".into(), toml::Value::String(name.to_string()));
        let env = toml::Value::try_from(env).map_err(|e| ConfigError {
            file: file.clone(),
            key: "env".into(),
            message: e.to_string(),
        })?;
        table.insert("env".into(), env);
        Self::with_overrides(table, &file, overrides)
    }

    /// `table` (read from `file`) with `overrides` (dotted key, TOML value) applied, parsed;
    /// errors name `file`, with the overrides, and the key.
    fn with_overrides(
        mut table: toml::Table,
        file: &str,
        overrides: &[(String, toml::Value)],
    ) -> Result<Self, ConfigError> {
        let mut source = file.to_string();
        for (key, value) in overrides {
            set_dotted(&mut table, key, value.clone()).map_err(|message| ConfigError {
                file: file.to_string(),
                key: key.clone(),
                message,
            })?;
            source += &format!(" with {key} = {value}");
        }
        let text = toml::to_string(&table).expect("a TOML table always serialises");
        Self::parse(&text, &source)
    }
}

/// Set `key` (dotted: `algo.ea.times`) in `table`, creating the tables on its way.
fn set_dotted(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.trim().is_empty()) {
        return Err("not a dotted key (like algo.ea.times)".into());
    }
    let (last, path) = parts.split_last().expect("split gives at least one part");
    let mut t = table;
    for (i, p) in path.iter().enumerate() {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        t = entry
            .as_table_mut()
            .ok_or_else(|| format!("{} is a value, not a table", parts[..=i].join(".")))?;
    }
    t.insert(last.to_string(), value);
    Ok(())
}

/// A `KEY=VALUE` of the command line: the value is TOML (`3`, `0.01`, `true`, `"fresh"`),
/// and a bare word that is not TOML is taken as a string (`minibatch=fresh`).
pub fn parse_override(s: &str) -> Result<(String, toml::Value), String> {
    let (k, v) = s
        .split_once('=')
        .ok_or_else(|| format!("{s:?}: expected KEY=VALUE (like algo.ea.times=3)"))?;
    let (k, v) = (k.trim(), v.trim());
    if k.is_empty() {
        return Err(format!("{s:?}: empty key"));
    }
    let value = toml::from_str::<toml::Table>(&format!("v = {v}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(v.to_string()));
    Ok((k.to_string(), value))
}
