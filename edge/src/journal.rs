//! The edge's local journal: every event the agent publishes, appended to a
//! JSON Lines file on the robot's own disk as it happens, whatever the
//! network does. One line per event:
//!
//! ```json
//! {"unix_ms":1765762800123,"event":{"v":1,"robot":"r1","stamp_ms":4200,"kind":"plan_adopted",...}}
//! ```
//!
//! `unix_ms` is the edge host's wall clock; `event.stamp_ms` the agent's
//! (simulated) clock. Each line is flushed when written, so a reader (an
//! operator's `tail -f`, the network-fault tests) sees it at once and a
//! crash loses nothing already written.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use proact_protocol::{Event, Goal, PlanReply, PlanRequest};
use serde::{Deserialize, Serialize};

use crate::agent::{Outbound, PlanLink};

/// One journal line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    pub unix_ms: u64,
    pub event: Event,
}

/// A [`PlanLink`] that journals the events going through it, then passes
/// everything on to the link it wraps.
#[derive(Debug)]
pub struct Journal<L> {
    inner: L,
    file: Option<BufWriter<File>>,
    path: String,
}

impl<L: PlanLink> Journal<L> {
    /// Journals to `path` (created or truncated).
    pub fn create(inner: L, path: &Path) -> std::io::Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let file = File::create(path)?;
        Ok(Self {
            inner,
            file: Some(BufWriter::new(file)),
            path: path.display().to_string(),
        })
    }

    /// No journal: everything passes straight through.
    pub fn none(inner: L) -> Self {
        Self {
            inner,
            file: None,
            path: String::new(),
        }
    }

    pub fn inner(&self) -> &L {
        &self.inner
    }

    pub fn into_inner(self) -> L {
        self.inner
    }

    fn write(&mut self, event: &Event) {
        let Some(file) = &mut self.file else { return };
        let unix_ms = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_millis() as u64);
        let entry = Entry {
            unix_ms,
            event: event.clone(),
        };
        let written = serde_json::to_writer(&mut *file, &entry)
            .map_err(std::io::Error::other)
            .and_then(|()| file.write_all(b"\n"))
            .and_then(|()| file.flush());
        if let Err(e) = written {
            // The robot goes on; the journal stops rather than half-writing.
            tracing::error!("journal {}: {e}; journaling stopped", self.path);
            self.file = None;
        }
    }
}

/// Reads a journal back; a line that does not parse is an error naming it
/// (a last line cut short by a crash is skipped).
pub fn read(path: &Path) -> Result<Vec<Entry>, String> {
    let text =
        std::fs::read_to_string(path).map_err(|e| format!("journal {}: {e}", path.display()))?;
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::with_capacity(lines.len());
    for (i, line) in lines.iter().enumerate() {
        match serde_json::from_str::<Entry>(line) {
            Ok(e) => out.push(e),
            Err(_) if i + 1 == lines.len() && !text.ends_with('\n') => break,
            Err(e) => return Err(format!("journal {}:{}: {e}", path.display(), i + 1)),
        }
    }
    Ok(out)
}

impl<L: PlanLink> PlanLink for Journal<L> {
    fn request(&mut self, req: &PlanRequest) {
        self.inner.request(req);
    }

    fn poll(&mut self) -> Option<PlanReply> {
        self.inner.poll()
    }

    fn publish(&mut self, out: Outbound<'_>) {
        if let Outbound::Event(e) = out {
            self.write(e);
        }
        self.inner.publish(out);
    }

    fn goal(&mut self) -> Option<Goal> {
        self.inner.goal()
    }

    fn planners_alive(&self) -> Option<usize> {
        self.inner.planners_alive()
    }

    fn wants_images(&self) -> bool {
        self.inner.wants_images()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proact_protocol::{EventBody, RobotId, V1};

    #[derive(Debug, Default)]
    struct Null(u32);
    impl PlanLink for Null {
        fn request(&mut self, _: &PlanRequest) {}
        fn poll(&mut self) -> Option<PlanReply> {
            None
        }
        fn publish(&mut self, _: Outbound<'_>) {
            self.0 += 1;
        }
    }

    fn event(stamp_ms: u64) -> Event {
        Event {
            v: V1,
            robot: RobotId::new("r1").expect("id"),
            stamp_ms,
            body: EventBody::PlannerUnreachable {
                seq: 3,
                waited_ms: 1000,
            },
        }
    }

    #[test]
    fn events_are_journaled_and_passed_on() {
        let dir = tempfile::tempdir().expect("dir");
        let path = dir.path().join("sub/journal.jsonl");
        let mut j = Journal::create(Null::default(), &path).expect("creates");
        j.publish(Outbound::Event(&event(1)));
        j.publish(Outbound::Event(&event(2)));
        // Read while the journal is still open: every line is flushed.
        let back = read(&path).expect("reads");
        assert_eq!(back.len(), 2);
        assert_eq!(back[1].event, event(2));
        assert!(back[0].unix_ms > 1_600_000_000_000);
        assert_eq!(j.into_inner().0, 2, "passed on");
        // A cut-off last line (a crash mid-write) is skipped; a bad line
        // in the middle is named.
        let text = std::fs::read_to_string(&path).expect("text");
        std::fs::write(&path, format!("{text}{{\"unix_ms\":1,")).expect("writes");
        assert_eq!(read(&path).expect("reads").len(), 2);
        std::fs::write(&path, format!("garbage\n{text}")).expect("writes");
        let err = read(&path).expect_err("bad line");
        assert!(err.contains("journal.jsonl:1:"), "{err}");
    }
}
