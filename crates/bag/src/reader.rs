//! Reading bags back: every message ([`read_bag`]), a summary like `ros2 bag info` ([`info`]), and
//! [`repair`] for a bag whose recorder was killed.

use std::fmt;
use std::path::{Path, PathBuf};

use crate::BagError;
use crate::metadata::{TopicMeta, metadata_yaml};
use crate::writer::{BagWriter, RawTopic, write_metadata_file};

/// A recorded topic.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordedTopic {
    pub name: String,
    pub ros_type: String,
    pub type_hash: String,
    /// The `offered_qos_profiles` text of the channel.
    pub qos_yaml: String,
    pub count: u64,
}

/// A recorded message: its topic (index into [`BagContents::topics`]), times (ns since the
/// epoch) and CDR payload.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RecordedMessage {
    pub topic: usize,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

/// Every message of a bag, in file order.
#[derive(Clone, Debug)]
pub struct BagContents {
    pub mcap: PathBuf,
    pub topics: Vec<RecordedTopic>,
    pub messages: Vec<RecordedMessage>,
}

impl BagContents {
    /// Messages of one topic, in order.
    pub fn of_topic<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a RecordedMessage> + 'a {
        let index = self.topics.iter().position(|t| t.name == name);
        self.messages.iter().filter(move |m| Some(m.topic) == index)
    }
}

