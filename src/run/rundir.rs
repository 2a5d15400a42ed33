//! A run folder's life: create, replace (`--force`), lock, resume, find the newest valid
//! checkpoint, prune old ones. Every rule about what eamarl may delete lives here.
//!
//! ```text
//! runs/<name>/run.json        marker: this folder was made by eamarl
//! runs/<name>/.lock           held (flock) by the process training the run
//! runs/<name>/config.toml, metrics.csv, summary.json, checkpoints/
//! ```
//!
//! eamarl only ever removes files it names itself (see `is_ours` below), and a folder only when
//! that leaves it empty: a user's notes inside a run folder survive `--force`.

use std::collections::BTreeSet;
use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::Error;
use crate::run::checkpoint::{self, CheckpointError, Verified};

/// The marker file of a run folder.
pub const MARKER: &str = "run.json";
/// The lock file of a run folder.
pub const LOCK: &str = ".lock";
/// The temporary name `config.toml` is written under.
pub const CONFIG_TMP: &str = ".config.toml.tmp";
/// Files (and folders) directly in a run folder that eamarl writes.
const RUN_FILES: [&str; 9] = [
    "config.toml",
    "metrics.csv",
    crate::run::evaluation::EVAL_CSV,
    crate::run::tensorboard::EVENTS,
    crate::run::tensorboard::EVENTS_TMP,
    "summary.json",
    MARKER,
    CONFIG_TMP,
    "checkpoints",
];

#[derive(Debug, Serialize, Deserialize)]
struct Marker {
    eamarl_run: u32,
    created_by: String,
}

/// Whether `dir` is recognisably a run eamarl made: its `config.toml` exists and its marker
/// (or, for runs made before markers, a `summary.json` or `checkpoints/latest`) is there.
pub fn is_run(dir: &Path) -> bool {
    let marker = fs::read_to_string(dir.join(MARKER))
        .ok()
        .and_then(|t| serde_json::from_str::<Marker>(&t).ok())
        .is_some_and(|m| m.eamarl_run == 1);
    let legacy = fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .is_some_and(|v| v.get("episodes").is_some())
        || dir.join("checkpoints/latest").is_file();
    dir.join("config.toml").is_file() && (marker || legacy)
}

