//! Learning for gsg, on libtorch through tch.

pub mod alloc;
pub mod copo;
pub mod ddqn;
pub mod embed;
pub mod policy;
pub mod qnet;
pub use tch;
