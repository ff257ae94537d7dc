//! The recorder: writes a run's messages to MCAP on a dedicated thread, fed
//! by a bounded queue, so that recording never slows the control loop.
//!
//! - **Never blocks.** [`RecordHandle::send`] is a `try_send`: when the
//!   queue is full the message is dropped and counted
//!   ([`RecordStats::dropped`], also in the `/cogmap/end` message). The
//!   queue holds [`QUEUE`] messages; JSON encoding and file I/O happen on
//!   the recorder's thread, which drains the queue every few milliseconds
//!   rather than waiting on it, so that a send never has to wake it.
//! - **Bounded.** Each file stays under [`RecordOptions::max_bytes`]: before
//!   a message would take the file past it (less a reserve for the summary
//!   section), the file is finished and the recording continues in the next
//!   part — `FILE.mcap`, then `FILE.1.mcap`, `FILE.2.mcap`, … — each part
//!   self-describing (schemas, channels and the session message again).
//!   After [`RecordOptions::max_files`] parts the recording stops with a
//!   warning and later messages are counted in
//!   [`RecordStats::dropped_at_limit`]: a recording keeps its beginning,
//!   which a replay needs, rather than its end.
//! - **Closed on every exit path.** [`Recorder::finish`] closes the queue,
//!   lets the thread write what is queued and the MCAP summary, and joins
//!   it; dropping a [`Recorder`] (an early return, a panic unwinding) does
//!   the same. A file cut short by a crash still reads back (the reader
//!   does not need the summary).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TryRecvError, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;

use serde::Serialize;

use crate::schema::{EndMsg, SessionMsg, Topic};
use crate::ReplayError;

/// Messages that may wait for the recorder's thread before new ones are dropped.
pub const QUEUE: usize = 1 << 16;
/// How long the recorder's thread sleeps when the queue is empty (the
/// queue holds far more than a run produces in this time).
const POLL: std::time::Duration = std::time::Duration::from_millis(5);
/// Bytes each file keeps free for its summary section (schemas, channels,
/// statistics, chunk and metadata indexes are written again at the end).
const SUMMARY_RESERVE: u64 = 24 * 1024;
/// Bytes per message beyond its payload: the message record's header and
/// its entry in the chunk's message index.
const MESSAGE_OVERHEAD: u64 = 31 + 16 + 16;
/// The smallest per-file bound: room for the header, the session message
/// and the summary.
pub const MIN_BYTES: u64 = 64 * 1024;

/// How a recording is bounded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordOptions {
    /// The most bytes one file may hold.
    pub max_bytes: u64,
    /// The most files (parts) the recording may have.
    pub max_files: u32,
}

impl Default for RecordOptions {
    fn default() -> Self {
        RecordOptions {
            max_bytes: 512 * 1024 * 1024,
            max_files: 8,
        }
    }
}

/// A message's payload, encoded to JSON on the recorder's thread.
type Encode = Box<dyn FnOnce() -> Result<Vec<u8>, serde_json::Error> + Send>;

/// One queued message.
struct Queued {
    topic: Topic,
    /// Nanoseconds since the start of the run (the MCAP log time adds the
    /// wall-clock start).
    t_ns: u64,
    encode: Encode,
}

/// What travels on the queue.
enum Item {
    /// A message to write.
    Message(Queued),
    /// Finish the file now, even while handles are still alive.
    Close,
}

/// What a finished recording holds.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize)]
pub struct RecordStats {
    /// The files written, in order.
    pub files: Vec<PathBuf>,
    /// Messages written per topic name.
    pub messages: BTreeMap<String, u64>,
    /// Messages dropped because the queue was full.
    pub dropped: u64,
    /// Messages not written because the last file was full.
    pub dropped_at_limit: u64,
    /// Bytes written over all files.
    pub bytes: u64,
    /// The first write error, if writing stopped on one.
    pub error: Option<String>,
}

/// The sending end, cheap to clone; every send is non-blocking.
#[derive(Clone)]
pub struct RecordHandle {
    tx: SyncSender<Item>,
    dropped: Arc<AtomicU64>,
}

