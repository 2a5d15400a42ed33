//! `metrics.csv`: the header, one row per `log_every` episodes, and the cut back to a
//! checkpoint's length on resume; [`LogWindow`]: the episodes since the last row.

use std::collections::VecDeque;
use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::Error;
use crate::checkpoint::WindowState;
use crate::train::mean_std;

fn io_err(path: &Path, e: impl std::fmt::Display) -> Error {
    Error::Io {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Appends rows to a run's `metrics.csv` and knows its length (for checkpoints).
pub struct MetricsWriter {
    path: PathBuf,
    file: File,
    bytes: u64,
}

impl MetricsWriter {
    /// The header line of a scenario with metric columns `names`.
    pub fn header(names: &[&str]) -> String {
        format!(
            "episode,step,wall_s,{},critic_loss,actor_loss\n",
            names.join(",")
        )
    }

    /// A new file holding only the header.
    pub fn create(path: &Path, names: &[&str]) -> Result<Self, Error> {
        let header = Self::header(names);
        fs::write(path, &header).map_err(|e| io_err(path, e))?;
        Self::open(path, header.len() as u64)
    }

    /// Continue a file from a checkpoint: rows written after it (a crash between a row and
    /// the next checkpoint) are cut off, so none appears twice.
    pub fn resume(path: &Path, names: &[&str], bytes: u64) -> Result<Self, Error> {
        let header = Self::header(names);
        let text = fs::read(path).map_err(|e| io_err(path, e))?;
        if (text.len() as u64) < bytes || !text.starts_with(header.as_bytes()) {
            return Err(Error::Usage(format!(
                "{}: does not match the checkpoint ({} bytes, the checkpoint saw {bytes}, header {}); it was edited or replaced",
                path.display(),
                text.len(),
                if text.starts_with(header.as_bytes()) {
                    "ok"
                } else {
                    "differs"
                }
            )));
        }
        let f = OpenOptions::new()
            .write(true)
            .open(path)
            .map_err(|e| io_err(path, e))?;
        f.set_len(bytes).map_err(|e| io_err(path, e))?;
        Self::open(path, bytes)
    }

    fn open(path: &Path, bytes: u64) -> Result<Self, Error> {
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| io_err(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            bytes,
        })
    }

    /// Flush the file to disk (before a checkpoint records its length, so that a power cut
    /// cannot leave it shorter than a checkpoint says it is).
    pub fn sync(&self) -> Result<(), Error> {
        self.file.sync_data().map_err(|e| io_err(&self.path, e))
    }

    /// Bytes written so far (header included).
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// One row: `episode, step, wall_s`, the metric means, the mean losses (empty before
    /// training starts). Flushed at once.
    pub fn row(
        &mut self,
        episode: usize,
        step: usize,
        wall_s: f64,
        means: &[f64],
        losses: Option<(f64, f64)>,
    ) -> Result<(), Error> {
        let cols: Vec<String> = means.iter().map(|m| format!("{m:.6}")).collect();
        let (cl, al) = losses.map_or((String::new(), String::new()), |(c, a)| {
            (format!("{c:.6}"), format!("{a:.6}"))
        });
        let line = format!(
            "{episode},{step},{wall_s:.3},{},{cl},{al}\n",
            cols.join(",")
        );
        self.file
            .write_all(line.as_bytes())
            .and_then(|_| self.file.flush())
            .map_err(|e| io_err(&self.path, e))?;
        self.bytes += line.len() as u64;
        Ok(())
    }
}

/// The episodes since the last `metrics.csv` row, and the last `final_window` episodes.
#[derive(Clone, Debug, Default)]
pub struct LogWindow {
    rows: Vec<Vec<f64>>,
    critic_loss_sum: f64,
    actor_loss_sum: f64,
    updates: usize,
    recent: VecDeque<Vec<f64>>,
    final_window: usize,
}

impl LogWindow {
    pub fn new(final_window: usize) -> Self {
        Self {
            final_window,
            ..Default::default()
        }
    }

    /// Add one episode's metrics and the losses of its updates.
    pub fn add(&mut self, metrics: Vec<f64>, losses: impl Iterator<Item = (f32, f32)>) {
        for (c, a) in losses {
            self.critic_loss_sum += c as f64;
            self.actor_loss_sum += a as f64;
            self.updates += 1;
        }
        self.recent.push_back(metrics.clone());
        while self.recent.len() > self.final_window {
            self.recent.pop_front();
        }
        self.rows.push(metrics);
    }

    /// The row's metric means and mean losses, and a fresh window.
    pub fn take_row(&mut self, names: &[&str]) -> (Vec<f64>, Option<(f64, f64)>) {
        let means = mean_std(names, &self.rows)
            .into_iter()
            .map(|m| m.mean)
            .collect();
        let k = self.updates as f64;
        let losses =
            (self.updates > 0).then(|| (self.critic_loss_sum / k, self.actor_loss_sum / k));
        self.rows.clear();
        (self.critic_loss_sum, self.actor_loss_sum, self.updates) = (0.0, 0.0, 0);
        (means, losses)
    }

    /// The last episodes' metrics (the summary's final window).
    pub fn recent(&mut self) -> &[Vec<f64>] {
        self.recent.make_contiguous()
    }

    /// The newest episode's metrics.
    pub fn last(&self) -> Option<&Vec<f64>> {
        self.recent.back()
    }

    pub fn state(&self) -> WindowState {
        WindowState {
            rows: self.rows.clone(),
            critic_loss_sum: self.critic_loss_sum,
            actor_loss_sum: self.actor_loss_sum,
            updates: self.updates,
            recent: self.recent.iter().cloned().collect(),
        }
    }

    pub fn restore(&mut self, s: &WindowState) {
        self.rows = s.rows.clone();
        self.critic_loss_sum = s.critic_loss_sum;
        self.actor_loss_sum = s.actor_loss_sum;
        self.updates = s.updates;
        self.recent = s.recent.iter().cloned().collect();
        while self.recent.len() > self.final_window {
            self.recent.pop_front();
        }
    }
}
