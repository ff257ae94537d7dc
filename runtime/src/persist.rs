//! Persistence on every exit path (docs/architecture.md §4, §8): when the daemon shuts
//! down or escalates, every registered [`PersistHook`] writes its state
//! under `state.dir`.
//!
//! Two things are persisted, each crash-safely ([`write_atomically`]: a
//! uniquely named temporary file created with `O_EXCL|O_NOFOLLOW`, mode
//! 0600, fsynced, renamed, the directory fsynced), so a crash mid-write
//! never leaves a torn file and a planted symlink never redirects a write:
//! - `map.json`, the learned map ([`MapState`]: partitions, lines, D, visit
//!   counters) with what it maps ([`MapIdentity`]: robot and frame). The
//!   map-update actor saves it through a [`FileMapStore`] after every
//!   change, written by a writer thread so a slow disk never slows the
//!   control loop; [`MapHook`] writes the store's latest copy once more on
//!   shutdown and escalation. A restarted map-update actor resumes from the
//!   store's memory, a restarted daemon from the file (refusing a map of
//!   another robot or frame);
//! - `session.json`, a [`SessionRecord`] of the run (why it ended, how long
//!   it ran, restarts per actor, driver counters, whether the robot's stop
//!   was confirmed and the map persisted), by [`SessionHook`].
//!
//! The directory itself: created 0700, refused if anything in it is a
//! symlink ([`prepare_state_dir`]), and held by one daemon at a time through
//! an advisory lock ([`StateLock`]).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use cogmap_actors::map::MapState;
use cogmap_actors::map_update::{MapStore, MapUpdateError};
use serde::Serialize;

use crate::driver_actor::DriverCounts;

/// Why persisting failed.
#[derive(Debug, thiserror::Error)]
pub enum PersistError {
    /// A file or directory could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A persisted map that cannot be resumed.
    #[error("{path}: {message}")]
    BadMap {
        /// The map file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// Another live process holds the state directory's lock.
    #[error(
        "{path}: the state directory is in use by another cogmap{}; \
         give each daemon its own state.dir",
        pid.map(|p| format!(" (pid {p})")).unwrap_or_default()
    )]
    Locked {
        /// The lock file.
        path: PathBuf,
        /// The holder's pid, as it wrote it into the file.
        pid: Option<u32>,
    },
    /// A symlink inside the state directory.
    #[error(
        "{path}: a symlink in the state directory; refusing to use it \
         (remove it: cogmap writes only regular files there)"
    )]
    Symlink {
        /// The symlink.
        path: PathBuf,
    },
    /// `state.dir` exists and is not a directory.
    #[error("{path}: exists and is not a directory (state.dir)")]
    NotADirectory {
        /// The path.
        path: PathBuf,
    },
    /// `map.json` was learned by another robot or in another frame.
    #[error(
        "{path}: this map was learned by {stored}, but this run is {current}; \
         the map is left untouched (use another state.dir, or `cogmap run --fresh` \
         to start a new map, keeping the old one as a backup)"
    )]
    Mismatch {
        /// The map file.
        path: PathBuf,
        /// What the file records.
        stored: MapIdentity,
        /// What this run is.
        current: MapIdentity,
    },
    /// The state could not be serialised.
    #[error("{what}: {source}")]
    Encode {
        /// What was being written.
        what: String,
        /// The encoder's error.
        #[source]
        source: serde_json::Error,
    },
}

/// Why the run ended, as written to the state directory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum EndReason {
    /// Graceful shutdown (signal or end of a batch run).
    Shutdown,
    /// The restart budget was spent.
    Escalation,
}

/// What the runtime knows about the run when it ends.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionRecord {
    /// Why the run ended.
    pub reason: EndReason,
    /// Run time, seconds (simulated time in a paused-time run).
    pub run_time_s: f64,
    /// Restarts per actor.
    pub actor_restarts: BTreeMap<String, u32>,
    /// What the driver executed.
    pub driver: DriverCounts,
    /// Whether the driver confirmed the final stop of the robot.
    pub robot_stopped: bool,
    /// Failures of the hooks that ran before this record was written (the
    /// map's, which runs first): empty when everything before it was persisted.
    pub persist_errors: Vec<String>,
}

