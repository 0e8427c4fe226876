//! MCAP recording, shared by the planner (requests, replies, exchanges) and
//! the edge (state, events, images, scene).
//!
//! The file is chunked (256 KiB chunks, zstd): a process that crashes loses
//! at most the chunk being written, and `flush` closes the current chunk on
//! purpose (after an episode's important events, say). Writers from several
//! tasks share one `Recorder`; each write holds its lock only to append.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{SystemTime, UNIX_EPOCH};

/// Chunk size: the most a crash can lose.
pub const CHUNK_SIZE: u64 = 256 * 1024;

/// A channel of a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ChannelId(u16);

#[derive(Debug, thiserror::Error)]
#[error("recording {path}: {reason}", path = .path.display())]
pub struct RecordError {
    pub path: PathBuf,
    pub reason: String,
}

struct Inner {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    sequence: u32,
}

/// One MCAP file being written.
pub struct Recorder {
    path: PathBuf,
    inner: Mutex<Inner>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl Recorder {
    /// Creates (or truncates) `path` and writes the MCAP header.
    pub fn create(path: &Path) -> Result<Self, RecordError> {
        let err = |reason: String| RecordError {
            path: path.to_owned(),
            reason,
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)
                .map_err(|e| err(format!("cannot create {}: {e}", dir.display())))?;
        }
        let file = File::create(path).map_err(|e| err(format!("cannot create the file: {e}")))?;
        let writer = mcap::WriteOptions::new()
            .profile("proact")
            .chunk_size(Some(CHUNK_SIZE))
            .create(BufWriter::new(file))
            .map_err(|e| err(e.to_string()))?;
        Ok(Self {
            path: path.to_owned(),
            inner: Mutex::new(Inner {
                writer: Some(writer),
                sequence: 0,
            }),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn with<T>(
        &self,
        f: impl FnOnce(&mut mcap::Writer<BufWriter<File>>, &mut u32) -> mcap::McapResult<T>,
    ) -> Result<T, RecordError> {
        let err = |reason: String| RecordError {
            path: self.path.clone(),
            reason,
        };
        let mut inner = self
            .inner
            .lock()
            .map_err(|_| err("a writer panicked".into()))?;
        let Inner { writer, sequence } = &mut *inner;
        let w = writer
            .as_mut()
            .ok_or_else(|| err("already finished".into()))?;
        f(w, sequence).map_err(|e| err(e.to_string()))
    }

    /// A channel with a schema: `schema_encoding` e.g. `jsonschema` or
    /// `protobuf`, `message_encoding` e.g. `json` or `protobuf`.
    pub fn channel(
        &self,
        topic: &str,
        schema_name: &str,
        schema_encoding: &str,
        schema: &[u8],
        message_encoding: &str,
    ) -> Result<ChannelId, RecordError> {
        self.with(|w, _| {
            let schema_id = w.add_schema(schema_name, schema_encoding, schema)?;
            w.add_channel(schema_id, topic, message_encoding, &BTreeMap::new())
        })
        .map(ChannelId)
    }

    /// A JSON channel described by a JSON Schema.
    pub fn json_channel(
        &self,
        topic: &str,
        schema_name: &str,
        schema_json: &str,
    ) -> Result<ChannelId, RecordError> {
        self.channel(
            topic,
            schema_name,
            "jsonschema",
            schema_json.as_bytes(),
            "json",
        )
    }

    /// Appends one message, logged at `log_time_ns` (ns since the UNIX epoch).
    pub fn write(&self, ch: ChannelId, log_time_ns: u64, data: &[u8]) -> Result<(), RecordError> {
        self.with(|w, seq| {
            *seq = seq.wrapping_add(1);
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: ch.0,
                    sequence: *seq,
                    log_time: log_time_ns,
                    publish_time: log_time_ns,
                },
                data,
            )
        })
    }

    /// Appends one message logged now.
    pub fn write_now(&self, ch: ChannelId, data: &[u8]) -> Result<(), RecordError> {
        self.write(ch, now_ns(), data)
    }

    /// Closes the current chunk and flushes it to disk.
    pub fn flush(&self) -> Result<(), RecordError> {
        self.with(|w, _| w.flush())
    }

    /// Writes the summary and closes the file. Later writes fail.
    pub fn finish(&self) -> Result<(), RecordError> {
        let err = |reason: String| RecordError {
            path: self.path.clone(),
            reason,
        };
        let mut inner = self
            .inner
            .lock()
            .map_err(|_| err("a writer panicked".into()))?;
        if let Some(mut w) = inner.writer.take() {
            w.finish().map_err(|e| err(e.to_string()))?;
        }
        Ok(())
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if let Err(e) = self.finish() {
            tracing::warn!("{e}");
        }
    }
}

/// Nanoseconds since the UNIX epoch.
pub fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn messages(path: &Path) -> Vec<(String, Vec<u8>)> {
        let bytes = std::fs::read(path).expect("read back");
        mcap::MessageStream::new(&bytes)
            .expect("an MCAP file")
            .map(|m| {
                let m = m.expect("a message");
                (m.channel.topic.clone(), m.data.into_owned())
            })
            .collect()
    }

    #[test]
    fn writes_a_readable_file() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("sub/run.mcap");
        let rec = Recorder::create(&path).expect("create");
        let a = rec
            .json_channel("/a", "A", r#"{"type":"object"}"#)
            .expect("channel");
        let b = rec
            .channel("/b", "B", "jsonschema", b"{}", "json")
            .expect("channel");
        rec.write(a, 1, br#"{"x":1}"#).expect("write");
        rec.write_now(b, br#"{"y":2}"#).expect("write");
        rec.finish().expect("finish");
        assert!(
            rec.write_now(a, b"{}").is_err(),
            "finished files refuse writes"
        );
        assert_eq!(
            messages(&path),
            vec![
                ("/a".into(), br#"{"x":1}"#.to_vec()),
                ("/b".into(), br#"{"y":2}"#.to_vec())
            ]
        );
    }

    #[test]
    fn a_file_cut_short_keeps_its_flushed_chunks() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("crash.mcap");
        let rec = Recorder::create(&path).expect("create");
        let a = rec.json_channel("/a", "A", "{}").expect("channel");
        for i in 0..10u8 {
            rec.write(a, u64::from(i), &[b'0' + i]).expect("write");
        }
        rec.flush().expect("flush");
        rec.write(a, 99, b"lost").expect("write");
        // Simulate a crash: copy the file as it is now, without the summary.
        let cut = dir.path().join("cut.mcap");
        std::fs::copy(&path, &cut).expect("copy");
        let bytes = std::fs::read(&cut).expect("read");
        let read: Vec<Vec<u8>> = mcap::MessageStream::new(&bytes)
            .expect("stream")
            .map_while(Result::ok)
            .map(|m| m.data.into_owned())
            .collect();
        assert_eq!(read.len(), 10, "everything up to the last flushed chunk");
    }
}