impl std::fmt::Debug for RecordHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RecordHandle")
            .field("dropped", &self.dropped.load(Ordering::Relaxed))
            .finish()
    }
}

impl RecordHandle {
    /// Queues `message` on `topic` at `t_ns` (since the start); drops it
    /// (and counts it) if the queue is full or the recorder has stopped.
    pub fn send<M: Serialize + Send + 'static>(&self, topic: Topic, t_ns: u64, message: M) {
        self.send_with(topic, t_ns, move || serde_json::to_vec(&message));
    }

    /// Queues a message whose JSON is produced on the recorder's thread by
    /// `encode` (for a large message, e.g. a map built from a shared snapshot).
    pub fn send_with(
        &self,
        topic: Topic,
        t_ns: u64,
        encode: impl FnOnce() -> Result<Vec<u8>, serde_json::Error> + Send + 'static,
    ) {
        let queued = Queued {
            topic,
            t_ns,
            encode: Box::new(encode),
        };
        match self.tx.try_send(Item::Message(queued)) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) | Err(TrySendError::Disconnected(_)) => {
                self.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }

    /// Messages dropped so far because the queue was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    /// Queues the end-of-run message (with the drops so far).
    pub fn end(&self, t_ns: u64, run_time_ns: u64, end: &str) {
        let message = EndMsg {
            t_ns,
            run_time_ns,
            end: end.to_string(),
            dropped: self.dropped(),
        };
        self.send(Topic::End, t_ns, message);
    }
}

/// The recorder: its thread and the first sending end.
pub struct Recorder {
    handle: Option<RecordHandle>,
    thread: Option<JoinHandle<RecordStats>>,
    dropped: Arc<AtomicU64>,
}

impl std::fmt::Debug for Recorder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder").finish_non_exhaustive()
    }
}

/// The path of part `k` of a recording at `path`: `path` itself for 0,
/// else `STEM.k.EXT` beside it (`run.mcap` → `run.1.mcap`).
pub fn part_path(path: &Path, k: u32) -> PathBuf {
    if k == 0 {
        return path.to_path_buf();
    }
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!("{stem}.{k}.{}", ext.to_string_lossy()),
        None => format!("{stem}.{k}"),
    };
    path.with_file_name(name)
}

impl Recorder {
    /// Creates `path` (and later parts as needed) and starts the thread.
    /// The session message goes first into every part. Fails (naming the
    /// file) if the first file cannot be created or the bound is too small.
    pub fn start(
        path: &Path,
        options: RecordOptions,
        session: SessionMsg,
    ) -> Result<Recorder, ReplayError> {
        if options.max_bytes < MIN_BYTES {
            return Err(ReplayError::Options(format!(
                "the per-file bound must be at least {MIN_BYTES} bytes (got {})",
                options.max_bytes
            )));
        }
        if options.max_files == 0 {
            return Err(ReplayError::Options(
                "a recording needs at least one file".into(),
            ));
        }
        let first = Part::create(path, 0, &session, options.max_bytes)?;
        let (tx, rx) = mpsc::sync_channel(QUEUE);
        let dropped = Arc::new(AtomicU64::new(0));
        let base = path.to_path_buf();
        let thread = std::thread::Builder::new()
            .name("cogmap-recorder".into())
            .spawn(move || write_loop(rx, first, base, options, session))
            .map_err(|e| ReplayError::Io {
                path: path.to_path_buf(),
                message: format!("cannot start the recorder thread: {e}"),
            })?;
        Ok(Recorder {
            handle: Some(RecordHandle {
                tx,
                dropped: dropped.clone(),
            }),
            thread: Some(thread),
            dropped,
        })
    }

    /// A sending end.
    pub fn handle(&self) -> Option<RecordHandle> {
        self.handle.clone()
    }

    /// Writes what is queued and the summary, and joins the thread; later
    /// sends from handles still alive are dropped (and counted).
    pub fn finish(mut self) -> RecordStats {
        self.close()
    }

