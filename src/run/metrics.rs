//! `metrics.csv`: the header, one row per `log_every` episodes, and the cut back to a
//! checkpoint's length on resume; [`LogWindow`]: the episodes since the last row, with the
//! learners' losses as named columns; [`Summary`]: what a finished run reports.

use std::collections::VecDeque;
use std::fs::{self, File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::Error;

/// Appends rows to a run's `metrics.csv` and knows its length (for checkpoints).
pub struct MetricsWriter {
    path: PathBuf,
    file: File,
    bytes: u64,
    header: String,
}

impl MetricsWriter {
    /// The header line of a scenario with metric columns `names` and loss columns `losses`.
    pub fn header(names: &[&str], losses: &[&str]) -> String {
        format!(
            "episode,step,wall_s,{},{}\n",
            names.join(","),
            losses.join(",")
        )
    }

    /// A new file holding only the header.
    pub fn create(path: &Path, names: &[&str], losses: &[&str]) -> Result<Self, Error> {
        let header = Self::header(names, losses);
        fs::write(path, &header).map_err(|e| Error::io(path, e))?;
        let bytes = header.len() as u64;
        Self::open(path, header, bytes)
    }

    /// Continue a file from a checkpoint: rows written after it (a crash between a row and
    /// the next checkpoint) are cut off, so none appears twice.
    pub fn resume(path: &Path, names: &[&str], losses: &[&str], bytes: u64) -> Result<Self, Error> {
        let header = Self::header(names, losses);
        let text = fs::read(path).map_err(|e| Error::io(path, e))?;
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
            .map_err(|e| Error::io(path, e))?;
        f.set_len(bytes).map_err(|e| Error::io(path, e))?;
        Self::open(path, header, bytes)
    }

    fn open(path: &Path, header: String, bytes: u64) -> Result<Self, Error> {
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| Error::io(path, e))?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
            bytes,
            header,
        })
    }

    /// The file's header line.
    pub fn header_line(&self) -> &str {
        &self.header
    }

    /// Flush the file to disk (before a checkpoint records its length, so that a power cut
    /// cannot leave it shorter than a checkpoint says it is).
    pub fn sync(&self) -> Result<(), Error> {
        self.file.sync_data().map_err(|e| Error::io(&self.path, e))
    }

    /// Bytes written so far (header included).
    pub fn bytes(&self) -> u64 {
        self.bytes
    }

    /// One row: `episode, step, wall_s`, the metric means, the mean of each loss column (empty
    /// where no update of the window reported it, as before training starts). Flushed at once;
    /// returns the line written.
    pub fn row(
        &mut self,
        episode: usize,
        step: usize,
        wall_s: f64,
        means: &[f64],
        losses: &[Option<f64>],
    ) -> Result<String, Error> {
        let cols: Vec<String> = means.iter().map(|m| format!("{m:.6}")).collect();
        let losses: Vec<String> = losses
            .iter()
            .map(|l| l.map_or(String::new(), |v| format!("{v:.6}")))
            .collect();
        let line = format!(
            "{episode},{step},{wall_s:.3},{},{}\n",
            cols.join(","),
            losses.join(",")
        );
        self.file
            .write_all(line.as_bytes())
            .and_then(|_| self.file.flush())
            .map_err(|e| Error::io(&self.path, e))?;
        self.bytes += line.len() as u64;
        Ok(line)
    }
}

/// One loss column of the window in progress: the sum of its values and how many updates
/// reported it (a delayed actor step reports no actor loss).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LossSum {
    pub name: String,
    pub sum: f64,
    pub count: usize,
}

/// The metrics window in progress (episodes since the last `metrics.csv` row) and the recent
/// episodes that make the summary's final window, as a checkpoint saves them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WindowState {
    pub rows: Vec<Vec<f64>>,
    #[serde(default)]
    pub losses: Vec<LossSum>,
    /// Checkpoints of eamarl before named losses: the two MADDPG sums over `updates`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub critic_loss_sum: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actor_loss_sum: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub updates: Option<usize>,
    pub recent: Vec<Vec<f64>>,
}