/// Whether a file or folder named `name` inside `parent` is one eamarl writes.
fn is_ours(parent_kind: Kind, name: &str) -> Option<Kind> {
    match parent_kind {
        Kind::Run if name == "checkpoints" => Some(Kind::Checkpoints),
        Kind::Run if RUN_FILES.contains(&name) => Some(Kind::File),
        Kind::Checkpoints if name == checkpoint::BUFFER_DIR => Some(Kind::Buffer),
        Kind::Checkpoints
            if checkpoint::episode_of(name.strip_prefix(".tmp-").unwrap_or(name)).is_some() =>
        {
            Some(Kind::Checkpoint)
        }
        Kind::Checkpoints if name == "latest" || name == ".latest.tmp" => Some(Kind::File),
        Kind::Buffer if checkpoint::is_segment_file(name) => Some(Kind::File),
        _ => None,
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Run,
    Checkpoints,
    Checkpoint,
    Buffer,
    File,
}

fn remove_tree(dir: &Path, kind: Kind) -> Result<(), CheckpointError> {
    let entries = match fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => {
            return Err(CheckpointError::Io {
                path: dir.display().to_string(),
                message: e.to_string(),
            });
        }
    };
    for e in entries.filter_map(|e| e.ok()) {
        let name = e.file_name().to_string_lossy().to_string();
        let path = e.path();
        let is_dir = e.file_type().is_ok_and(|t| t.is_dir());
        let res = match is_ours(kind, &name) {
            Some(Kind::File) if !is_dir => fs::remove_file(&path),
            Some(Kind::Checkpoint) if is_dir => {
                checkpoint::remove_ours(&path)?;
                Ok(())
            }
            Some(k) if is_dir && k != Kind::File => {
                remove_tree(&path, k)?;
                Ok(())
            }
            _ => Ok(()), // not ours: left alone
        };
        res.map_err(|e| CheckpointError::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
    }
    // only succeeds when nothing of the user's is left inside
    let _ = fs::remove_dir(dir);
    Ok(())
}

/// Refuse a run folder in which one of eamarl's own names (config.toml, metrics.csv,
/// summary.json, run.json, the lock, `checkpoints/`, `checkpoints/latest`, `checkpoints/buffer/`)
/// is a symbolic link: eamarl writes none, so one there was put by someone else, and reading,
/// writing or pruning through it would reach outside the folder. (Checkpoint folders, their
/// files and buffer segments are checked where they are read.)
pub fn check_own_files(dir: &Path) -> Result<(), Error> {
    let ckpts = dir.join("checkpoints");
    let names = RUN_FILES
        .iter()
        .chain(&[LOCK])
        .map(|n| dir.join(n))
        .chain([ckpts.join("latest"), ckpts.join(checkpoint::BUFFER_DIR)]);
    for p in names {
        checkpoint::not_a_link(&p)?;
    }
    Ok(())
}

/// An open run folder, locked by this process for as long as the value lives.
#[derive(Debug)]
pub struct RunDir {
    pub path: PathBuf,
    _lock: File,
}

/// Whether a process is training the run in `dir` now (it holds the run's lock). Only
/// opens an existing lock file; creates nothing.
pub fn is_busy(dir: &Path) -> bool {
    let Ok(f) = File::open(dir.join(LOCK)) else {
        return false;
    };
    matches!(f.try_lock_shared(), Err(fs::TryLockError::WouldBlock))
}

impl RunDir {
    /// Take the run's lock: a second process training the same run is refused. The lock is an
    /// OS file lock, so a crashed or killed process never leaves it held.
    fn lock(dir: &Path) -> Result<File, Error> {
        use std::os::unix::fs::OpenOptionsExt;
        let p = dir.join(LOCK);
        let mut f = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            // a lock planted as a link to someone's file is refused, never truncated
            .custom_flags(libc::O_NOFOLLOW)
            .open(&p)
            .map_err(|e| Error::io(&p, e))?;
        match f.try_lock() {
            Ok(()) => {}
            Err(fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = f.read_to_string(&mut holder);
                return Err(Error::Usage(format!(
                    "{}: the run is being trained by another process (pid {}); wait for it or stop it",
                    dir.display(),
                    holder.trim()
                )));
            }
            Err(fs::TryLockError::Error(e)) => return Err(Error::io(&p, e)),
        }
        f.set_len(0)
            .and_then(|_| f.rewind())
            .and_then(|_| write!(f, "{}", std::process::id()))
            .and_then(|_| f.flush())
            .map_err(|e| Error::io(&p, e))?;
        Ok(f)
    }

    /// A new run `root/name`. An existing run of that name is replaced only with `force`
    /// (eamarl's files removed, anything else kept); an existing folder or file that is not a
    /// run is never touched.
    pub fn create(root: &Path, name: &str, force: bool) -> Result<Self, Error> {
        crate::config::check_name(name).map_err(Error::Usage)?;
        let dir = root.join(name);
        let lock = if dir.exists() || dir.is_symlink() {
            if !dir.is_dir() || dir.is_symlink() || !is_run(&dir) {
                // empty, or only what a run killed while being created leaves (marker, lock)
                let empty = dir.is_dir()
                    && !dir.is_symlink()
                    && fs::read_dir(&dir).is_ok_and(|d| {
                        d.filter_map(|e| e.ok()).all(|e| {
                            [MARKER, LOCK, CONFIG_TMP]
                                .contains(&e.file_name().to_string_lossy().as_ref())
                        })
                    });
                if !empty {
                    return Err(Error::Usage(format!(
                        "{}: exists and is not an eamarl run; refusing to touch it (choose another --name or --runs)",
                        dir.display()
                    )));
                }
                Self::lock(&dir)?
            } else if !force {
                return Err(Error::Usage(format!(
                    "{}: a run of this name exists; use --resume {} to continue it, --force to replace it, or --name",
                    dir.display(),
                    dir.display()
                )));
            } else {
                check_own_files(&dir)?;
                let lock = Self::lock(&dir)?;
                // eamarl's files only (the held lock stays, and so does the folder)
                remove_tree(&dir, Kind::Run)?;
                lock
            }
        } else {
            fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
            Self::lock(&dir)?
        };
        let marker = Marker {
            eamarl_run: 1,
            created_by: format!("eamarl {}", env!("CARGO_PKG_VERSION")),
        };
        let p = dir.join(MARKER);
        fs::write(
            &p,
            serde_json::to_string_pretty(&marker).expect("marker serialises"),
        )
        .map_err(|e| Error::io(&p, e))?;
        Ok(Self {
            path: dir,
            _lock: lock,
        })
    }

    /// An existing run, to resume.
    pub fn open(dir: &Path) -> Result<Self, Error> {
        if !is_run(dir) {
            return Err(Error::Usage(format!(
                "{}: not an eamarl run (no config.toml and run.json)",
                dir.display()
            )));
        }
        check_own_files(dir)?;
        Ok(Self {
            path: dir.to_path_buf(),
            _lock: Self::lock(dir)?,
        })
    }

    pub fn checkpoints(&self) -> PathBuf {
        self.path.join("checkpoints")
    }

    pub fn file(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// Every checkpoint, newest first, each verified (manifest and files) against `setup`.
    pub fn checkpoints_verified(
        &self,
        setup: &crate::config::Setup,
    ) -> Vec<(PathBuf, Result<Verified, CheckpointError>)> {
        checkpoint::list(&self.checkpoints())
            .into_iter()
            .map(|(_, p)| {
                let v = checkpoint::verify(&p, setup);
                (p, v)
            })
            .collect()
    }

    /// Keep the newest `keep` valid checkpoints (all when `None`); remove older valid ones.
    /// Corrupt ones are left for inspection; the newest valid one is never removed. Then remove
    /// buffer segments that no remaining valid checkpoint lists. Returns what was removed.
    pub fn prune(
        &self,
        keep: Option<usize>,
        setup: &crate::config::Setup,
    ) -> Result<Vec<PathBuf>, Error> {
        let all = self.checkpoints_verified(setup);
        let mut removed = Vec::new();
        let mut kept_segments = BTreeSet::new();
        let mut valid = 0usize;
        for (path, v) in &all {
            let Ok(v) = v else { continue };
            valid += 1;
            if keep.is_some_and(|k| valid > k.max(1)) {
                checkpoint::remove_ours(path)?;
                removed.push(path.clone());
            } else {
                kept_segments.extend(
                    v.state
                        .buffer
                        .iter()
                        .flat_map(|b| &b.segments)
                        .map(|s| s.file.clone()),
                );
            }
        }
        // a segment no valid checkpoint lists can never be read again
        let bdir = self.checkpoints().join(checkpoint::BUFFER_DIR);
        for e in fs::read_dir(&bdir)
            .into_iter()
            .flatten()
            .filter_map(|e| e.ok())
        {
            let name = e.file_name().to_string_lossy().to_string();
            if checkpoint::is_segment_file(&name)
                && !name.starts_with(".tmp-")
                && !kept_segments.contains(&name)
            {
                fs::remove_file(e.path()).map_err(|err| Error::io(&e.path(), err))?;
                removed.push(e.path());
            }
        }
        Ok(removed)
    }
}
