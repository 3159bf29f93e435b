//! [`BagWriter`]: a rosbag2 folder with one MCAP file, written as messages arrive.
//!
//! Durability: messages go into zstd chunks of at most [`CHUNK_BYTES`] (uncompressed); a chunk is
//! written to the file when it is full or on [`BagWriter::flush`] (the recorder flushes at every
//! episode's end), straight to the file with no user-space buffer, so a `kill -9` loses only the
//! open chunk. [`BagWriter::finish`] writes the summary (statistics, chunk and message indexes),
//! the `rosbag2` metadata record and `metadata.yaml`.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use crate::BagError;
use crate::metadata::{QosSpec, TopicMeta, metadata_yaml};

/// Largest uncompressed chunk: small enough that little is lost to a crash, big enough to
/// compress well (a 15x15 step is a few kB on all topics together).
pub const CHUNK_BYTES: u64 = 256 * 1024;

/// A topic to record.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TopicSpec {
    /// `/gsg/world/state`
    pub name: String,
    /// `gsg_msgs/msg/WorldState`
    pub ros_type: String,
    /// The `ros2msg` schema text (definition and dependencies).
    pub schema: String,
    /// `RIHS01_...`
    pub type_hash: String,
    pub qos: QosSpec,
}

impl TopicSpec {
    /// A topic of a type known to `gsg_msgs` (its schema and hash from the definitions).
    pub fn of<M: gsg_msgs::RosMessage>(name: &str, qos: QosSpec) -> TopicSpec {
        TopicSpec {
            name: name.to_string(),
            ros_type: M::ROS_TYPE_NAME.to_string(),
            schema: M::ros2msg_schema(),
            type_hash: gsg_msgs::rihs01::type_hash(M::ROS_TYPE_NAME).expect("every RosMessage type has a definition"),
            qos,
        }
    }
}

/// A topic as it is stored: what [`TopicSpec`] gives, or what a damaged file's channel records say.
#[derive(Clone, Debug)]
pub(crate) struct RawTopic {
    pub name: String,
    pub ros_type: String,
    pub schema: Vec<u8>,
    pub type_hash: String,
    pub qos_yaml: String,
}

impl From<&TopicSpec> for RawTopic {
    fn from(t: &TopicSpec) -> RawTopic {
        RawTopic {
            name: t.name.clone(),
            ros_type: t.ros_type.clone(),
            schema: t.schema.as_bytes().to_vec(),
            type_hash: t.type_hash.clone(),
            qos_yaml: t.qos.yaml_list(),
        }
    }
}

struct Channel {
    id: u16,
    topic: RawTopic,
    count: u64,
    sequence: u32,
}

/// Writes one bag. Create with [`BagWriter::create`], feed with [`BagWriter::write`], end with
/// [`BagWriter::finish`] (dropping it finishes it too; only a killed process leaves a file for
/// [`crate::repair`]).
pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    mcap_path: PathBuf,
    writer: Option<mcap::Writer<File>>,
    channels: Vec<Channel>,
    bounds: Option<(u64, u64)>,
}

impl BagWriter {
    /// Creates bag folder `dir` (it must not exist, or be empty) with `<folder name>_0.mcap`, as
    /// `ros2 bag record -o dir` does, and registers every topic.
    pub fn create(dir: &Path, topics: &[TopicSpec]) -> Result<BagWriter, BagError> {
        if dir.exists() {
            let mut entries = std::fs::read_dir(dir).map_err(|e| BagError::io(dir, e))?;
            if entries.next().is_some() {
                return Err(BagError::invalid(dir, "the bag folder exists and is not empty (choose a new one)"));
            }
        }
        std::fs::create_dir_all(dir).map_err(|e| BagError::io(dir, e))?;
        let stem = dir.file_name().and_then(|s| s.to_str()).filter(|s| !s.is_empty()).unwrap_or("bag");
        let raw: Vec<RawTopic> = topics.iter().map(RawTopic::from).collect();
        BagWriter::create_file(dir, &format!("{stem}_0.mcap"), &raw)
    }

