//! Persistence on every exit path (DESIGN §4, §8): when the daemon shuts
//! down or escalates, every registered [`PersistHook`] writes its state
//! under `state.dir`.
//!
//! Two things are persisted, each written atomically (temporary file then
//! rename) so a crash mid-write never leaves a torn file:
//! - `session.json`, a [`SessionRecord`] of the run (why it ended, how long
//!   it ran, restarts per actor, driver counters), by [`SessionHook`];
//! - `map.json`, the learned map ([`MapState`]: partitions, lines, D, visit
//!   counters). The map-update actor saves it through a [`FileMapStore`]
//!   after every change; [`MapHook`] writes the store's latest copy once
//!   more on shutdown and escalation. A restarted map-update actor resumes
//!   from the store's memory, a restarted daemon from the file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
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
    /// Another live daemon holds the state directory.
    #[error(
        "{path}: the state directory is in use by another cogmap (pid {pid}); \
         give each daemon its own state.dir"
    )]
    Locked {
        /// The lock file.
        path: PathBuf,
        /// The process holding it.
        pid: u32,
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
}

/// Something that writes state to the state directory on exit.
pub trait PersistHook: Send {
    /// A short name for logs.
    fn name(&self) -> &str;
    /// Writes the state under `dir` (which exists).
    fn persist(&mut self, dir: &Path, session: &SessionRecord) -> Result<(), PersistError>;
}