/// Something that writes state to the state directory on exit.
pub trait PersistHook: Send {
    /// A short name for logs.
    fn name(&self) -> &str;
    /// Writes the state under `dir` (which exists).
    fn persist(&mut self, dir: &Path, session: &SessionRecord) -> Result<(), PersistError>;
}

/// Distinguishes the temporary files of one process's writes.
static TMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Writes `bytes` to `dir/name` crash-safely: a temporary file with a
/// unique name, created exclusively without following symlinks (a symlink
/// planted at a predictable name cannot redirect the write), mode 0600,
/// fsynced; renamed over `name`; then the directory fsynced so the rename
/// itself survives a power cut. On failure the temporary file is removed.
pub fn write_atomically(dir: &Path, name: &str, bytes: &[u8]) -> Result<PathBuf, PersistError> {
    use std::io::Write;
    use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
    let path = dir.join(name);
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    let tmp = dir.join(format!(
        ".{name}.{}.{}.{nanos:x}.tmp",
        std::process::id(),
        TMP_COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| PersistError::Io { path, source }
    };
    let written = (|| {
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .custom_flags(libc_flags::O_NOFOLLOW | libc_flags::O_CLOEXEC)
            .open(&tmp)?;
        // The umask may have taken bits away but never adds any: make it exactly 0600.
        file.set_permissions(std::fs::Permissions::from_mode(0o600))?;
        file.write_all(bytes)?;
        file.sync_all()
    })();
    if let Err(source) = written {
        // `create_new` failing means nothing of ours is there to remove.
        if source.kind() != std::io::ErrorKind::AlreadyExists {
            let _ = std::fs::remove_file(&tmp);
        }
        return Err(io(&tmp)(source));
    }
    if let Err(source) = std::fs::rename(&tmp, &path) {
        let _ = std::fs::remove_file(&tmp);
        return Err(io(&path)(source));
    }
    sync_dir(dir)?;
    Ok(path)
}

/// The open(2) flags `write_atomically` needs beyond `create_new`.
mod libc_flags {
    /// Refuse to open a symlink (Linux value).
    pub const O_NOFOLLOW: i32 = nix::fcntl::OFlag::O_NOFOLLOW.bits();
    /// Do not leak the descriptor into child processes.
    pub const O_CLOEXEC: i32 = nix::fcntl::OFlag::O_CLOEXEC.bits();
}

/// fsyncs a directory, so a rename or a new entry in it is durable.
fn sync_dir(dir: &Path) -> Result<(), PersistError> {
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(|source| PersistError::Io {
            path: dir.to_path_buf(),
            source,
        })
}

/// Creates the state directory if needed (mode 0700 whatever the umask:
/// the map describes the robot's surroundings) and checks what the daemon
/// will rely on: it is a directory, and nothing in it is a symlink (a
/// symlink there could send the map or the lock elsewhere). The same
/// checks back `cogmap check-config`.
pub fn prepare_state_dir(dir: &Path) -> Result<(), PersistError> {
    check_state_dir(dir)?;
    if !dir.exists() {
        use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o700)
            .create(dir)
            .and_then(|()| std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o700)))
            .map_err(|source| PersistError::Io {
                path: dir.to_path_buf(),
                source,
            })?;
    }
    Ok(())
}

/// The checks of [`prepare_state_dir`] without creating anything: `dir`
/// is missing (it will be created) or a directory holding no symlink.
pub fn check_state_dir(dir: &Path) -> Result<(), PersistError> {
    let io = |source| PersistError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let meta = match std::fs::metadata(dir) {
        Ok(meta) => meta,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io(e)),
    };
    if !meta.is_dir() {
        return Err(PersistError::NotADirectory {
            path: dir.to_path_buf(),
        });
    }
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let entry = entry.map_err(io)?;
        if entry.file_type().map_err(io)?.is_symlink() {
            return Err(PersistError::Symlink { path: entry.path() });
        }
    }
    Ok(())
}

/// The hook that writes `session.json`.
#[derive(Debug, Default)]
pub struct SessionHook;

impl PersistHook for SessionHook {
    fn name(&self) -> &str {
        "session"
    }

    fn persist(&mut self, dir: &Path, session: &SessionRecord) -> Result<(), PersistError> {
        let json = serde_json::to_vec_pretty(session).map_err(|source| PersistError::Encode {
            what: "session record".into(),
            source,
        })?;
        write_atomically(dir, "session.json", &json)?;
        Ok(())
    }
}

