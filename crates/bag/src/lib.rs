//! gsg-bag: patrols as rosbag2 bags with MCAP storage, the format ROS 2 Jazzy's `ros2 bag record
//! -s mcap` writes, so `ros2 bag info/play`, Foxglove and the Python readers (`mcap` +
//! `mcap-ros2-support`, `rosbags`) open them.
//!
//! A bag is a folder: `metadata.yaml` (rosbag2 version 9, storage `mcap`, every topic with its
//! type, `cdr`, offered QoS profiles and RIHS01 `type_description_hash`) and one `.mcap` file
//! (profile `ros2`; one `ros2msg` schema per type, dependencies appended after lines of 80 `=`;
//! `cdr` channels with `offered_qos_profiles` and `topic_type_hash` metadata; CDR payloads with
//! their 4-byte header; zstd chunks; a summary with statistics; a `rosbag2` metadata record).
//!
//! - [`BagWriter`] writes one (the recorder node drives it).
//! - [`read_bag`] reads every message back (strictly: a damaged file is an error that says to run
//!   `gsg bag repair`), [`info`] summarises, [`decode_json`] decodes a payload of any type gsg
//!   records.
//! - [`repair`] rebuilds a bag whose recorder was killed: every finished chunk is kept, the
//!   summary and `metadata.yaml` are written anew, the damaged file is kept beside it.

mod decode;
mod metadata;
mod reader;
mod writer;

pub use decode::{decode_json, known_type};
pub use metadata::{QosSpec, metadata_yaml};
pub use reader::{
    BagContents, BagInfo, RecordedMessage, RecordedTopic, RepairReport, info, mcap_file, read_bag, repair,
};
pub use writer::{BagWriter, TopicSpec};

use std::path::PathBuf;

/// What can go wrong with a bag; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Mcap { path: PathBuf, message: String },
    #[error("{path}: {message}")]
    Invalid { path: PathBuf, message: String },
    #[error("{0}")]
    Usage(String),
}

impl BagError {
    pub(crate) fn io(path: impl Into<PathBuf>, source: std::io::Error) -> BagError {
        BagError::Io { path: path.into(), source }
    }

    pub(crate) fn mcap(path: impl Into<PathBuf>, e: impl std::fmt::Display) -> BagError {
        BagError::Mcap { path: path.into(), message: e.to_string() }
    }

    pub(crate) fn invalid(path: impl Into<PathBuf>, message: impl Into<String>) -> BagError {
        BagError::Invalid { path: path.into(), message: message.into() }
    }
}
