//! Command line (clap derive).

use std::path::PathBuf;

use clap::{Parser, Subcommand};

use crate::config::DeviceKind;

#[derive(Parser, Debug)]
#[command(
    name = "eamarl",
    version,
    about = "Experience Augmentation for multi-agent RL on an MPE-exact particle world"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Train from a config; writes runs/<name>/{config.toml, metrics.csv, checkpoints/, summary.json}.
    Train {
        /// Experiment config (TOML). Not needed with --resume.
        #[arg(long, required_unless_present = "resume")]
        config: Option<PathBuf>,
        /// Override the config's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Override the number of training episodes.
        #[arg(long)]
        episodes: Option<usize>,
        /// Override the device.
        #[arg(long, value_enum)]
        device: Option<DeviceKind>,
        /// Override the run name.
        #[arg(long)]
        name: Option<String>,
        /// Override the number of compute threads.
        #[arg(long)]
        threads: Option<usize>,
        /// Folder that holds the runs.
        #[arg(long, default_value = "runs")]
        runs: PathBuf,
        /// Continue runs/<name> from its latest checkpoint (its config.toml is used).
        #[arg(long, conflicts_with_all = ["config", "name"])]
        resume: Option<PathBuf>,
        /// Replace an existing run of the same name.
        #[arg(long)]
        force: bool,
        /// No progress bar.
        #[arg(long)]
        quiet: bool,
    },
    /// Evaluate a run's checkpoint without training and print its metrics.
    Eval {
        /// The run folder (runs/<name>).
        #[arg(long, required_unless_present = "config")]
        run: Option<PathBuf>,
        /// A config to evaluate a baseline policy on, instead of a run.
        #[arg(long, conflicts_with = "run")]
        config: Option<PathBuf>,
        /// `trained` (the run's checkpoint), or a baseline: `random` actions or `still`.
        #[arg(long, value_enum, default_value = "trained")]
        policy: crate::eval::Policy,
        /// `latest` or an episode number.
        #[arg(long, default_value = "latest")]
        checkpoint: String,
        /// Evaluation episodes.
        #[arg(long, default_value_t = 100)]
        episodes: usize,
        /// Seed of the evaluation episodes and action noise.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Compute threads.
        #[arg(long, default_value_t = 1)]
        threads: usize,
        /// Act with the softmax mode instead of Gumbel-softmax samples.
        #[arg(long)]
        greedy: bool,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Replay golden MPE traces and compare every number.
    Conformance {
        /// Trace files (JSON, schema 1).
        #[arg(required = true)]
        files: Vec<PathBuf>,
    },
    /// Results table of finished runs (runs named <group>-s<seed> are grouped over seeds).
    Report {
        /// Run folders.
        #[arg(required = true)]
        runs: Vec<PathBuf>,
        /// Episodes at the end of each run that make its final value.
        #[arg(long, default_value_t = 2000)]
        window: usize,
        /// End the window at this episode instead of each run's last row.
        #[arg(long)]
        at: Option<usize>,
    },
    /// Measure simulator, acting, update and training speed.
    Bench {
        /// Config to measure.
        #[arg(long, default_value = "configs/spread/maddpg.toml")]
        config: PathBuf,
        /// Override the device.
        #[arg(long, value_enum)]
        device: Option<DeviceKind>,
        /// Override the number of compute threads.
        #[arg(long)]
        threads: Option<usize>,
        /// Repeats per measurement (the median is reported).
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// Measure only a checkpoint (write, verify + resume, size) at 10^5 and 10^6 new
        /// transitions.
        #[arg(long)]
        checkpoint: bool,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
}
