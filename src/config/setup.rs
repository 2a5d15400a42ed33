//! What a checkpoint must agree with to be loaded into a config ([`RunConfig::setup`]).

use std::collections::BTreeMap;

use crate::algo::settings::ShareParams;
use crate::config::tables::RunConfig;
use crate::env::scenarios::EnvConfig;

impl RunConfig {
    /// What a checkpoint must agree with to be loaded into this config: the environment
    /// (scenario, sizes, rewards, physics options) and the networks' shapes, as dotted keys,
    /// with the defaults of this config's scenario beside them.
    pub fn setup(&self) -> Setup {
        let mut keys = env_setup(&self.env);
        // an option a later version added is absent from the checkpoints an earlier one
        // wrote: there it had its default's behaviour
        let defaults = toml::from_str::<EnvConfig>(&format!(
            "scenario = {}",
            toml::Value::try_from(self.env.scenario).expect("scenario serialises")
        ))
        .map(|d| env_setup(&d))
        .unwrap_or_default();
        let out = &mut keys;
        out.insert(
            "algo.kind".into(),
            format!("{:?}", self.algo.kind).to_lowercase(),
        );
        out.insert("algo.hidden".into(), self.algo.hidden.to_string());
        // which networks exist (a checkpoint before sharing was an option had none shared)
        out.insert(
            "algo.share_params".into(),
            self.algo.share_params.as_str().into(),
        );
        for (team, t) in &self.teams {
            if let Some(k) = t.kind {
                out.insert(
                    format!("teams.{team}.kind"),
                    format!("{k:?}").to_lowercase(),
                );
            }
            if let Some(s) = t.share_params {
                out.insert(format!("teams.{team}.share_params"), s.as_str().into());
            }
        }
        let mut defaults = defaults;
        defaults.insert("algo.share_params".into(), ShareParams::No.as_str().into());
        Setup { keys, defaults }
    }
}

/// What a checkpoint must agree with ([`RunConfig::setup`]): `keys`, as a checkpoint stores
/// them, and `defaults`, the value a key has had where a checkpoint lacks it (an option added
/// after the checkpoint was written).
#[derive(Clone, Debug, PartialEq)]
pub struct Setup {
    pub keys: BTreeMap<String, String>,
    pub defaults: BTreeMap<String, String>,
}

/// `[env]` as dotted keys: the physics options and the chosen scenario's parameters.
fn env_setup(env: &EnvConfig) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut table = toml::Value::try_from(env).expect("env config serialises");
    // only the chosen scenario's parameters matter
    let chosen = toml::Value::try_from(env.scenario).expect("scenario serialises");
    if let (toml::Value::Table(t), Some(chosen)) = (&mut table, chosen.as_str()) {
        t.retain(|k, v| !v.is_table() || k == chosen);
    }
    flatten("env", &table, &mut out);
    out
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut BTreeMap<String, String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                flatten(&format!("{prefix}.{k}"), v, out);
            }
        }
        other => {
            out.insert(prefix.to_string(), other.to_string());
        }
    }
}
