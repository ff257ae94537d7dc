//! Persistence on every exit path (DESIGN §4, §8): when the daemon shuts
//! down or escalates, every registered [`PersistHook`] writes its state
//! under `state.dir`.
//!
//! The map-update actor (a later issue) registers a hook for the map
//! (partitions, lines, D, visit counters). Today the runtime persists what
//! exists: a [`SessionRecord`] of the run (why it ended, how long it ran,
//! restarts per actor, driver counters), written atomically (temporary file
//! then rename) so a crash mid-write never leaves a torn file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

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
