//! Learning for gsg, on libtorch through tch.

pub mod alloc;
pub mod alloc_eval;
pub mod alloc_policy;
pub mod alloc_train;
pub mod copo;
pub mod cuda;
pub mod ddqn;
pub mod embed;
pub mod exploit;
pub mod lp;
pub mod optgradfp;
pub mod pg;
pub mod policy;
pub mod qnet;
pub mod replay;
pub mod shipped;
pub use tch;
