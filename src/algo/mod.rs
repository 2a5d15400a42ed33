//! Learning algorithms.
pub mod maddpg;
