//! The one integration-test binary: golden conformance, determinism, buffer, augmentation,
//! learner, checkpoints, CLI and bad-input errors.

#[path = "it/common.rs"]
mod common;

#[path = "it/golden.rs"]
mod golden;

#[path = "it/env_props.rs"]
mod env_props;

#[path = "it/buffer_augment.rs"]
mod buffer_augment;

#[path = "it/learner.rs"]
mod learner;

#[path = "it/matd3.rs"]
mod matd3;

#[path = "it/masac.rs"]
mod masac;

#[path = "it/qmix.rs"]
mod qmix;

#[path = "it/shared_params.rs"]
mod shared_params;

#[path = "it/pic.rs"]
mod pic;

#[path = "it/reference_settings.rs"]
mod reference_settings;

#[path = "it/cli.rs"]
mod cli;

#[path = "it/runs.rs"]
mod runs;

#[path = "it/sharing.rs"]
mod sharing;

#[path = "it/evaluation.rs"]
mod evaluation;

#[path = "it/tensorboard.rs"]
mod tensorboard;

#[path = "it/docs.rs"]
mod docs;

#[path = "it/fuzz.rs"]
mod fuzz;

#[path = "it/uav.rs"]
mod uav;

#[path = "it/configs.rs"]
mod configs;

#[path = "it/sweep.rs"]
mod sweep;

#[path = "it/layout.rs"]
mod layout;

#[path = "it/device.rs"]
mod device;

#[path = "it/own.rs"]
mod own;
