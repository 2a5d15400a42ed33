//! Learning algorithms: the MADDPG/DDPG update, its schedule, prioritized replay.
pub mod maddpg;
pub mod per;
pub mod schedule;
