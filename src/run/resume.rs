//! How a run starts: fresh (a new `metrics.csv`), or from its newest valid checkpoint (older
//! ones tried when newer ones are corrupt; another setup's is an error), its config written
//! as `config.toml`.

use crate::Error;
use crate::config::{Resolved, RunConfig};
use crate::run::checkpoint::{self, CheckpointError};
use crate::run::metrics::{LogWindow, MetricsWriter};
use crate::run::rundir::RunDir;
use crate::run::trainer::Trainer;

/// Write the resolved config as the run's `config.toml` (temporary name, then renamed).
pub(crate) fn write_config(run: &RunDir, cfg: &RunConfig) -> Result<(), Error> {
    let path = run.file("config.toml");
    let tmp = run.file(crate::run::rundir::CONFIG_TMP);
    std::fs::write(&tmp, cfg.to_toml())
        .and_then(|_| std::fs::rename(&tmp, &path))
        .map_err(|e| Error::io(&path, e))
}

/// The run restored from its newest valid checkpoint (older ones are tried when newer ones
/// are corrupt, saying so on stderr), or a fresh one when it has none. A checkpoint of another
/// setup is an error, not something to skip.
pub(crate) fn resume_latest(
    run: &RunDir,
    cfg: &Resolved,
    names: &[&str],
    final_window: usize,
) -> Result<Started, Error> {
    let root = run.checkpoints();
    let csv = run.file("metrics.csv");
    let mut skipped = 0;
    for (path, v) in run.checkpoints_verified(&cfg.cfg.setup()) {
        let restored = match v {
            Ok(v) => {
                let mut t = Trainer::new(cfg)?;
                t.restore(&v, &root).map(|()| (t, v))
            }
            Err(e) => Err(e),
        };
        match restored {
            Ok((mut t, v)) => {
                let losses = t.algo.loss_names();
                let mut window = LogWindow::new(final_window, &losses);
                window.restore(&v.state.window, names.len()).map_err(|m| {
                    CheckpointError::Corrupt {
                        path: path.join(checkpoint::STATE).display().to_string(),
                        message: m,
                    }
                })?;
                t.restart_episode().map_err(|e| Error::Env(e.0))?;
                eprintln!(
                    "resuming from {} (episode {}){}",
                    path.display(),
                    v.state.episode,
                    if skipped > 0 {
                        ", the newest valid checkpoint"
                    } else {
                        ""
                    }
                );
                let metrics = MetricsWriter::resume(&csv, names, &losses, v.state.metrics_bytes)?;
                // a process killed between a checkpoint's rename and `latest`'s left `latest`
                // naming the one before; eval and Policy.load read it, so it names this one
                let name = path.file_name().and_then(|n| n.to_str());
                checkpoint::point_latest(&root, name.expect("checkpoint folders are epNNNNNNN"))?;
                return Ok((t, metrics, window, v.state.wall_s));
            }
            Err(e @ CheckpointError::Foreign { .. }) => return Err(e.into()),
            Err(e) => {
                eprintln!("warning: skipping checkpoint {}: {e}", path.display());
                skipped += 1;
            }
        }
    }
    // starting over is only safe when nothing would be lost: a run killed before its first
    // checkpoint. A run with a summary, or whose checkpoints are all corrupt, is left alone.
    if skipped > 0 || run.file("summary.json").exists() {
        return Err(Error::Usage(format!(
            "{}: no valid checkpoint to resume from{}; nothing was changed (train it again with --config … --force)",
            run.path.display(),
            if skipped > 0 {
                format!(" ({skipped} corrupt, see above)")
            } else {
                String::new()
            }
        )));
    }
    eprintln!(
        "{}: no checkpoint yet (stopped before the first); starting from episode 0",
        run.path.display()
    );
    start_fresh(run, cfg, names, final_window)
}

/// A run at its start: the trainer, `metrics.csv`, the log window, wall seconds before now.
pub(crate) type Started = (Trainer, MetricsWriter, LogWindow, f64);

/// A fresh trainer with a new `metrics.csv` (header only) and an empty log window.
pub(crate) fn start_fresh(
    run: &RunDir,
    cfg: &Resolved,
    names: &[&str],
    final_window: usize,
) -> Result<Started, Error> {
    let t = Trainer::new(cfg)?;
    let losses = t.algo.loss_names();
    let metrics = MetricsWriter::create(&run.file("metrics.csv"), names, &losses)?;
    Ok((t, metrics, LogWindow::new(final_window, &losses), 0.0))
}
