//! Learning for gsg, on libtorch through tch.

pub mod ddqn;
pub mod qnet;
pub use tch;
