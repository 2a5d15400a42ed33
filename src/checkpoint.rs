//! Checkpoints: burnpack files for every network and optimiser plus `state.json`, written to a
//! temporary folder and renamed, so a crash never leaves a half-written checkpoint. The file
//! `latest` names the newest complete one.
//!
//! ```text
//! runs/<name>/checkpoints/ep0005000/{agent0_actor.bpk, …, state.json}
//! runs/<name>/checkpoints/latest        → "ep0005000"
//! ```

use std::fs;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::algo::maddpg::Maddpg;
use crate::rng::Pcg64;

/// Format version of `state.json`.
pub const STATE_VERSION: u32 = 1;

/// Counters and RNG states of a run at a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainState {
    pub version: u32,
    /// Finished episodes.
    pub episode: usize,
    /// Environment steps taken.
    pub step: usize,
    /// Update rounds done.
    pub rounds: usize,
    /// Wall seconds of training so far.
    pub wall_s: f64,
    /// Hash of the network-shaping part of the config (catches a foreign checkpoint).
    pub config_hash: String,
    pub env_rng: Pcg64,
    pub act_rng: Pcg64,
    pub learn_rng: Pcg64,
}

/// A checkpoint problem, naming the path.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    #[error("{path}: not a readable checkpoint: {message}")]
    Corrupt { path: String, message: String },
    #[error(
        "{path}: checkpoint of a different setup (config hash {found}, this run has {expected})"
    )]
    Foreign {
        path: String,
        found: String,
        expected: String,
    },
}

fn io(path: &Path, e: impl std::fmt::Display) -> CheckpointError {
    CheckpointError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Folder name of the checkpoint after `episode` episodes.
pub fn name_of(episode: usize) -> String {
    format!("ep{episode:07}")
}

/// Write a checkpoint of `algo` + `state` under `root/ep…`, atomically.
pub fn save(root: &Path, algo: &Maddpg, state: &TrainState) -> Result<PathBuf, CheckpointError> {
    fs::create_dir_all(root).map_err(|e| io(root, e))?;
    let name = name_of(state.episode);
    let tmp = root.join(format!(".tmp-{name}"));
    let fin = root.join(&name);
    if tmp.exists() {
        fs::remove_dir_all(&tmp).map_err(|e| io(&tmp, e))?;
    }
    fs::create_dir_all(&tmp).map_err(|e| io(&tmp, e))?;
    algo.save(&tmp).map_err(|e| io(&tmp, e))?;
    let json = serde_json::to_string_pretty(state).expect("state serialises");
    fs::write(tmp.join("state.json"), json).map_err(|e| io(&tmp, e))?;
    if fin.exists() {
        fs::remove_dir_all(&fin).map_err(|e| io(&fin, e))?;
    }
    fs::rename(&tmp, &fin).map_err(|e| io(&fin, e))?;
    let latest_tmp = root.join(".latest.tmp");
    fs::write(&latest_tmp, &name).map_err(|e| io(&latest_tmp, e))?;
    fs::rename(&latest_tmp, root.join("latest")).map_err(|e| io(root, e))?;
    Ok(fin)
}

/// Resolve `latest` or an episode number to a checkpoint folder under `root`.
pub fn resolve(root: &Path, which: &str) -> Result<PathBuf, CheckpointError> {
    let name = if which == "latest" {
        let p = root.join("latest");
        fs::read_to_string(&p)
            .map_err(|e| io(&p, format!("no checkpoint found ({e})")))?
            .trim()
            .to_string()
    } else {
        let ep: usize = which.parse().map_err(|_| {
            io(
                root,
                format!("--checkpoint {which:?} is neither `latest` nor an episode number"),
            )
        })?;
        name_of(ep)
    };
    let dir = root.join(&name);
    if !dir.is_dir() {
        return Err(io(&dir, "no such checkpoint"));
    }
    Ok(dir)
}

/// Read `state.json` of a checkpoint and check it belongs to this setup.
pub fn read_state(dir: &Path, expected_hash: &str) -> Result<TrainState, CheckpointError> {
    let p = dir.join("state.json");
    let text = fs::read_to_string(&p).map_err(|e| io(&p, e))?;
    let state: TrainState = serde_json::from_str(&text).map_err(|e| CheckpointError::Corrupt {
        path: p.display().to_string(),
        message: e.to_string(),
    })?;
    if state.version != STATE_VERSION {
        return Err(CheckpointError::Corrupt {
            path: p.display().to_string(),
            message: format!(
                "state version {} (this build reads {STATE_VERSION})",
                state.version
            ),
        });
    }
    if state.config_hash != expected_hash {
        return Err(CheckpointError::Foreign {
            path: p.display().to_string(),
            found: state.config_hash,
            expected: expected_hash.to_string(),
        });
    }
    Ok(state)
}

/// Load the networks and optimisers of a checkpoint into `algo`.
pub fn load_nets(dir: &Path, algo: &mut Maddpg) -> Result<(), CheckpointError> {
    algo.load(dir)
        .map_err(|(path, e)| CheckpointError::Corrupt {
            path,
            message: e.to_string().lines().next().unwrap_or("").to_string(),
        })
}

/// FNV-1a of a string, hex.
pub fn fnv_hex(s: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in s.bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}
