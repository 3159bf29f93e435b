//! The JSON Lines trace file (docs/trace.md): one writer for the world node and `gsg simulate`,
//! so a trace over DDS and one in-process are written the same way, byte for byte.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;

use anyhow::{Context, Result};
use gsg_core::trace;

/// Writes trace lines to a file; errors name the file.
pub struct TraceWriter {
    w: BufWriter<File>,
    path: PathBuf,
}

impl TraceWriter {
    pub fn create(path: &PathBuf) -> Result<TraceWriter> {
        let f = File::create(path).with_context(|| format!("creating trace file {}", path.display()))?;
        Ok(TraceWriter { w: BufWriter::new(f), path: path.clone() })
    }
    pub fn line(&mut self, line: &trace::TraceLine) -> Result<()> {
        serde_json::to_writer(&mut self.w, line)
            .map_err(anyhow::Error::from)
            .and_then(|()| self.w.write_all(b"\n").map_err(Into::into))
            .with_context(|| format!("writing trace file {}", self.path.display()))
    }
    pub fn flush(&mut self) -> Result<()> {
        self.w.flush().with_context(|| format!("writing trace file {}", self.path.display()))
    }
}
