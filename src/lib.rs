//! eamarl: Experience Augmentation for off-policy multi-agent RL, on an MPE-exact particle
//! world, with MADDPG, DDPG, MATD3, MASAC, QMIX and VDN learners built on burn.
//!
//! Arrows point one way: `commands` (one file per CLI command) → `tools` (conformance, bench,
//! report, plot, render, sweep, eval) → `run` (the training loop, run folders, checkpoints,
//! metrics) → `algo` (the learner seam, its learners, the schedule) → `data` (replay buffer,
//! augmentation, PER) → `env` (the particle world and the scenario registry); `config` resolves
//! a run's settings once, from the settings types of `algo`, `data` and `env`.

pub mod algo;
pub mod cli;
pub mod commands;
pub mod config;
pub mod data;
pub mod defaults;
pub mod device;
pub mod env;
pub mod nets;
pub mod rng;
pub mod run;
pub mod tools;

/// Every error the library reports: each names the file or run it concerns.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Config(#[from] config::ConfigError),
    #[error(transparent)]
    Checkpoint(#[from] run::checkpoint::CheckpointError),
    #[error(transparent)]
    Trace(#[from] tools::conformance::TraceError),
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    #[error("{0}")]
    Usage(String),
    /// Training met a non-finite loss, gradient norm or parameter.
    #[error("{0}")]
    Diverged(String),
    /// An environment failed while training or evaluating (a Python env raised, or broke the
    /// contract eamarl trains on).
    #[error("{0}")]
    Env(String),
    /// Some runs of a sweep failed (each is reported with its error line).
    #[error("{0}")]
    Failed(String),
    /// Training was stopped by SIGINT/SIGTERM after writing a checkpoint.
    #[error("{0}")]
    Interrupted(String),
    /// A command handed to the Python package (a run on a Python env) exited with this code,
    /// having said why itself.
    #[error("python -m eamarl exited with code {0}")]
    Exited(i32),
}

impl Error {
    /// An I/O failure on `path`.
    pub fn io(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        Error::Io {
            path: path.display().to_string(),
            message: e.to_string(),
        }
    }

    /// Process exit code: 2 for bad input (config, checkpoint, trace, usage), 1 for I/O or
    /// failed sweep runs,
    /// 3 for a diverged run, 130 for an interrupted one.
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::Io { .. } | Error::Failed(_) | Error::Env(_) => 1,
            Error::Diverged(_) => 3,
            Error::Interrupted(_) => 130,
            Error::Exited(code) => *code,
            _ => 2,
        }
    }
}

/// Give ndarray's matrix products (the matrixmultiply crate, which keeps a thread pool of its
/// own, sized to the physical cores) `threads` threads, unless `MATMUL_NUM_THREADS` is set
/// already. Its pool otherwise runs beside ours: with `threads = 1` an ndarray run used more
/// than one core, and with the other core busy a 300-episode run took 31 s instead of 7 s
/// (same metrics: the pool splits output blocks, not sums). No effect on flex.
///
/// Call it while the process has a single thread (before [`on_worker`]): it sets an
/// environment variable.
pub fn limit_matmul_threads(threads: usize) {
    if std::env::var_os("MATMUL_NUM_THREADS").is_none() {
        // SAFETY: called from the binary's main thread before any other thread is started,
        // so nothing reads the environment concurrently.
        unsafe {
            std::env::set_var("MATMUL_NUM_THREADS", threads.max(1).to_string());
        }
    }
}

/// Run `f` on a worker of a rayon pool of `threads` threads. burn's CPU backends hand their ops
/// to the current rayon pool; an op issued from a worker runs there directly instead of waiting
/// for a hand-off, and at these matrix sizes one thread is faster than two on 2 cores
/// (`eamarl bench --threads`).
pub fn on_worker<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> Result<R, Error> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| Error::Usage(format!("cannot start {threads} compute threads: {e}")))?;
    Ok(pool.install(f))
}