/// The MCAP file of a bag: `bag` itself if it is a `.mcap` file, else the one `.mcap` file in
/// the folder `bag`.
pub fn mcap_file(bag: &Path) -> Result<PathBuf, BagError> {
    if bag.is_file() {
        return Ok(bag.to_path_buf());
    }
    if !bag.is_dir() {
        return Err(BagError::invalid(bag, "no such bag (a rosbag2 folder or an .mcap file)"));
    }
    let mut found: Vec<PathBuf> = std::fs::read_dir(bag)
        .map_err(|e| BagError::io(bag, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    found.sort();
    match found.len() {
        1 => Ok(found.remove(0)),
        0 => Err(BagError::invalid(bag, "the bag folder has no .mcap file")),
        n => Err(BagError::invalid(bag, format!("the bag folder has {n} .mcap files; gsg writes one per bag"))),
    }
}

fn read_file(path: &Path) -> Result<Vec<u8>, BagError> {
    std::fs::read(path).map_err(|e| BagError::io(path, e))
}

/// What a scan of an MCAP file found: topics, schemas `(type, text)`, messages, and the error that
/// stopped it, if one did.
type Scan = (Vec<RecordedTopic>, Vec<(String, Vec<u8>)>, Vec<RecordedMessage>, Option<mcap::McapError>);

/// Collects messages (and their channels) from an iterator over MCAP messages; stops at the first
/// error and returns it with what came before.
fn collect<I>(iter: I) -> Scan
where
    I: Iterator<Item = mcap::McapResult<mcap::Message<'static>>>,
{
    let mut topics: Vec<RecordedTopic> = Vec::new();
    let mut ids: Vec<u16> = Vec::new();
    let mut schemas: Vec<(String, Vec<u8>)> = Vec::new();
    let mut messages = Vec::new();
    for m in iter {
        let m = match m {
            Ok(m) => m,
            Err(e) => return (topics, schemas, messages, Some(e)),
        };
        let topic = match ids.iter().position(|&id| id == m.channel.id) {
            Some(i) => i,
            None => {
                let ch = &m.channel;
                let ros_type = ch.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
                if let Some(s) = &ch.schema
                    && !schemas.iter().any(|(n, _)| *n == s.name)
                {
                    schemas.push((s.name.clone(), s.data.to_vec()));
                }
                topics.push(RecordedTopic {
                    name: ch.topic.clone(),
                    ros_type,
                    type_hash: ch.metadata.get("topic_type_hash").cloned().unwrap_or_default(),
                    qos_yaml: ch.metadata.get("offered_qos_profiles").cloned().unwrap_or_default(),
                    count: 0,
                });
                ids.push(ch.id);
                topics.len() - 1
            }
        };
        topics[topic].count += 1;
        messages.push(RecordedMessage {
            topic,
            log_time: m.log_time,
            publish_time: m.publish_time,
            data: m.data.into_owned(),
        });
    }
    (topics, schemas, messages, None)
}

/// The messages of an MCAP stream of `len` bytes, in file order. No record is longer than the
/// file, so a damaged length field is an error, not an allocation of what it claims (mcap's
/// in-memory `MessageStream` sets no such limit: tests/fuzz.rs made it ask for 8e18 bytes).
fn message_reader<R: std::io::Read>(r: R, len: u64, skip_end_magic: bool) -> mcap::io::MessageReader<R> {
    mcap::io::MessageReader::new_with_options(
        r,
        mcap::sans_io::LinearReaderOptions::default()
            .with_skip_end_magic(skip_end_magic)
            .with_record_length_limit(usize::try_from(len).unwrap_or(usize::MAX)),
    )
}

/// Reads every message of a bag (folder or `.mcap`). A file that does not end properly (its
/// recorder was killed) is an error that says to repair it.
pub fn read_bag(bag: &Path) -> Result<BagContents, BagError> {
    let path = mcap_file(bag)?;
    let buf = read_file(&path)?;
    let (mut topics, _, messages, err) = collect(message_reader(&buf[..], buf.len() as u64, false));
    if let Some(e) = err {
        return Err(BagError::invalid(
            &path,
            format!(
                "damaged after {} messages ({e}); `gsg bag repair {}` keeps every finished chunk",
                messages.len(),
                bag.display()
            ),
        ));
    }
    // Channels without messages are in the summary only.
    if let Ok(Some(summary)) = mcap::Summary::read(&buf) {
        let mut ids: Vec<u16> = summary.channels.keys().copied().collect();
        ids.sort();
        for id in ids {
            let ch = &summary.channels[&id];
            if !topics.iter().any(|t| t.name == ch.topic) {
                topics.push(RecordedTopic {
                    name: ch.topic.clone(),
                    ros_type: ch.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                    type_hash: ch.metadata.get("topic_type_hash").cloned().unwrap_or_default(),
                    qos_yaml: ch.metadata.get("offered_qos_profiles").cloned().unwrap_or_default(),
                    count: 0,
                });
            }
        }
    }
    Ok(BagContents { mcap: path, topics, messages })
}

/// What `gsg bag info` shows.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct BagInfo {
    pub files: Vec<String>,
    pub bag_size: u64,
    pub storage: String,
    pub has_metadata_yaml: bool,
    pub has_summary: bool,
    pub chunks: u32,
    pub compression: String,
    pub start_ns: u64,
    pub end_ns: u64,
    pub messages: u64,
    pub topics: Vec<(String, String, u64)>,
}

/// Summarises a bag: its file, size, time span, and per topic the type and message count.
pub fn info(bag: &Path) -> Result<BagInfo, BagError> {
    let contents = read_bag(bag)?;
    let buf = read_file(&contents.mcap)?;
    let summary = mcap::Summary::read(&buf).map_err(|e| BagError::mcap(&contents.mcap, e))?;
    let (chunks, compression) = match &summary {
        Some(s) => {
            (s.chunk_indexes.len() as u32, s.chunk_indexes.first().map(|c| c.compression.clone()).unwrap_or_default())
        }
        None => (0, String::new()),
    };
    let dir = contents.mcap.parent().map(Path::to_path_buf).unwrap_or_default();
    Ok(BagInfo {
        files: vec![contents.mcap.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()],
        bag_size: buf.len() as u64,
        storage: "mcap".into(),
        has_metadata_yaml: dir.join("metadata.yaml").is_file(),
        has_summary: summary.is_some(),
        chunks,
        compression: if compression.is_empty() { "none".into() } else { compression },
        start_ns: contents.messages.iter().map(|m| m.log_time).min().unwrap_or(0),
        end_ns: contents.messages.iter().map(|m| m.log_time).max().unwrap_or(0),
        messages: contents.messages.len() as u64,
        topics: contents.topics.iter().map(|t| (t.name.clone(), t.ros_type.clone(), t.count)).collect(),
    })
}

impl fmt::Display for BagInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let secs = (self.end_ns.saturating_sub(self.start_ns)) as f64 / 1e9;
        writeln!(f, "Files:             {}", self.files.join(", "))?;
        writeln!(f, "Bag size:          {:.1} KiB", self.bag_size as f64 / 1024.0)?;
        writeln!(f, "Storage id:        {}", self.storage)?;
        writeln!(
            f,
            "metadata.yaml:     {}",
            if self.has_metadata_yaml { "yes" } else { "MISSING (run gsg bag repair)" }
        )?;
        writeln!(f, "Chunks:            {} ({})", self.chunks, self.compression)?;
        writeln!(f, "Duration:          {secs:.3}s")?;
        writeln!(f, "Start:             {:.3} (ns since epoch {})", self.start_ns as f64 / 1e9, self.start_ns)?;
        writeln!(f, "End:               {:.3} (ns since epoch {})", self.end_ns as f64 / 1e9, self.end_ns)?;
        writeln!(f, "Messages:          {}", self.messages)?;
        write!(f, "Topic information:")?;
        let width = self.topics.iter().map(|t| t.0.len()).max().unwrap_or(0);
        for (i, (name, ty, count)) in self.topics.iter().enumerate() {
            let lead = if i == 0 { " " } else { "\n                   " };
            write!(f, "{lead}Topic: {name:<width$} | Type: {ty} | Count: {count} | Serialization Format: cdr")?;
        }
        writeln!(f)
    }
}