/// Writes `bytes` to `dir/name` atomically: a temporary file, then a rename.
pub fn write_atomically(dir: &Path, name: &str, bytes: &[u8]) -> Result<PathBuf, PersistError> {
    let path = dir.join(name);
    let tmp = dir.join(format!(".{name}.tmp"));
    std::fs::write(&tmp, bytes).map_err(|source| PersistError::Io {
        path: tmp.clone(),
        source,
    })?;
    std::fs::rename(&tmp, &path).map_err(|source| PersistError::Io {
        path: path.clone(),
        source,
    })?;
    Ok(path)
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

/// Exclusive use of a state directory by one daemon, released on drop.
///
/// Two daemons writing one `map.json` would interleave their maps, so a
/// daemon refuses a directory that a live process holds. The lock file
/// holds the owner's pid; a lock whose owner is gone (a crash, or the
/// `exit(70)` of an escalation, which skips destructors) is stale and taken
/// over. Liveness is read from `/proc`; where there is none, every lock
/// counts as stale and the directory is not protected.
#[derive(Debug)]
pub struct StateLock {
    path: PathBuf,
}

impl StateLock {
    /// Takes the lock of `dir`, creating the directory if needed.
    pub fn acquire(dir: &Path) -> Result<StateLock, PersistError> {
        use std::io::Write;
        std::fs::create_dir_all(dir).map_err(|source| PersistError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        let path = dir.join(LOCK_FILE);
        let io = |source| PersistError::Io {
            path: path.clone(),
            source,
        };
        // Two tries: the second after removing a stale lock.
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut file) => {
                    writeln!(file, "{}", std::process::id()).map_err(io)?;
                    return Ok(StateLock { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let holder = std::fs::read_to_string(&path)
                        .ok()
                        .and_then(|text| text.trim().parse::<u32>().ok());
                    match holder {
                        Some(pid) if process_is_alive(pid) => {
                            return Err(PersistError::Locked { path, pid })
                        }
                        _ => match std::fs::remove_file(&path) {
                            Ok(()) => {}
                            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                            Err(e) => return Err(io(e)),
                        },
                    }
                }
                Err(e) => return Err(io(e)),
            }
        }
        let pid = std::fs::read_to_string(&path)
            .ok()
            .and_then(|text| text.trim().parse::<u32>().ok())
            .unwrap_or(0);
        Err(PersistError::Locked { path, pid })
    }
}

impl Drop for StateLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

fn process_is_alive(pid: u32) -> bool {
    Path::new("/proc").join(pid.to_string()).exists()
}

/// The map file's name under `state.dir`.
pub const MAP_FILE: &str = "map.json";

/// The map store of a daemon: the latest map in memory (what a restarted
/// map-update actor resumes), saved to `dir/map.json` on every change.
#[derive(Debug)]
pub struct FileMapStore {
    /// `state.dir`.
    dir: PathBuf,
    /// The latest saved map (a std mutex: held only to copy, never across an await).
    latest: Mutex<Option<MapState>>,
}

impl FileMapStore {
    /// A store under `dir`. With `resume`, a `map.json` already there is
    /// loaded (a restarted daemon continues its map); a file that cannot be
    /// read or parsed is an error naming it. Without `resume` (batch runs)
    /// the map starts empty and the file is overwritten.
    pub fn open(dir: &Path, resume: bool) -> Result<Self, PersistError> {
        let path = dir.join(MAP_FILE);
        let latest = if resume && path.exists() {
            let text = std::fs::read_to_string(&path).map_err(|source| PersistError::Io {
                path: path.clone(),
                source,
            })?;
            let state = MapState::from_json(&text, &path.display().to_string()).map_err(|e| {
                PersistError::BadMap {
                    path: path.clone(),
                    message: e.to_string(),
                }
            })?;
            // Validate now, so a bad file stops the daemon at start rather
            // than making the map-update actor fail over and over.
            state.restore().map_err(|e| PersistError::BadMap {
                path: path.clone(),
                message: e.to_string(),
            })?;
            Some(state)
        } else {
            None
        };
        Ok(FileMapStore {
            dir: dir.to_path_buf(),
            latest: Mutex::new(latest),
        })
    }

    /// The latest saved map.
    pub fn latest(&self) -> Option<MapState> {
        self.latest.lock().ok().and_then(|g| g.clone())
    }

    fn write(&self, state: &MapState) -> Result<PathBuf, PersistError> {
        std::fs::create_dir_all(&self.dir).map_err(|source| PersistError::Io {
            path: self.dir.clone(),
            source,
        })?;
        write_atomically(&self.dir, MAP_FILE, state.to_json().as_bytes())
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
        self.write(state)
            .map(|_| ())
            .map_err(|e| MapUpdateError::Store(e.to_string()))
    }
}

/// The hook that writes the map store's latest map to `map.json` on exit.
#[derive(Debug)]
pub struct MapHook(pub Arc<FileMapStore>);

impl PersistHook for MapHook {
    fn name(&self) -> &str {
        "map"
    }

    fn persist(&mut self, _dir: &Path, _session: &SessionRecord) -> Result<(), PersistError> {
        match self.0.latest() {
            Some(state) => self.0.write(&state).map(|_| ()),
            None => Ok(()),
        }
    }
}

/// Creates `dir` and runs every hook; returns the first error after trying them all.
pub fn persist_all(
    dir: &Path,
    hooks: &mut [Box<dyn PersistHook>],
    session: &SessionRecord,
) -> Result<(), PersistError> {
    std::fs::create_dir_all(dir).map_err(|source| PersistError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut first_error = None;
    for hook in hooks.iter_mut() {
        match hook.persist(dir, session) {
            Ok(()) => tracing::info!(hook = hook.name(), dir = %dir.display(), "state persisted"),
            Err(e) => {
                tracing::error!(hook = hook.name(), error = %e, "persisting state failed");
                first_error.get_or_insert(e);
            }
        }
    }
    first_error.map_or(Ok(()), Err)
}

#[cfg(test)]
mod tests {

    #[test]
    fn one_daemon_per_state_directory_and_stale_locks_are_taken_over() {
        let dir = std::env::temp_dir().join(format!("cogmap-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let first = StateLock::acquire(&dir).expect("a free directory");
        match StateLock::acquire(&dir) {
            Err(PersistError::Locked { pid, .. }) => assert_eq!(pid, std::process::id()),
            other => panic!("a held directory must be refused, got {other:?}"),
        }
        drop(first);
        let again = StateLock::acquire(&dir).expect("released on drop");
        drop(again);
        assert!(!dir.join(LOCK_FILE).exists());
        // A lock left by a process that no longer exists (pids never reach u32::MAX).
        std::fs::write(dir.join(LOCK_FILE), format!("{}\n", u32::MAX)).expect("write");
        let taken = StateLock::acquire(&dir).expect("a stale lock is taken over");
        let text = std::fs::read_to_string(dir.join(LOCK_FILE)).expect("lock");
        assert_eq!(text.trim(), std::process::id().to_string());
        drop(taken);
        let _ = std::fs::remove_dir_all(&dir);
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
        };
        let mut hooks: Vec<Box<dyn PersistHook>> = vec![Box::new(SessionHook)];
        persist_all(&dir, &mut hooks, &session).expect("writes");
        let text = std::fs::read_to_string(dir.join("session.json")).expect("written");
        let v: serde_json::Value = serde_json::from_str(&text).expect("json");
        assert_eq!(v["reason"], "escalation");
        assert_eq!(v["actor_restarts"]["motion"], 3);
        assert_eq!(v["driver"]["stops"], 4);
        assert!(!dir.join(".session.json.tmp").exists());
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
        let store = FileMapStore::open(&dir, true).expect("no file yet: empty");
        assert_eq!(store.load().expect("loads"), None);
        let state = small_map();
        store.save(&state).expect("saves");
        assert_eq!(store.load().expect("loads"), Some(state.clone()));
        assert!(dir.join(MAP_FILE).exists());
        assert!(!dir.join(format!(".{MAP_FILE}.tmp")).exists());
        // A restarted daemon resumes the file; a batch run starts afresh.
        let resumed = FileMapStore::open(&dir, true).expect("opens");
        assert_eq!(resumed.latest(), Some(state.clone()));
        let fresh = FileMapStore::open(&dir, false).expect("opens");
        assert_eq!(fresh.latest(), None);
        // The exit hook writes the latest copy back.
        std::fs::remove_file(dir.join(MAP_FILE)).expect("removed");
        let session = SessionRecord {
            reason: EndReason::Shutdown,
            run_time_s: 1.0,
            actor_restarts: BTreeMap::new(),
            driver: DriverCounts::default(),
        };
        let mut hooks: Vec<Box<dyn PersistHook>> = vec![Box::new(MapHook(Arc::new(resumed)))];
        persist_all(&dir, &mut hooks, &session).expect("persists");
        let text = std::fs::read_to_string(dir.join(MAP_FILE)).expect("written");
        assert_eq!(MapState::from_json(&text, "map").expect("parses"), state);
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_corrupt_map_file_is_refused_naming_it() {
        let dir = temp_dir("map-corrupt");
        std::fs::create_dir_all(&dir).expect("dir");
        std::fs::write(dir.join(MAP_FILE), "[1, 2").expect("written");
        let err = FileMapStore::open(&dir, true).unwrap_err();
        assert!(matches!(err, PersistError::BadMap { .. }), "{err}");
        assert!(err.to_string().contains(MAP_FILE), "{err}");
        // Without resume the file is not read at all.
        assert!(FileMapStore::open(&dir, false).is_ok());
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
        };
        let err = persist_all(&file.join("sub"), &mut [], &session).unwrap_err();
        assert!(err.to_string().contains("sub"), "{err}");
        let _ = std::fs::remove_file(file);
    }
}
