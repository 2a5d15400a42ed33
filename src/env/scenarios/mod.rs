//! One file per scenario.
pub mod simple_adversary;
pub mod simple_spread;
pub mod simple_tag;
pub mod simple_world_comm;
pub mod uav_mbs;
