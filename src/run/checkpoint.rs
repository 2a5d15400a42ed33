//! Checkpoints: burnpack files for every network and optimiser, `state.json` (counters, RNG
//! states, the log window, the replay buffer's segment list), PER priorities, and a
//! `SHA256SUMS` manifest of every file in the folder (`sha256sum -c SHA256SUMS` checks it by
//! hand). A checkpoint is written into a temporary folder and renamed, so a crash never leaves
//! a half-written one; load verifies every checksum before it reads a byte.
//!
//! The replay buffer is persisted incrementally: each checkpoint writes one segment file with
//! the transitions pushed since the previous checkpoint, and its `state.json` lists (with their
//! SHA-256) the segments that together hold what the ring holds now.
//!
//! ```text
//! runs/<name>/checkpoints/ep0005000/{agent0_actor.bpk, …, per.bin, state.json, SHA256SUMS}
//! runs/<name>/checkpoints/buffer/seg-000000000000-000000125000.bin
//! runs/<name>/checkpoints/latest        → "ep0005000"
//! ```

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use crate::algo::Learners;
use crate::config::Setup;
use crate::rng::Pcg64;
use crate::run::metrics::WindowState;

/// Format version of `state.json`.
pub const STATE_VERSION: u32 = 2;
/// The manifest of a checkpoint folder.
pub const SUMS: &str = "SHA256SUMS";
/// The state file of a checkpoint folder.
pub const STATE: &str = "state.json";
/// PER priorities (when PER is on).
pub const PER: &str = "per.bin";
/// Folder (under `checkpoints/`) of the replay buffer's segments.
pub const BUFFER_DIR: &str = "buffer";

/// A segment of the persisted replay buffer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentRef {
    /// File name under `checkpoints/buffer/`.
    pub file: String,
    pub sha256: String,
}

/// The replay buffer at a checkpoint: how many pushes, and the segments that hold them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BufferState {
    pub pushed: u64,
    pub segments: Vec<SegmentRef>,
}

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
    /// Single-agent updates done.
    pub updates: usize,
    /// Wall seconds of training so far.
    pub wall_s: f64,
    /// What shapes the networks and the data (dotted key → value), to refuse a foreign one.
    pub setup: BTreeMap<String, String>,
    /// The environment RNG before the reset that starts the next episode.
    pub env_rng: Pcg64,
    pub act_rng: Pcg64,
    pub learn_rng: Pcg64,
    /// Length of `metrics.csv` when this checkpoint was taken.
    pub metrics_bytes: u64,
    /// Length of `eval.csv` then (runs that evaluate while training).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub eval_bytes: Option<u64>,
    pub window: WindowState,
    /// Updates each agent's learner has done (MATD3's policy delay counts them); empty in
    /// checkpoints of an older eamarl, where they follow from `rounds`.
    #[serde(default)]
    pub learner_steps: Vec<u64>,
    /// Per learner: the running moments of its rewards (runs with `reward_norm = "running"`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub reward_moments: Vec<crate::algo::learners::RewardMoments>,
    /// `None` when the run does not persist its buffer (resume refills it by warm-up).
    pub buffer: Option<BufferState>,
    /// Whether `per.bin` holds PER priorities.
    pub per: bool,
}

/// A checkpoint problem, naming the path.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    #[error("{path}: not a readable checkpoint: {message}")]
    Corrupt { path: String, message: String },
    #[error("{path}: checkpoint of a different setup: {differences}")]
    Foreign { path: String, differences: String },
    #[error(
        "{path}: a symbolic link; eamarl writes none, so it is not this run's own file (not followed)"
    )]
    Link { path: String },
}

fn io(path: &Path, e: impl std::fmt::Display) -> CheckpointError {
    CheckpointError::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

fn corrupt(path: &Path, message: impl Into<String>) -> CheckpointError {
    CheckpointError::Corrupt {
        path: path.display().to_string(),
        message: message.into(),
    }
}

/// Lower-case hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Write `bytes` to `path` and flush them to disk.
fn write_synced(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    let mut f = fs::File::create(path).map_err(|e| io(path, e))?;
    f.write_all(bytes)
        .and_then(|_| f.sync_all())
        .map_err(|e| io(path, e))
}

/// Folder name of the checkpoint after `episode` episodes.
pub fn name_of(episode: usize) -> String {
    format!("ep{episode:07}")
}

/// The episode of a checkpoint folder name (`ep0005000` → 5000).
pub fn episode_of(name: &str) -> Option<usize> {
    let digits = name.strip_prefix("ep")?;
    (digits.len() == 7 && digits.bytes().all(|b| b.is_ascii_digit()))
        .then(|| digits.parse().ok())
        .flatten()
}

/// Whether `name` is one plain file name as eamarl writes them: ASCII letters, digits, `_`,
/// `-` and `.`, not starting with `.` (so no `..`, no path separator, no absolute path).
pub fn is_plain_name(name: &str) -> bool {
    !name.is_empty()
        && !name.starts_with('.')
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.')
}

/// Whether `name` is a file a checkpoint folder holds.
pub fn is_checkpoint_file(name: &str) -> bool {
    is_plain_name(name)
        && (name == STATE
            || name == SUMS
            || name == PER
            || ((name.starts_with("agent")
                || name.starts_with("team_")
                || name.starts_with("group"))
                && name.ends_with(".bpk")))
}

/// Refuse `path` when it is a symbolic link: eamarl writes none, so one among a run's files
/// was put there by someone else and may lead out of the run folder.
pub fn not_a_link(path: &Path) -> Result<(), CheckpointError> {
    match fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => Err(CheckpointError::Link {
            path: path.display().to_string(),
        }),
        _ => Ok(()),
    }
}