/// The lock file's name under `state.dir`.
pub const LOCK_FILE: &str = "lock";

/// Exclusive use of a state directory by one daemon, for the life of the value.
///
/// Two daemons writing one `map.json` would interleave their maps, so a
/// daemon takes an OS advisory lock (`flock`, exclusive, non-blocking) on
/// `dir/lock` and holds it while it lives. The kernel releases it on any
/// death (a crash, `kill -9`, the `exit(70)` of an escalation), so there
/// are no stale locks and no pid liveness guessing: what the file holds is
/// only the holder's pid for the error message, and a file someone wrote
/// by hand (`echo 1 > lock`) does not block a start. The file is never
/// removed: unlinking it while another process waits to open it would give
/// the two of them different files, each "locked".
#[derive(Debug)]
pub struct StateLock {
    /// The locked file; the lock goes with it.
    _file: nix::fcntl::Flock<std::fs::File>,
}

/// The pid the lock's holder wrote, for the message only. A holder that
/// has just taken the lock may not have written it yet (the file still
/// holds a former holder's pid, or nothing): the text is read again for a
/// moment and the one it changes to is taken.
fn holder_pid(mut file: std::fs::File) -> Option<u32> {
    use std::io::{Read, Seek};
    let mut read = || {
        let mut text = String::new();
        file.rewind().ok()?;
        file.read_to_string(&mut text).ok()?;
        Some(text)
    };
    let first = read();
    let mut text = first.clone();
    for _ in 0..10 {
        std::thread::sleep(std::time::Duration::from_millis(10));
        let now = read();
        if now != first && now.as_deref().is_some_and(|t| t.ends_with('\n')) {
            text = now;
            break;
        }
    }
    text.and_then(|t| t.trim().parse::<u32>().ok())
}

impl StateLock {
    /// Takes the lock of `dir`, creating the directory (0700) if needed.
    pub fn acquire(dir: &Path) -> Result<StateLock, PersistError> {
        use std::io::{Seek, Write};
        use std::os::unix::fs::{OpenOptionsExt, PermissionsExt};
        prepare_state_dir(dir)?;
        let path = dir.join(LOCK_FILE);
        let io = |source| PersistError::Io {
            path: path.clone(),
            source,
        };
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .custom_flags(libc_flags::O_NOFOLLOW | libc_flags::O_CLOEXEC)
            .open(&path)
            .map_err(io)?;
        let mut file =
            match nix::fcntl::Flock::lock(file, nix::fcntl::FlockArg::LockExclusiveNonblock) {
                Ok(locked) => locked,
                Err((file, nix::errno::Errno::EWOULDBLOCK)) => {
                    let pid = holder_pid(file);
                    return Err(PersistError::Locked { path, pid });
                }
                Err((_, errno)) => return Err(io(std::io::Error::from(errno))),
            };
        file.set_permissions(std::fs::Permissions::from_mode(0o600))
            .map_err(io)?;
        file.set_len(0).map_err(io)?;
        file.rewind().map_err(io)?;
        writeln!(*file, "{}", std::process::id()).map_err(io)?;
        Ok(StateLock { _file: file })
    }
}

/// The map file's name under `state.dir`.
pub const MAP_FILE: &str = "map.json";

/// What a map maps: the robot that learned it and the frame it was
/// learned in (the world's name in the simulator, `state.site` for a real
/// robot). Recorded in `map.json` beside the map; a daemon refuses to
/// resume a map of another robot or another frame.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct MapIdentity {
    /// The robot model's name.
    pub robot: String,
    /// The world name (simulator) or the site name (real robot).
    pub frame: String,
}

impl std::fmt::Display for MapIdentity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "robot {:?} in frame {:?}", self.robot, self.frame)
    }
}

/// The keys `map.json` has beyond the [`MapState`] fields.
const IDENTITY_KEYS: [&str; 2] = ["robot", "frame"];

/// `map.json`'s text: the map's fields and its identity's, in one object.
pub fn map_json(state: &MapState, identity: &MapIdentity) -> String {
    let mut value = serde_json::to_value(state).unwrap_or(serde_json::Value::Null);
    if let serde_json::Value::Object(fields) = &mut value {
        fields.insert("robot".into(), identity.robot.clone().into());
        fields.insert("frame".into(), identity.frame.clone().into());
    }
    serde_json::to_string_pretty(&value).unwrap_or_else(|_| state.to_json())
}

