//! A run: the training loop, its folder, checkpoints and metrics.
pub mod checkpoint;
pub mod evaluation;
pub mod metrics;
pub mod own;
pub mod resume;
pub mod rundir;
pub mod tensorboard;
pub mod train;
pub mod trainer;