/// File name of the buffer segment holding pushes `start..end`.
pub fn segment_name(start: u64, end: u64) -> String {
    format!("seg-{start:012}-{end:012}.bin")
}

/// The (start, end) pushes of a segment file name (`seg-START-END.bin`, twelve digits each),
/// or `None` for any other name.
pub fn segment_range(file: &str) -> Option<(u64, u64)> {
    let (a, b) = file
        .strip_prefix("seg-")?
        .strip_suffix(".bin")?
        .split_once('-')?;
    let digits = |s: &str| s.len() == 12 && s.bytes().all(|c| c.is_ascii_digit());
    (digits(a) && digits(b))
        .then(|| Some((a.parse().ok()?, b.parse().ok()?)))
        .flatten()
}

/// Whether `name` is a buffer segment file (or its temporary).
pub fn is_segment_file(name: &str) -> bool {
    segment_range(name.strip_prefix(".tmp-").unwrap_or(name)).is_some()
}

/// What a new checkpoint writes besides the networks and the state.
pub struct Extras<'a> {
    /// PER priorities ([`crate::data::per::Prioritized::to_bytes`]).
    pub per: Option<Vec<u8>>,
    /// The new buffer segment's bytes ([`crate::data::buffer::ReplayBuffer::segment_bytes`]); the
    /// state's segment list must end with it.
    pub segment: Option<&'a [u8]>,
}

/// Write a checkpoint of `algo` + `state` (+ extras) under `root/ep…`, atomically, and point
/// `latest` at it. The new segment goes to `root/buffer/` first, so a checkpoint never lists a
/// segment that is not on disk.
pub fn save(
    root: &Path,
    algo: &Learners,
    state: &TrainState,
    extras: Extras<'_>,
) -> Result<PathBuf, CheckpointError> {
    fs::create_dir_all(root).map_err(|e| io(root, e))?;
    if let Some(bytes) = extras.segment {
        let seg = state
            .buffer
            .as_ref()
            .and_then(|b| b.segments.last())
            .expect("a new segment is listed last in the state");
        let dir = root.join(BUFFER_DIR);
        fs::create_dir_all(&dir).map_err(|e| io(&dir, e))?;
        let tmp = dir.join(format!(".tmp-{}", seg.file));
        write_synced(&tmp, bytes)?;
        fs::rename(&tmp, dir.join(&seg.file)).map_err(|e| io(&dir.join(&seg.file), e))?;
    }
    let name = name_of(state.episode);
    let tmp = root.join(format!(".tmp-{name}"));
    let fin = root.join(&name);
    if tmp.exists() || tmp.is_symlink() {
        // an interrupted earlier attempt: the temporary folder and all in it are eamarl's own
        fs::remove_dir_all(&tmp).map_err(|e| io(&tmp, e))?;
    }
    fs::create_dir_all(&tmp).map_err(|e| io(&tmp, e))?;
    algo.save(&tmp).map_err(|e| io(&tmp, e))?;
    let json = serde_json::to_string_pretty(state).expect("state serialises");
    write_synced(&tmp.join(STATE), json.as_bytes())?;
    if let Some(per) = &extras.per {
        write_synced(&tmp.join(PER), per)?;
    }
    // exactly the files this checkpoint consists of, whatever else the folder holds
    let mut names = algo.file_names();
    names.push(STATE.to_string());
    if extras.per.is_some() {
        names.push(PER.to_string());
    }
    names.sort();
    let mut sums = String::new();
    for n in &names {
        let p = tmp.join(n);
        let bytes = fs::read(&p).map_err(|e| io(&p, e))?;
        sums += &format!("{}  {n}\n", sha256_hex(&bytes));
    }
    write_synced(&tmp.join(SUMS), sums.as_bytes())?;
    if fin.exists() {
        // a checkpoint of the same episode from before a resume: ours, replaced
        remove_ours(&fin)?;
    }
    fs::rename(&tmp, &fin).map_err(|e| io(&fin, e))?;
    point_latest(root, &name)?;
    // the renames themselves reach the disk only with their folders
    for dir in [root.to_path_buf(), root.join(BUFFER_DIR)] {
        if let Ok(d) = fs::File::open(&dir) {
            d.sync_all().map_err(|e| io(&dir, e))?;
        }
    }
    Ok(fin)
}

