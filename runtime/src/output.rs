//! Writing a command's output without ever panicking: stdout text (a closed
//! pipe or a full disk is an error that says so, not a `println!` panic),
//! stderr messages (failures swallowed: there is nowhere left to report
//! them), and output files, which are checked BEFORE the work so a long
//! run does not end in "cannot write" (exit 2 then: fix the path).

use std::io::Write;
use std::path::Path;

use crate::error::CommandError;

/// Writes `text` to stdout and flushes it. A failure (EPIPE from `| head`,
/// ENOSPC from `>/dev/full`) is a runtime error naming stdout: the output
/// was lost, so the exit is non-zero, but nothing panics.
pub fn stdout(text: &str) -> Result<(), CommandError> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())
        .and_then(|()| out.flush())
        .map_err(|e| CommandError::Runtime(format!("cannot write to stdout: {e}")))
}

/// Writes one line to stderr; a failure is ignored (there is nowhere left
/// to report it, and it must never take the process down).
pub fn stderr_line(text: &str) {
    let mut err = std::io::stderr().lock();
    let _ = writeln!(err, "{text}").and_then(|()| err.flush());
}

/// Checks before the work that `path` can be written: its directory exists
/// and a file can be created there (or the existing file opened for
/// writing). Nothing is truncated; a probe file it had to create is removed.
/// Exit 2 with "cannot write FILE: …" otherwise.
pub fn check_writable(path: &Path, flag: &str) -> Result<(), CommandError> {
    let fail = |e: std::io::Error| {
        CommandError::Input(format!("{flag}: cannot write {}: {e}", path.display()))
    };
    if path.is_dir() {
        return Err(fail(std::io::Error::new(
            std::io::ErrorKind::IsADirectory,
            "is a directory",
        )));
    }
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(path);
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => std::fs::OpenOptions::new()
            .append(true)
            .open(path)
            .map(|_| ())
            .map_err(fail),
        Err(e) => Err(fail(e)),
    }
}

/// Writes an output file (after the work): "cannot write FILE: …", exit 1.
pub fn write_file(path: &Path, bytes: impl AsRef<[u8]>) -> Result<(), CommandError> {
    std::fs::write(path, bytes)
        .map_err(|e| CommandError::Runtime(format!("cannot write {}: {e}", path.display())))
}