    fn close(&mut self) -> RecordStats {
        if let Some(handle) = self.handle.take() {
            // Behind whatever is queued; waits only for the thread to drain.
            let _ = handle.tx.send(Item::Close);
        }
        let mut stats = match self.thread.take().map(JoinHandle::join) {
            Some(Ok(stats)) => stats,
            Some(Err(_)) => RecordStats {
                error: Some("the recorder thread panicked".into()),
                ..RecordStats::default()
            },
            None => RecordStats::default(),
        };
        stats.dropped = self.dropped.load(Ordering::Relaxed);
        stats
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if self.thread.is_some() {
            let stats = self.close();
            if let Some(e) = stats.error {
                tracing::warn!(error = %e, "the recording ended with an error");
            }
        }
    }
}

/// A writer that counts the bytes that reach the file.
struct Counting {
    inner: BufWriter<File>,
    bytes: Arc<AtomicU64>,
}

impl Write for Counting {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.bytes.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl Seek for Counting {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        self.inner.seek(pos)
    }
}

/// One file being written.
struct Part {
    path: PathBuf,
    writer: mcap::Writer<Counting>,
    channels: BTreeMap<Topic, u16>,
    sequence: u32,
    /// What [`Counting`] has passed to the file so far.
    bytes: Arc<AtomicU64>,
    /// Bytes counted at the last check, and the estimate of what the open
    /// chunk holds beyond them.
    seen: u64,
    pending: u64,
}

fn mcap_error(path: &Path, e: impl std::fmt::Display) -> ReplayError {
    ReplayError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

impl Part {
    fn create(
        base: &Path,
        k: u32,
        session: &SessionMsg,
        max_bytes: u64,
    ) -> Result<Part, ReplayError> {
        let path = part_path(base, k);
        let file = File::create(&path).map_err(|e| mcap_error(&path, e))?;
        let bytes = Arc::new(AtomicU64::new(0));
        let counting = Counting {
            inner: BufWriter::new(file),
            bytes: bytes.clone(),
        };
        // Chunks small against the bound, so that the open chunk never
        // holds much of the file.
        let chunk = (max_bytes / 16).clamp(4 * 1024, 1024 * 1024);
        let mut writer = mcap::WriteOptions::new()
            .compression(None)
            .profile("")
            .library(format!("cogmap {}", env!("CARGO_PKG_VERSION")))
            .chunk_size(Some(chunk))
            .create(counting)
            .map_err(|e| mcap_error(&path, e))?;
        let mut channels = BTreeMap::new();
        for topic in Topic::ALL {
            let schema = writer
                .add_schema(
                    topic.schema_name(),
                    "jsonschema",
                    topic.json_schema().as_bytes(),
                )
                .map_err(|e| mcap_error(&path, e))?;
            let id = writer
                .add_channel(schema, topic.name(), "json", &BTreeMap::new())
                .map_err(|e| mcap_error(&path, e))?;
            channels.insert(topic, id);
        }
        let session = SessionMsg {
            part: k,
            ..session.clone()
        };
        let mut meta = BTreeMap::new();
        meta.insert("version".to_string(), session.version.clone());
        meta.insert("command".to_string(), session.command.clone());
        meta.insert("part".to_string(), k.to_string());
        meta.insert("explorer".to_string(), session.explorer.clone());
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "cogmap".into(),
                metadata: meta,
            })
            .map_err(|e| mcap_error(&path, e))?;
        let mut part = Part {
            path,
            writer,
            channels,
            sequence: 0,
            bytes,
            seen: 0,
            pending: 0,
        };
        let json = serde_json::to_vec(&session).map_err(|e| mcap_error(&part.path, e))?;
        part.write(Topic::Session, 0, &json, session.started_unix_ns)?;
        Ok(part)
    }

    /// The file's size if it were finished now (less the summary).
    fn estimate(&mut self) -> u64 {
        let bytes = self.bytes.load(Ordering::Relaxed);
        if bytes != self.seen {
            // A chunk went out: what it held is now counted.
            self.seen = bytes;
            self.pending = 0;
        }
        self.seen + self.pending
    }

    fn write(
        &mut self,
        topic: Topic,
        t_ns: u64,
        data: &[u8],
        start_unix_ns: u64,
    ) -> Result<(), ReplayError> {
        let channel_id = self.channels.get(&topic).copied().unwrap_or(0);
        let log_time = start_unix_ns.saturating_add(t_ns);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time,
            publish_time: log_time,
        };
        self.sequence = self.sequence.wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| mcap_error(&self.path, e))?;
        self.pending += data.len() as u64 + MESSAGE_OVERHEAD;
        Ok(())
    }

    fn finish(mut self) -> Result<u64, ReplayError> {
        self.writer
            .finish()
            .map_err(|e| mcap_error(&self.path, e))?;
        let mut sink = self.writer.into_inner();
        sink.flush().map_err(|e| mcap_error(&self.path, e))?;
        Ok(sink.bytes.load(Ordering::Relaxed))
    }
}

