//! The data the learners train on: the replay buffer, the shuffle trick's index maps, PER.
pub mod augment;
pub mod buffer;
pub mod per;