/// Remove a checkpoint folder (or its temporary) that eamarl wrote: only the files a
/// checkpoint consists of, then the folder if that left it empty (a file of the user's keeps
/// it).
pub fn remove_ours(dir: &Path) -> Result<(), CheckpointError> {
    let entries = match fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io(dir, e)),
    };
    for e in entries.filter_map(|e| e.ok()) {
        let name = e.file_name().to_string_lossy().to_string();
        if is_checkpoint_file(&name) && e.file_type().is_ok_and(|t| t.is_file()) {
            fs::remove_file(e.path()).map_err(|err| io(&e.path(), err))?;
        }
    }
    // only succeeds when nothing of the user's is left inside
    let _ = fs::remove_dir(dir);
    Ok(())
}

/// A checkpoint whose manifest and files checked out.
#[derive(Clone, Debug)]
pub struct Verified {
    pub dir: PathBuf,
    pub state: TrainState,
    /// Files listed (and verified) in the manifest.
    pub files: BTreeSet<String>,
}

impl Verified {
    /// The path of a listed file, or an error naming it when the manifest does not list it.
    pub fn file(&self, name: &str) -> Result<PathBuf, CheckpointError> {
        let p = self.dir.join(name);
        if self.files.contains(name) {
            Ok(p)
        } else {
            Err(corrupt(&p, format!("missing from {SUMS}")))
        }
    }
}

/// Read and check the manifest of checkpoint `dir` and every file it lists, then parse its
/// state and check it belongs to `setup`. Every truncation, bit flip or missing file is
/// reported with the file's path.
pub fn verify(dir: &Path, setup: &Setup) -> Result<Verified, CheckpointError> {
    not_a_link(dir)?;
    if !dir.is_dir() {
        return Err(io(dir, "no such checkpoint"));
    }
    let sums_path = dir.join(SUMS);
    not_a_link(&sums_path)?;
    let sums = fs::read(&sums_path).map_err(|e| {
        corrupt(
            &sums_path,
            format!("cannot read the manifest ({e}); made by an older eamarl or interrupted"),
        )
    })?;
    let sums = String::from_utf8(sums).map_err(|_| corrupt(&sums_path, "not text"))?;
    let mut files = BTreeSet::new();
    for (k, line) in sums.lines().enumerate() {
        let bad = || {
            corrupt(
                &sums_path,
                format!("line {} is not `<sha256>  <file>`", k + 1),
            )
        };
        let (hash, name) = line.split_once("  ").ok_or_else(bad)?;
        let hex_ok = hash.len() == 64 && hash.bytes().all(|b| b.is_ascii_hexdigit());
        if !hex_ok || !is_checkpoint_file(name) || name == SUMS {
            return Err(bad());
        }
        let p = dir.join(name);
        not_a_link(&p)?;
        let bytes = fs::read(&p).map_err(|e| corrupt(&p, format!("listed in {SUMS}: {e}")))?;
        if sha256_hex(&bytes) != hash {
            return Err(corrupt(
                &p,
                format!(
                    "checksum mismatch ({} bytes; corrupt or truncated)",
                    bytes.len()
                ),
            ));
        }
        files.insert(name.to_string());
    }
    if !sums.ends_with('\n') {
        return Err(corrupt(&sums_path, "truncated"));
    }
    let state_path = dir.join(STATE);
    if !files.contains(STATE) {
        return Err(corrupt(&state_path, format!("missing from {SUMS}")));
    }
    let text = fs::read_to_string(&state_path).map_err(|e| io(&state_path, e))?;
    let state: TrainState = serde_json::from_str(&text).map_err(|e| {
        corrupt(
            &state_path,
            format!("{e} (state version {STATE_VERSION} expected)"),
        )
    })?;
    if state.version != STATE_VERSION {
        return Err(corrupt(
            &state_path,
            format!(
                "state version {} (this build reads {STATE_VERSION})",
                state.version
            ),
        ));
    }
    let differences = setup_differences(&state.setup, setup);
    if !differences.is_empty() {
        return Err(CheckpointError::Foreign {
            path: state_path.display().to_string(),
            differences,
        });
    }
    if state.per && !files.contains(PER) {
        return Err(corrupt(&dir.join(PER), format!("missing from {SUMS}")));
    }
    Ok(Verified {
        dir: dir.to_path_buf(),
        state,
        files,
    })
}