/// What [`repair`] did.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct RepairReport {
    /// `false`: the file was complete; only `metadata.yaml` was (re)written.
    pub rebuilt_mcap: bool,
    pub recovered_messages: u64,
    /// Where the damaged original was kept.
    pub damaged_copy: Option<PathBuf>,
    /// What stopped the scan of the damaged file.
    pub stopped_at: Option<String>,
}

/// Mends a bag: a complete file only gets `metadata.yaml` rewritten from it; a damaged one (no
/// summary, a half-written chunk at the end) is scanned up to the first unreadable record, every
/// message before it is written to a new, complete file of the same name, the original is kept as
/// `<name>.damaged`, and `metadata.yaml` is written.
pub fn repair(bag: &Path) -> Result<RepairReport, BagError> {
    let path = mcap_file(bag)?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
    let file_name = path.file_name().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    if let Ok(contents) = read_bag(&path) {
        let buf = read_file(&path)?;
        if matches!(mcap::Summary::read(&buf), Ok(Some(_))) {
            let (start, end) = bounds(&contents.messages);
            let yaml = metadata_yaml(&file_name, &topic_meta(&contents.topics), start, end - start);
            write_metadata_file(&dir, &yaml)?;
            return Ok(RepairReport {
                rebuilt_mcap: false,
                recovered_messages: contents.messages.len() as u64,
                damaged_copy: None,
                stopped_at: None,
            });
        }
    }
    let file = std::fs::File::open(&path).map_err(|e| BagError::io(&path, e))?;
    let file_len = file.metadata().map_err(|e| BagError::io(&path, e))?.len();
    let (topics, schemas, messages, err) = collect(message_reader(std::io::BufReader::new(file), file_len, true));
    let mut damaged = dir.join(format!("{file_name}.damaged"));
    let mut k = 1;
    while damaged.exists() {
        damaged = dir.join(format!("{file_name}.damaged.{k}"));
        k += 1;
    }
    std::fs::rename(&path, &damaged).map_err(|e| BagError::io(&path, e))?;
    let raw: Vec<RawTopic> = topics
        .iter()
        .map(|t| RawTopic {
            name: t.name.clone(),
            ros_type: t.ros_type.clone(),
            schema: schemas.iter().find(|(n, _)| *n == t.ros_type).map(|(_, d)| d.clone()).unwrap_or_default(),
            type_hash: t.type_hash.clone(),
            qos_yaml: t.qos_yaml.clone(),
        })
        .collect();
    let mut w = BagWriter::create_file(&dir, &file_name, &raw)?;
    for m in &messages {
        w.write(m.topic, m.log_time, m.publish_time, &m.data)?;
    }
    w.finish()?;
    Ok(RepairReport {
        rebuilt_mcap: true,
        recovered_messages: messages.len() as u64,
        damaged_copy: Some(damaged),
        stopped_at: err.map(|e| e.to_string()),
    })
}

fn bounds(messages: &[RecordedMessage]) -> (u64, u64) {
    let start = messages.iter().map(|m| m.log_time).min().unwrap_or(0);
    let end = messages.iter().map(|m| m.log_time).max().unwrap_or(0);
    (start, end)
}