/// The thread's loop: encode, bound, write; finish the last part when the
/// queue closes.
fn write_loop(
    rx: Receiver<Item>,
    first: Part,
    base: PathBuf,
    options: RecordOptions,
    session: SessionMsg,
) -> RecordStats {
    let mut stats = RecordStats {
        files: vec![first.path.clone()],
        ..RecordStats::default()
    };
    let mut part = Some(first);
    let mut k = 0u32;
    let start = session.started_unix_ns;
    let limit = options.max_bytes.saturating_sub(SUMMARY_RESERVE);
    loop {
        // Polled, never a blocking `recv`: a sender then never has to wake
        // a parked thread (a futex call per message on the runtime's thread).
        let queued = match rx.try_recv() {
            Ok(Item::Message(q)) => q,
            Ok(Item::Close) | Err(TryRecvError::Disconnected) => break,
            Err(TryRecvError::Empty) => {
                std::thread::sleep(POLL);
                continue;
            }
        };
        let Some(current) = part.as_mut() else {
            stats.dropped_at_limit += 1;
            continue;
        };
        let data = match (queued.encode)() {
            Ok(d) => d,
            Err(e) => {
                tracing::warn!(topic = queued.topic.name(), error = %e, "a message could not be encoded; skipped");
                continue;
            }
        };
        let size = data.len() as u64 + MESSAGE_OVERHEAD;
        if current.estimate() + size > limit {
            // This part is full: finish it, then the next one or stop.
            if let Some(done) = part.take() {
                match done.finish() {
                    Ok(bytes) => stats.bytes += bytes,
                    Err(e) => {
                        stats.error.get_or_insert(e.to_string());
                    }
                }
            }
            if k + 1 >= options.max_files {
                tracing::warn!(
                    files = k + 1,
                    max_bytes = options.max_bytes,
                    "the recording reached its bound (--record-max-mb × --record-max-files); recording stopped, the run goes on"
                );
                stats.dropped_at_limit += 1;
                continue;
            }
            k += 1;
            match Part::create(&base, k, &session, options.max_bytes) {
                Ok(next) => {
                    stats.files.push(next.path.clone());
                    *stats
                        .messages
                        .entry(Topic::Session.name().to_string())
                        .or_insert(0) += 1;
                    part = Some(next);
                }
                Err(e) => {
                    tracing::warn!(error = %e, "the next recording file could not be created; recording stopped");
                    stats.error.get_or_insert(e.to_string());
                    stats.dropped_at_limit += 1;
                    continue;
                }
            }
        }
        let Some(current) = part.as_mut() else {
            continue;
        };
        match current.write(queued.topic, queued.t_ns, &data, start) {
            Ok(()) => {
                *stats
                    .messages
                    .entry(queued.topic.name().to_string())
                    .or_insert(0) += 1;
            }
            Err(e) => {
                tracing::warn!(error = %e, "writing the recording failed; recording stopped");
                stats.error.get_or_insert(e.to_string());
                part = None;
            }
        }
    }
    if let Some(done) = part.take() {
        match done.finish() {
            Ok(bytes) => stats.bytes += bytes,
            Err(e) => {
                stats.error.get_or_insert(e.to_string());
            }
        }
    }
    // The first part's session message was written before the thread started.
    *stats
        .messages
        .entry(Topic::Session.name().to_string())
        .or_insert(0) += 1;
    stats
}
