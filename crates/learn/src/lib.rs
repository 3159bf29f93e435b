//! Learning for gsg, on libtorch through tch.

pub mod qnet;
pub use tch;