/// Parses `map.json` text (`origin` names it in errors): the map, and its
/// identity if recorded (maps written before cogmap recorded one have none).
pub fn parse_map_json(
    text: &str,
    origin: &Path,
) -> Result<(MapState, Option<MapIdentity>), PersistError> {
    let bad = |message: String| PersistError::BadMap {
        path: origin.to_path_buf(),
        message,
    };
    let mut value: serde_json::Value = serde_json::from_str(text)
        .map_err(|e| bad(format!("line {} column {}: {e}", e.line(), e.column())))?;
    let mut identity = None;
    if let serde_json::Value::Object(fields) = &mut value {
        let robot = fields.remove(IDENTITY_KEYS[0]);
        let frame = fields.remove(IDENTITY_KEYS[1]);
        identity = match (robot, frame) {
            (None, None) => None,
            (Some(serde_json::Value::String(robot)), Some(serde_json::Value::String(frame))) => {
                Some(MapIdentity { robot, frame })
            }
            _ => {
                return Err(bad(
                    "\"robot\" and \"frame\" must both be strings, or both absent".into(),
                ))
            }
        };
    }
    // Back to text so the map's own parser reports positions and refuses unknown fields.
    let rest = serde_json::to_string(&value).map_err(|e| bad(e.to_string()))?;
    let state = MapState::from_json(&rest, &origin.display().to_string())
        .map_err(|e| bad(e.to_string()))?;
    Ok((state, identity))
}

/// Reads and parses a `map.json` file (see [`parse_map_json`]).
pub fn read_map_file(path: &Path) -> Result<(MapState, Option<MapIdentity>), PersistError> {
    let text = std::fs::read_to_string(path).map_err(|source| PersistError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_map_json(&text, path)
}

/// How a store treats a `map.json` it finds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapStart {
    /// Continue it (the daemon); one of another robot or frame is refused.
    Resume,
    /// Start empty; the old file is first kept as a backup
    /// (`map.json.<unix seconds>.bak`), never deleted (`cogmap run --fresh`,
    /// and batch runs, which start empty so a seed always gives the same run).
    Fresh,
}