/// The episodes since the last `metrics.csv` row, and the last `final_window` episodes.
#[derive(Clone, Debug, Default)]
pub struct LogWindow {
    rows: Vec<Vec<f64>>,
    /// One per loss column, in column order.
    losses: Vec<LossSum>,
    recent: VecDeque<Vec<f64>>,
    final_window: usize,
}

impl LogWindow {
    /// A window over the last `final_window` episodes with the loss columns `losses`.
    pub fn new(final_window: usize, losses: &[&str]) -> Self {
        Self {
            final_window,
            losses: losses
                .iter()
                .map(|n| LossSum {
                    name: n.to_string(),
                    ..Default::default()
                })
                .collect(),
            ..Default::default()
        }
    }

    /// Add one episode's metrics and the named losses of its updates.
    pub fn add<'a>(
        &mut self,
        metrics: Vec<f64>,
        losses: impl Iterator<Item = &'a (&'static str, f32)>,
    ) {
        for (name, v) in losses {
            let col = self
                .losses
                .iter_mut()
                .find(|l| l.name == *name)
                .expect("a learner reports only its own loss columns");
            col.sum += *v as f64;
            col.count += 1;
        }
        self.recent.push_back(metrics.clone());
        while self.recent.len() > self.final_window {
            self.recent.pop_front();
        }
        self.rows.push(metrics);
    }

    /// The row's metric means and mean losses (`None`: no update reported it), and a fresh
    /// window.
    pub fn take_row(&mut self, names: &[&str]) -> (Vec<f64>, Vec<Option<f64>>) {
        let means = mean_std(names, &self.rows)
            .into_iter()
            .map(|m| m.mean)
            .collect();
        let losses = self
            .losses
            .iter_mut()
            .map(|l| {
                let mean = (l.count > 0).then(|| l.sum / l.count as f64);
                (l.sum, l.count) = (0.0, 0);
                mean
            })
            .collect();
        self.rows.clear();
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
            losses: self.losses.clone(),
            recent: self.recent.iter().cloned().collect(),
            ..Default::default()
        }
    }

    /// Continue the window a checkpoint saved (one of an older eamarl: its two MADDPG sums).
    /// Continue from a checkpoint's window, whose rows must each hold `width` metrics (they
    /// are read from `state.json`, which is data, and are checked before use).
    pub fn restore(&mut self, s: &WindowState, width: usize) -> Result<(), String> {
        if let Some(r) = s.rows.iter().chain(&s.recent).find(|r| r.len() != width) {
            return Err(format!(
                "window: a row of {} metrics, this run has {width}",
                r.len()
            ));
        }
        self.rows = s.rows.clone();
        for l in &mut self.losses {
            let saved = s.losses.iter().find(|x| x.name == l.name);
            let legacy = match l.name.as_str() {
                "critic_loss" => s.critic_loss_sum,
                "actor_loss" => s.actor_loss_sum,
                _ => None,
            };
            (l.sum, l.count) = match (saved, legacy) {
                (Some(x), _) => (x.sum, x.count),
                (None, Some(sum)) => (sum, s.updates.unwrap_or(0)),
                (None, None) => (0.0, 0),
            };
        }
        self.recent = s.recent.iter().cloned().collect();
        while self.recent.len() > self.final_window {
            self.recent.pop_front();
        }
        Ok(())
    }
}