fn topic_meta(topics: &[RecordedTopic]) -> Vec<TopicMeta> {
    topics
        .iter()
        .map(|t| TopicMeta {
            name: t.name.clone(),
            ros_type: t.ros_type.clone(),
            qos_yaml: t.qos_yaml.clone(),
            type_hash: t.type_hash.clone(),
            count: t.count,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{QosSpec, TopicSpec};
    use gsg_msgs::std_types::StringMsg;
    use gsg_msgs::{Cell, to_cdr};

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("gsg-bag-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    fn write_sample(dir: &Path, n: u64, finish: bool) -> Vec<Vec<u8>> {
        let topics = [
            TopicSpec::of::<StringMsg>("/chatter", QosSpec::RELIABLE),
            TopicSpec::of::<Cell>("/cell", QosSpec::LATCHED),
        ];
        let mut w = BagWriter::create(dir, &topics).unwrap();
        let mut sent = Vec::new();
        for i in 0..n {
            // Incompressible-ish text so that chunks fill up.
            let s = StringMsg {
                data: format!("{i}:{}", (0..200).map(|k| ((i * 31 + k * 7) % 26) as u8 as char).collect::<String>()),
            };
            let bytes = to_cdr(&s).unwrap();
            w.write(0, 1_000 + i, 1_000 + i, &bytes).unwrap();
            sent.push(bytes);
            if i % 100 == 99 {
                w.flush().unwrap();
            }
        }
        w.write(1, 5_000, 5_000, &to_cdr(&Cell { row: 1, col: 2 }).unwrap()).unwrap();
        if finish {
            w.finish().unwrap();
        } else {
            std::mem::forget(w); // as if killed: no summary, no metadata.yaml
        }
        sent
    }

    #[test]
    fn write_then_read_every_message() {
        let dir = tmp("roundtrip");
        let sent = write_sample(&dir, 250, true);
        let c = read_bag(&dir).unwrap();
        let got: Vec<&[u8]> = c.of_topic("/chatter").map(|m| m.data.as_slice()).collect();
        assert_eq!(got, sent.iter().map(Vec::as_slice).collect::<Vec<_>>());
        assert_eq!(c.topics[1].name, "/cell");
        assert_eq!(c.topics[1].type_hash, gsg_msgs::rihs01::type_hash("gsg_msgs/msg/Cell").unwrap());
        assert!(c.topics[1].qos_yaml.contains("transient_local"));
        let i = info(&dir).unwrap();
        assert_eq!(i.messages, 251);
        assert!(i.has_metadata_yaml && i.has_summary);
        assert_eq!(i.compression, "zstd");
        let yaml = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
        assert!(yaml.contains("message_count: 251"), "{yaml}");
        assert!(i.to_string().contains("Topic: /chatter | Type: std_msgs/msg/String | Count: 250"), "{i}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_killed_recording_is_repaired_keeping_every_finished_chunk() {
        let dir = tmp("killed");
        let sent = write_sample(&dir, 250, false);
        assert!(!dir.join("metadata.yaml").exists());
        let err = read_bag(&dir).unwrap_err().to_string();
        assert!(err.contains("gsg bag repair"), "{err}");
        let report = repair(&dir).unwrap();
        assert!(report.rebuilt_mcap);
        // Flushed every 100 messages: at least the first 200 survive, in order.
        assert!(report.recovered_messages >= 200, "{report:?}");
        let c = read_bag(&dir).unwrap();
        for (m, want) in c.of_topic("/chatter").zip(&sent) {
            assert_eq!(&m.data, want);
        }
        assert!(dir.join("metadata.yaml").exists());
        assert!(report.damaged_copy.unwrap().exists());
        // A complete bag: repair only rewrites metadata.yaml.
        std::fs::remove_file(dir.join("metadata.yaml")).unwrap();
        let again = repair(&dir).unwrap();
        assert!(!again.rebuilt_mcap);
        assert!(dir.join("metadata.yaml").exists());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_paths_are_named() {
        let e = read_bag(Path::new("/nonexistent/bag")).unwrap_err().to_string();
        assert!(e.contains("/nonexistent/bag"), "{e}");
        let dir = tmp("notempty");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("x"), "x").unwrap();
        let e = BagWriter::create(&dir, &[]).err().unwrap().to_string();
        assert!(e.contains("not empty"), "{e}");
        let e = read_bag(&dir).unwrap_err().to_string();
        assert!(e.contains("no .mcap file"), "{e}");
        std::fs::write(dir.join("a.mcap"), "garbage").unwrap();
        assert!(read_bag(&dir).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