/// Moves `dir/map.json` (if any) aside to a backup name that exists nowhere
/// yet; returns the backup's path.
pub fn back_up_map(dir: &Path) -> Result<Option<PathBuf>, PersistError> {
    let path = dir.join(MAP_FILE);
    if std::fs::symlink_metadata(&path).is_err() {
        return Ok(None);
    }
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    for n in 0..1000 {
        let name = if n == 0 {
            format!("{MAP_FILE}.{secs}.bak")
        } else {
            format!("{MAP_FILE}.{secs}.{n}.bak")
        };
        let backup = dir.join(name);
        // A hard link never replaces an existing file (unlike a rename).
        match std::fs::hard_link(&path, &backup) {
            Ok(()) => {
                std::fs::remove_file(&path).map_err(|source| PersistError::Io {
                    path: path.clone(),
                    source,
                })?;
                sync_dir(dir)?;
                return Ok(Some(backup));
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(source) => {
                return Err(PersistError::Io {
                    path: backup,
                    source,
                })
            }
        }
    }
    Err(PersistError::Io {
        path: dir.join(format!("{MAP_FILE}.{secs}.bak")),
        source: std::io::Error::new(std::io::ErrorKind::AlreadyExists, "no free backup name"),
    })
}

/// The environment variable that delays every background map write by
/// this many milliseconds (fault injection: a slow disk).
pub const SAVE_DELAY_ENV: &str = "COGMAP_INJECT_SAVE_DELAY_MS";

/// What the map writer thread shares with the store.
#[derive(Debug, Default)]
struct WriterSlot {
    /// The newest map not yet written (older unwritten ones are dropped: only the latest matters).
    pending: Option<MapState>,
    /// A write is under way.
    busy: bool,
    /// The store is gone: write what is pending, then end.
    closed: bool,
    /// The last write's failure, reported by the next save.
    error: Option<String>,
    /// Background writes that failed.
    failures: u64,
}

#[derive(Debug, Default)]
struct Writer {
    slot: Mutex<WriterSlot>,
    wake: std::sync::Condvar,
}

/// The map store of a daemon: the latest map in memory (what a restarted
/// map-update actor resumes), written to `dir/map.json` after every change
/// by a writer thread, so a slow disk never holds up the control loop; the
/// writer coalesces (a save that comes while a write runs replaces the
/// one waiting). A failed background write is reported by the next save.
#[derive(Debug)]
pub struct FileMapStore {
    /// `state.dir`.
    dir: PathBuf,
    /// What the map maps, written with it.
    identity: MapIdentity,
    /// The latest saved map (a std mutex: held only to copy, never across an await).
    latest: Mutex<Option<MapState>>,
    /// The writer thread's inbox; `None` if it could not be started (writes are then synchronous).
    writer: Option<Arc<Writer>>,
}

impl FileMapStore {
    /// A store under `dir` (which [`prepare_state_dir`] has checked) for a
    /// map of `identity`. With [`MapStart::Resume`], a `map.json` already
    /// there is loaded: one that cannot be read or parsed, or that records
    /// another robot or frame, is an error naming it (and is left as it
    /// is); one without an identity (written by an older cogmap) is
    /// accepted with a warning and gets this identity on its next save.
    /// With [`MapStart::Fresh`] the map starts empty and an old file is
    /// first moved to a backup.
    pub fn open(dir: &Path, start: MapStart, identity: MapIdentity) -> Result<Self, PersistError> {
        let path = dir.join(MAP_FILE);
        let latest = match start {
            MapStart::Resume if path.exists() => {
                let (state, stored) = read_map_file(&path)?;
                match stored {
                    Some(stored) if stored != identity => {
                        return Err(PersistError::Mismatch {
                            path,
                            stored,
                            current: identity,
                        })
                    }
                    Some(_) => {}
                    None => tracing::warn!(
                        path = %path.display(),
                        %identity,
                        "map.json records no robot and frame (written by an older cogmap); \
                         resuming it as this robot's map"
                    ),
                }
                // Validate now, so a bad file stops the daemon at start rather
                // than making the map-update actor fail over and over.
                state.restore().map_err(|e| PersistError::BadMap {
                    path: path.clone(),
                    message: e.to_string(),
                })?;
                Some(state)
            }
            MapStart::Resume => None,
            MapStart::Fresh => {
                if let Some(backup) = back_up_map(dir)? {
                    tracing::info!(backup = %backup.display(), "starting a fresh map; the old one is kept");
                }
                None
            }
        };
        let delay = std::env::var(SAVE_DELAY_ENV)
            .ok()
            .and_then(|v| v.trim().parse::<u64>().ok())
            .map(std::time::Duration::from_millis);
        let writer = Arc::new(Writer::default());
        let thread = {
            let writer = writer.clone();
            let dir = dir.to_path_buf();
            let identity = identity.clone();
            std::thread::Builder::new()
                .name("cogmap-map-writer".into())
                .spawn(move || write_loop(&writer, &dir, &identity, delay))
        };
        let writer = match thread {
            Ok(_) => Some(writer),
            Err(e) => {
                tracing::warn!(error = %e, "no map writer thread; saving on the caller's thread");
                None
            }
        };
        Ok(FileMapStore {
            dir: dir.to_path_buf(),
            identity,
            latest: Mutex::new(latest),
            writer,
        })
    }

    /// The latest saved map.
    pub fn latest(&self) -> Option<MapState> {
        self.latest.lock().ok().and_then(|g| g.clone())
    }

    /// Background writes that failed so far.
    pub fn failed_writes(&self) -> u64 {
        self.writer
            .as_ref()
            .and_then(|w| w.slot.lock().ok().map(|s| s.failures))
            .unwrap_or(0)
    }

    /// Waits until the writer thread has written every saved map.
    pub fn flush(&self) {
        self.quiesce(false);
    }

    /// Writes the latest map now, on the caller's thread (the exit path):
    /// the write waiting in the writer thread is dropped (this one
    /// supersedes it) and the one under way awaited, so no older map lands after.
    pub fn write_latest(&self) -> Result<(), PersistError> {
        self.quiesce(true);
        match self.latest() {
            Some(state) => self.write(&state).map(|_| ()),
            None => Ok(()),
        }
    }

    fn quiesce(&self, drop_pending: bool) {
        if let Some(writer) = &self.writer {
            if let Ok(mut slot) = writer.slot.lock() {
                if drop_pending {
                    slot.pending = None;
                }
                while slot.pending.is_some() || slot.busy {
                    match writer.wake.wait(slot) {
                        Ok(s) => slot = s,
                        Err(_) => return,
                    }
                }
            }
        }
    }

    fn write(&self, state: &MapState) -> Result<PathBuf, PersistError> {
        write_map(&self.dir, state, &self.identity)
    }
}

fn write_map(
    dir: &Path,
    state: &MapState,
    identity: &MapIdentity,
) -> Result<PathBuf, PersistError> {
    write_atomically(dir, MAP_FILE, map_json(state, identity).as_bytes())
}

/// The writer thread: writes the newest pending map until the store is dropped.
fn write_loop(
    writer: &Writer,
    dir: &Path,
    identity: &MapIdentity,
    delay: Option<std::time::Duration>,
) {
    loop {
        let state = {
            let Ok(mut slot) = writer.slot.lock() else {
                return;
            };
            loop {
                if let Some(state) = slot.pending.take() {
                    slot.busy = true;
                    break state;
                }
                if slot.closed {
                    return;
                }
                slot = match writer.wake.wait(slot) {
                    Ok(s) => s,
                    Err(_) => return,
                };
            }
        };
        if let Some(delay) = delay {
            std::thread::sleep(delay);
        }
        let result = write_map(dir, &state, identity);
        let Ok(mut slot) = writer.slot.lock() else {
            return;
        };
        slot.busy = false;
        if let Err(e) = result {
            tracing::error!(error = %e, "saving the map failed");
            slot.failures += 1;
            slot.error = Some(e.to_string());
        }
        writer.wake.notify_all();
    }
}

impl Drop for FileMapStore {
    fn drop(&mut self) {
        if let Some(writer) = &self.writer {
            if let Ok(mut slot) = writer.slot.lock() {
                slot.closed = true;
            }
            writer.wake.notify_all();
        }
    }
}

impl MapStore for FileMapStore {
    fn load(&self) -> Result<Option<MapState>, MapUpdateError> {
        Ok(self.latest())
    }

    fn save(&self, state: &MapState) -> Result<(), MapUpdateError> {
        if let Ok(mut latest) = self.latest.lock() {
            *latest = Some(state.clone());
        }
        let Some(writer) = &self.writer else {
            return self
                .write(state)
                .map(|_| ())
                .map_err(|e| MapUpdateError::Store(e.to_string()));
        };
        let mut slot = writer
            .slot
            .lock()
            .map_err(|_| MapUpdateError::Store("the map writer failed".into()))?;
        slot.pending = Some(state.clone());
        let error = slot.error.take();
        drop(slot);
        writer.wake.notify_one();
        match error {
            Some(e) => Err(MapUpdateError::Store(e)),
            None => Ok(()),
        }
    }
}

/// The hook that writes the map store's latest map to `map.json` on exit
/// (after the writer thread is done, so no older map lands after it).
#[derive(Debug)]
pub struct MapHook(pub Arc<FileMapStore>);

impl PersistHook for MapHook {
    fn name(&self) -> &str {
        "map"
    }

    fn persist(&mut self, _dir: &Path, _session: &SessionRecord) -> Result<(), PersistError> {
        self.0.write_latest()
    }
}

/// Creates `dir` (0700) and runs every hook in order; each sees the
/// failures of those before it in `session.persist_errors`. Returns the
/// first error after trying them all.
pub fn persist_all(
    dir: &Path,
    hooks: &mut [Box<dyn PersistHook>],
    session: &SessionRecord,
) -> Result<(), PersistError> {
    {
        use std::os::unix::fs::DirBuilderExt;
        std::fs::DirBuilder::new()
            .recursive(true)
            .mode(0o700)
            .create(dir)
            .map_err(|source| PersistError::Io {
                path: dir.to_path_buf(),
                source,
            })?;
    }
    let mut session = session.clone();
    let mut first_error = None;
    for hook in hooks.iter_mut() {
        match hook.persist(dir, &session) {
            Ok(()) => tracing::info!(hook = hook.name(), dir = %dir.display(), "state persisted"),
            Err(e) => {
                tracing::error!(hook = hook.name(), error = %e, "persisting state failed");
                session.persist_errors.push(format!("{}: {e}", hook.name()));
                first_error.get_or_insert(e);
            }
        }
    }
    first_error.map_or(Ok(()), Err)
}

#[cfg(test)]
mod tests {

    #[test]
    fn one_daemon_per_state_directory_and_a_pid_in_the_file_does_not_block() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("cogmap-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let first = StateLock::acquire(&dir).expect("a free directory");
        let mode = |p: &Path| std::fs::metadata(p).expect("exists").permissions().mode() & 0o777;
        assert_eq!(mode(&dir), 0o700);
        assert_eq!(mode(&dir.join(LOCK_FILE)), 0o600);
        match StateLock::acquire(&dir) {
            Err(PersistError::Locked { pid, .. }) => assert_eq!(pid, Some(std::process::id())),
            other => panic!("a held directory must be refused, got {other:?}"),
        }
        drop(first);
        let again = StateLock::acquire(&dir).expect("released on drop");
        drop(again);
        // Any pid written by hand (a reused one: 1 is always alive) is only text.
        std::fs::write(dir.join(LOCK_FILE), "1\n").expect("write");
        let taken = StateLock::acquire(&dir).expect("no pid guessing");
        let text = std::fs::read_to_string(dir.join(LOCK_FILE)).expect("lock");
        assert_eq!(text.trim(), std::process::id().to_string());
        drop(taken);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_symlink_in_the_state_dir_is_refused_and_writes_never_follow_one() {
        let dir = temp_dir("symlink");
        std::fs::create_dir_all(&dir).expect("dir");
        let victim = dir.with_extension("victim");
        std::fs::write(&victim, "precious").expect("victim");
        std::os::unix::fs::symlink(&victim, dir.join(".map.json.tmp")).expect("symlink");
        match prepare_state_dir(&dir) {
            Err(PersistError::Symlink { path }) => assert_eq!(path, dir.join(".map.json.tmp")),
            other => panic!("expected a symlink refusal, got {other:?}"),
        }
        // Even past the check, a write goes to a fresh file of its own.
        write_atomically(&dir, "map.json", b"{}").expect("writes");
        assert_eq!(
            std::fs::read_to_string(&victim).expect("victim"),
            "precious"
        );
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_file(&victim);
    }

    use super::*;

    fn temp_dir(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("cogmap-persist-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn session_record_is_written_as_json() {
        let dir = temp_dir("session").join("nested");
        let session = SessionRecord {
            reason: EndReason::Escalation,
            run_time_s: 12.5,
            actor_restarts: BTreeMap::from([("motion".to_string(), 3)]),
            driver: DriverCounts {
                stops: 4,
                ..DriverCounts::default()
            },
            robot_stopped: true,
            persist_errors: vec![],
        };
        let mut hooks: Vec<Box<dyn PersistHook>> = vec![Box::new(SessionHook)];
        persist_all(&dir, &mut hooks, &session).expect("writes");
        let text = std::fs::read_to_string(dir.join("session.json")).expect("written");
        let v: serde_json::Value = serde_json::from_str(&text).expect("json");
        assert_eq!(v["reason"], "escalation");
        assert_eq!(v["actor_restarts"]["motion"], 3);
        assert_eq!(v["driver"]["stops"], 4);
        assert_eq!(v["robot_stopped"], true);
        let names: Vec<String> = std::fs::read_dir(&dir)
            .expect("dir")
            .map(|e| e.expect("entry").file_name().to_string_lossy().to_string())
            .collect();
        assert_eq!(names, ["session.json"], "no temporary file left");
        let _ = std::fs::remove_dir_all(dir.parent().expect("parent"));
    }

    fn small_map() -> MapState {
        use cogmap_actors::map::{BoundaryKind, PartitionParams, Partitioning, RectilinearPolygon};
        let mut p = Partitioning::new(PartitionParams::default());
        let room = RectilinearPolygon::from_rect(&cogmap_config::Rect::from([0.0, 0.0, 1.0, 0.5]));
        p.insert_obstacle(&room, BoundaryKind::Enclosure)
            .expect("inserts");
        MapState::capture(&p, &[])
    }

    #[test]
    fn the_map_store_saves_atomically_and_a_reopened_store_resumes_it() {
        let dir = temp_dir("map-store");
        std::fs::create_dir_all(&dir).expect("dir");
        let store = FileMapStore::open(&dir, MapStart::Resume, lab()).expect("no file yet: empty");
        assert_eq!(store.load().expect("loads"), None);
        let state = small_map();
        store.save(&state).expect("saves");
        store.flush();
        assert_eq!(store.load().expect("loads"), Some(state.clone()));
        let (on_disk, identity) = read_map_file(&dir.join(MAP_FILE)).expect("written");
        assert_eq!((on_disk, identity), (state.clone(), Some(lab())));
        // A restarted daemon resumes the file.
        let resumed = FileMapStore::open(&dir, MapStart::Resume, lab()).expect("opens");
        assert_eq!(resumed.latest(), Some(state.clone()));
        // Another robot's or frame's map is refused and left as it is.
        let bytes = std::fs::read(dir.join(MAP_FILE)).expect("map");
        let office = MapIdentity {
            robot: "nomad200".into(),
            frame: "office".into(),
        };
        let err = FileMapStore::open(&dir, MapStart::Resume, office).unwrap_err();
        assert!(matches!(err, PersistError::Mismatch { .. }), "{err}");
        let text = err.to_string();
        assert!(
            text.contains("khepera") && text.contains("nomad200") && text.contains("office"),
            "{text}"
        );
        assert_eq!(std::fs::read(dir.join(MAP_FILE)).expect("map"), bytes);
        // Starting afresh keeps the old map as a backup.
        let fresh = FileMapStore::open(&dir, MapStart::Fresh, lab()).expect("opens");
        assert_eq!(fresh.latest(), None);
        assert!(!dir.join(MAP_FILE).exists());
        let backups: Vec<PathBuf> = std::fs::read_dir(&dir)
            .expect("dir")
            .map(|e| e.expect("entry").path())
            .filter(|p| p.to_string_lossy().ends_with(".bak"))
            .collect();
        assert_eq!(backups.len(), 1, "{backups:?}");
        assert_eq!(std::fs::read(&backups[0]).expect("backup"), bytes);
        // The exit hook writes the latest copy back.
        let session = SessionRecord {
            reason: EndReason::Shutdown,
            run_time_s: 1.0,
            actor_restarts: BTreeMap::new(),
            driver: DriverCounts::default(),
            robot_stopped: true,
            persist_errors: vec![],
        };
        let mut hooks: Vec<Box<dyn PersistHook>> = vec![Box::new(MapHook(Arc::new(resumed)))];
        persist_all(&dir, &mut hooks, &session).expect("persists");
        let (written, _) = read_map_file(&dir.join(MAP_FILE)).expect("written");
        assert_eq!(written, state);
        let _ = std::fs::remove_dir_all(dir);
    }

    fn lab() -> MapIdentity {
        MapIdentity {
            robot: "khepera".into(),
            frame: "lab".into(),
        }
    }

    #[test]
    fn a_corrupt_map_file_is_refused_naming_it() {
        let dir = temp_dir("map-corrupt");
        std::fs::create_dir_all(&dir).expect("dir");
        std::fs::write(dir.join(MAP_FILE), "[1, 2").expect("written");
        let err = FileMapStore::open(&dir, MapStart::Resume, lab()).unwrap_err();
        assert!(matches!(err, PersistError::BadMap { .. }), "{err}");
        assert!(err.to_string().contains(MAP_FILE), "{err}");
        assert_eq!(
            std::fs::read_to_string(dir.join(MAP_FILE)).expect("kept"),
            "[1, 2"
        );
        // A map without an identity (an older cogmap's) is accepted.
        std::fs::write(dir.join(MAP_FILE), small_map().to_json()).expect("written");
        let old = FileMapStore::open(&dir, MapStart::Resume, lab()).expect("accepted");
        assert_eq!(old.latest(), Some(small_map()));
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn an_unwritable_dir_is_an_error_naming_it() {
        let file = temp_dir("blocker");
        std::fs::write(&file, b"not a directory").expect("writes");
        let session = SessionRecord {
            reason: EndReason::Shutdown,
            run_time_s: 0.0,
            actor_restarts: BTreeMap::new(),
            driver: DriverCounts::default(),
            robot_stopped: true,
            persist_errors: vec![],
        };
        let err = persist_all(&file.join("sub"), &mut [], &session).unwrap_err();
        assert!(err.to_string().contains("sub"), "{err}");
        let _ = std::fs::remove_file(file);
    }
}