    /// A new MCAP file `file_name` in the existing folder `dir`.
    pub(crate) fn create_file(dir: &Path, file_name: &str, topics: &[RawTopic]) -> Result<BagWriter, BagError> {
        let mcap_path = dir.join(file_name);
        let file = File::create(&mcap_path).map_err(|e| BagError::io(&mcap_path, e))?;
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(format!("gsg {} (mcap 0.26, rosbag2 storage version 9)", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .chunk_size(Some(CHUNK_BYTES))
            .create(file)
            .map_err(|e| BagError::mcap(&mcap_path, e))?;
        let mut schemas: BTreeMap<String, u16> = BTreeMap::new();
        let mut channels: Vec<Channel> = Vec::new();
        for t in topics {
            if channels.iter().any(|c| c.topic.name == t.name) {
                return Err(BagError::Usage(format!("topic {} is listed twice", t.name)));
            }
            let schema_id = match schemas.get(&t.ros_type) {
                Some(&id) => id,
                None => {
                    let id = writer
                        .add_schema(&t.ros_type, "ros2msg", &t.schema)
                        .map_err(|e| BagError::mcap(&mcap_path, e))?;
                    schemas.insert(t.ros_type.clone(), id);
                    id
                }
            };
            let metadata = BTreeMap::from([
                ("offered_qos_profiles".to_string(), t.qos_yaml.clone()),
                ("topic_type_hash".to_string(), t.type_hash.clone()),
            ]);
            let id =
                writer.add_channel(schema_id, &t.name, "cdr", &metadata).map_err(|e| BagError::mcap(&mcap_path, e))?;
            channels.push(Channel { id, topic: t.clone(), count: 0, sequence: 0 });
        }
        Ok(BagWriter {
            dir: dir.to_path_buf(),
            file_name: file_name.to_string(),
            mcap_path,
            writer: Some(writer),
            channels,
            bounds: None,
        })
    }

    /// The bag folder.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Index of a topic in the list given to [`BagWriter::create`].
    pub fn topic_index(&self, name: &str) -> Option<usize> {
        self.channels.iter().position(|c| c.topic.name == name)
    }

    /// Messages written so far per topic, in topic order.
    pub fn counts(&self) -> Vec<(String, u64)> {
        self.channels.iter().map(|c| (c.topic.name.clone(), c.count)).collect()
    }

    /// Records one serialized message (CDR with its encapsulation header) of topic `topic`
    /// (an index from the topic list) received at `log_time` (ns since the epoch).
    pub fn write(&mut self, topic: usize, log_time: u64, publish_time: u64, cdr: &[u8]) -> Result<(), BagError> {
        let path = self.mcap_path.clone();
        let ch = self
            .channels
            .get_mut(topic)
            .ok_or_else(|| BagError::Usage(format!("no topic number {topic} in {}", path.display())))?;
        if cdr.len() < 4 {
            return Err(BagError::invalid(
                &path,
                format!("a {}-byte payload on {} has no CDR header", cdr.len(), ch.topic.name),
            ));
        }
        let w = self.writer.as_mut().ok_or_else(|| BagError::Usage("the bag is finished".into()))?;
        let header = mcap::records::MessageHeader { channel_id: ch.id, sequence: ch.sequence, log_time, publish_time };
        w.write_to_known_channel(&header, cdr).map_err(|e| BagError::mcap(&path, e))?;
        ch.sequence = ch.sequence.wrapping_add(1);
        ch.count += 1;
        self.bounds = Some(match self.bounds {
            None => (log_time, log_time),
            Some((a, b)) => (a.min(log_time), b.max(log_time)),
        });
        Ok(())
    }

    /// Ends the open chunk and hands it to the OS: from here on it survives a killed process.
    pub fn flush(&mut self) -> Result<(), BagError> {
        if let Some(w) = self.writer.as_mut() {
            w.flush().map_err(|e| BagError::mcap(&self.mcap_path, e))?;
        }
        Ok(())
    }

    fn topic_meta(&self) -> Vec<TopicMeta> {
        self.channels
            .iter()
            .map(|c| TopicMeta {
                name: c.topic.name.clone(),
                ros_type: c.topic.ros_type.clone(),
                qos_yaml: c.topic.qos_yaml.clone(),
                type_hash: c.topic.type_hash.clone(),
                count: c.count,
            })
            .collect()
    }

    /// Writes the summary, the `rosbag2` metadata record and `metadata.yaml`; returns the bag
    /// folder.
    pub fn finish(mut self) -> Result<PathBuf, BagError> {
        self.finish_in_place()?;
        Ok(self.dir.clone())
    }

    fn finish_in_place(&mut self) -> Result<(), BagError> {
        let Some(mut w) = self.writer.take() else { return Ok(()) };
        let topics = self.topic_meta();
        let (start, end) = self.bounds.unwrap_or((0, 0));
        let yaml = metadata_yaml(&self.file_name, &topics, start, end - start);
        write_rosbag2_record(&mut w, &yaml).map_err(|e| BagError::mcap(&self.mcap_path, e))?;
        w.finish().map_err(|e| BagError::mcap(&self.mcap_path, e))?;
        write_metadata_file(&self.dir, &yaml)
    }
}

/// rosbag2's MCAP storage keeps a copy of the bag information in a metadata record `rosbag2`.
pub(crate) fn write_rosbag2_record<W: std::io::Write + std::io::Seek>(
    w: &mut mcap::Writer<W>,
    yaml: &str,
) -> mcap::McapResult<()> {
    let info = yaml.strip_prefix("rosbag2_bagfile_information:\n").unwrap_or(yaml);
    let unindented: Vec<&str> = info.lines().map(|l| l.strip_prefix("  ").unwrap_or(l)).collect();
    w.write_metadata(&mcap::records::Metadata {
        name: "rosbag2".into(),
        metadata: BTreeMap::from([
            ("serialized_metadata".to_string(), unindented.join("\n")),
            ("ROS_DISTRO".to_string(), "jazzy".to_string()),
        ]),
    })
}

/// Writes `metadata.yaml` atomically (a temporary file, then a rename).
pub(crate) fn write_metadata_file(dir: &Path, yaml: &str) -> Result<(), BagError> {
    let tmp = dir.join("metadata.yaml.tmp");
    std::fs::write(&tmp, yaml).map_err(|e| BagError::io(&tmp, e))?;
    let dst = dir.join("metadata.yaml");
    std::fs::rename(&tmp, &dst).map_err(|e| BagError::io(&dst, e))
}

impl Drop for BagWriter {
    /// An unfinished bag (an error or a panic on the way) is still finished properly.
    fn drop(&mut self) {
        let _ = self.finish_in_place();
    }
}