/// `key: A in the checkpoint, B here` for every key whose value differs; a key the
/// checkpoint lacks (an option added since) counts as its default.
pub fn setup_differences(checkpoint: &BTreeMap<String, String>, here: &Setup) -> String {
    let (here, defaults) = (&here.keys, &here.defaults);
    let keys: BTreeSet<&String> = checkpoint.keys().chain(here.keys()).collect();
    let old = |k: &String| checkpoint.get(k).or_else(|| defaults.get(k));
    keys.into_iter()
        .filter(|k| old(k) != here.get(*k))
        .map(|k| {
            let show = |v: Option<&String>| v.cloned().unwrap_or_else(|| "(unset)".into());
            let then = match (checkpoint.get(k), defaults.get(k)) {
                (None, Some(d)) => format!("(unset: {d})"),
                (v, _) => show(v),
            };
            format!("{k} = {then} in the checkpoint, {} here", show(here.get(k)))
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// Point `root/latest` at the checkpoint folder `name` (written to a temporary name and
/// renamed, so it always names a whole folder).
pub fn point_latest(root: &Path, name: &str) -> Result<(), CheckpointError> {
    let latest_tmp = root.join(".latest.tmp");
    fs::write(&latest_tmp, name).map_err(|e| io(&latest_tmp, e))?;
    fs::rename(&latest_tmp, root.join("latest")).map_err(|e| io(root, e))
}

/// Resolve `latest`, an episode number or a checkpoint folder's name (`ep0000500`) to a
/// checkpoint folder under `root`.
pub fn resolve(root: &Path, which: &str) -> Result<PathBuf, CheckpointError> {
    let name = if which == "latest" {
        let p = root.join("latest");
        not_a_link(&p)?;
        let name = fs::read_to_string(&p)
            .map_err(|e| io(&p, format!("no checkpoint found ({e})")))?
            .trim()
            .to_string();
        if episode_of(&name).is_none() {
            return Err(corrupt(
                &p,
                format!("names {name:?}, not a checkpoint folder of this run (epNNNNNNN)"),
            ));
        }
        name
    } else {
        // an episode number, or the folder's own name (`ep0000500`, as `checkpoints/` lists it)
        let ep = which
            .parse::<usize>()
            .ok()
            .or_else(|| episode_of(which))
            .ok_or_else(|| {
                io(
                    root,
                    format!(
                        "--checkpoint {which:?} is neither `latest`, an episode number nor a \
                         checkpoint folder's name (epNNNNNNN)"
                    ),
                )
            })?;
        name_of(ep)
    };
    let dir = root.join(&name);
    not_a_link(&dir)?;
    if !dir.is_dir() {
        return Err(io(&dir, "no such checkpoint"));
    }
    Ok(dir)
}

/// Checkpoint folders under `root`, newest (highest episode) first (real folders only: a
/// symbolic link is not one of the run's checkpoints).
pub fn list(root: &Path) -> Vec<(usize, PathBuf)> {
    let mut out: Vec<(usize, PathBuf)> = fs::read_dir(root)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().to_string();
            episode_of(&name).map(|ep| (ep, e.path()))
        })
        .filter(|(_, p)| fs::symlink_metadata(p).is_ok_and(|m| m.is_dir()))
        .collect();
    out.sort_by_key(|e| std::cmp::Reverse(e.0));
    out
}

/// Load the networks and optimisers of a verified checkpoint into `algo`.
pub fn load_nets(ckpt: &Verified, algo: &mut Learners) -> Result<(), CheckpointError> {
    for name in algo.file_names() {
        ckpt.file(&name)?;
    }
    algo.load(&ckpt.dir)
        .map_err(|(path, e)| CheckpointError::Corrupt {
            path,
            message: e.to_string().lines().next().unwrap_or("").to_string(),
        })
}

/// Read a buffer segment and check it against its reference.
pub fn read_segment(root: &Path, seg: &SegmentRef) -> Result<Vec<u8>, CheckpointError> {
    let p = root.join(BUFFER_DIR).join(&seg.file);
    if segment_range(&seg.file).is_none() {
        // a name that could lead anywhere (`../x`, `/abs`) is refused before any path use
        return Err(corrupt(
            &root.join(BUFFER_DIR),
            format!(
                "{:?} is not a segment file name (seg-START-END.bin)",
                seg.file
            ),
        ));
    }
    not_a_link(&root.join(BUFFER_DIR))?;
    not_a_link(&p)?;
    let bytes = fs::read(&p).map_err(|e| corrupt(&p, format!("replay-buffer segment: {e}")))?;
    if sha256_hex(&bytes) != seg.sha256 {
        return Err(corrupt(
            &p,
            format!(
                "checksum mismatch ({} bytes; corrupt or truncated)",
                bytes.len()
            ),
        ));
    }
    Ok(bytes)
}
