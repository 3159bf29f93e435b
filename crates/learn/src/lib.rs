//! Learning for gsg, on libtorch through tch.

pub mod ddqn;
pub mod policy;
pub mod qnet;
pub use tch;
