//! Learning algorithms: the MADDPG/DDPG update (agent by agent, or stacked over agents under
//! the simultaneous order), its schedule, prioritized replay.
pub mod maddpg;
pub mod per;
pub mod schedule;
pub mod stacked;