/// What a finished run reports in `summary.json`.
///
/// # Example
///
/// The summary of a committed reference run (Table 1's MADDPG at 10,000 episodes, seed 1):
///
/// ```
/// use eamarl::run::metrics::Summary;
///
/// let file = concat!(env!("CARGO_MANIFEST_DIR"), "/runs/reference/spread/spread-maddpg-s1/summary.json");
/// let s: Summary = serde_json::from_str(&std::fs::read_to_string(file)?)?;
/// assert_eq!((s.status.as_str(), s.seed, s.episodes), ("finished", 1, 10_000));
/// let reward = s.final_metrics.iter().find(|m| m.name == "reward").unwrap();
/// assert!(reward.mean < 0.0 && reward.std > 0.0);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub name: String,
    /// `finished`, `interrupted` (Ctrl-C / SIGTERM) or `diverged` (non-finite values).
    #[serde(default = "finished")]
    pub status: String,
    /// What stopped a diverged run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    pub seed: u64,
    pub device: String,
    pub episodes: usize,
    pub steps: usize,
    pub update_rounds: usize,
    pub wall_s: f64,
    /// Wall seconds per 1000 episodes over the whole run.
    pub s_per_1000_episodes: f64,
    /// Wall seconds per 1000 episodes once training had started (after warm-up).
    pub s_per_1000_episodes_training: Option<f64>,
    /// Episodes averaged in `final`.
    pub final_window: usize,
    /// Which episodes `final_metrics` are, in words: the last `train.log_every` episodes of
    /// the run (`eamarl report`'s default window is another one: the last 25% of episodes).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub final_window_is: String,
    /// Scenario metrics over the last `final_window` episodes (mean and sample std over
    /// episodes).
    pub final_metrics: Vec<MetricValue>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricValue {
    pub name: String,
    pub mean: f64,
    pub std: f64,
}

/// Mean and sample (n − 1) standard deviation of each column of `rows` (0 and 0 without
/// rows): the same statistics `eamarl report` takes over seeds.
pub fn mean_std(names: &[&str], rows: &[Vec<f64>]) -> Vec<MetricValue> {
    names
        .iter()
        .enumerate()
        .map(|(k, name)| {
            let column: Vec<f64> = rows.iter().map(|r| r[k]).collect();
            let (mean, std) = if column.is_empty() {
                (0.0, 0.0)
            } else {
                mean_sample_std(&column)
            };
            MetricValue {
                name: name.to_string(),
                mean,
                std,
            }
        })
        .collect()
}

/// Mean and sample (n − 1) standard deviation.
pub fn mean_sample_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let s = if v.len() > 1 {
        (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
    } else {
        0.0
    };
    (m, s)
}

fn finished() -> String {
    "finished".into()
}

/// Quantile `q` of the finite values of `v`: linear between order statistics at position
/// `q·(n − 1)` (numpy's default, R's type 7); NaN when there are none.
pub fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return f64::NAN;
    }
    s.sort_by(f64::total_cmp);
    let pos = q * (s.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    s[lo] + (s[hi] - s[lo]) * (pos - lo as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_follow_numpys_default_rule() {
        // numpy.percentile(range(10000), [2.5, 97.5]) = [249.975, 9749.025]
        let v: Vec<f64> = (0..10_000).map(f64::from).collect();
        assert!((quantile(&v, 0.025) - 249.975).abs() < 1e-9);
        assert!((quantile(&v, 0.975) - 9749.025).abs() < 1e-9);
        // numpy.percentile([4, 1, 3, 2], 25) = 1.75; non-finite values are left out
        assert_eq!(quantile(&[4.0, 1.0, f64::NAN, 3.0, 2.0], 0.25), 1.75);
        assert_eq!(quantile(&[5.0], 0.9), 5.0);
    }

    #[test]
    fn mean_std_is_the_sample_std() {
        let rows = vec![vec![1.0], vec![2.0], vec![4.0]];
        let m = &mean_std(&["x"], &rows)[0];
        assert!((m.mean - 7.0 / 3.0).abs() < 1e-12);
        // Σ(x − m)² = 14/3, over n − 1 = 2
        assert!((m.std - (7.0f64 / 3.0).sqrt()).abs() < 1e-12, "{}", m.std);
        assert_eq!(mean_std(&["x"], &[])[0].std, 0.0);
    }
}
