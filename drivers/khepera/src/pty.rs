//! A pseudo-terminal to put the emulator on the other end of a real serial
//! device: the driver opens the slave path with tokio-serial (the same
//! serial stack as on hardware) while the [`KheperaEmulator`] serves the
//! master side.
//!
//! [`open_pty`] creates the pair, sets the line raw (no echo, no line
//! editing, no CR/LF translation: a serial line passes bytes as they are)
//! and returns the master as a non-blocking async byte stream on the tokio
//! reactor ([`PtyMaster`]) with the slave's path. The master keeps one slave
//! descriptor open, so the line stays up while the driver closes and
//! reopens the port (as a restarted driver actor does); dropping the master
//! hangs the line up, which the driver sees as a failed link.
//!
//! [`KheperaEmulator`]: super::KheperaEmulator

use std::io;
use std::os::fd::{AsFd, AsRawFd, OwnedFd};
use std::path::PathBuf;
use std::pin::Pin;
use std::task::{ready, Context, Poll};

use nix::fcntl::{fcntl, FcntlArg, OFlag};
use nix::sys::termios::{cfmakeraw, tcgetattr, tcsetattr, SetArg};
use tokio::io::unix::AsyncFd;
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};

/// The master side of a pseudo-terminal, as an async byte stream.
#[derive(Debug)]
pub struct PtyMaster {
    /// The non-blocking master descriptor on the tokio reactor.
    master: AsyncFd<OwnedFd>,
    /// Held open so that the line does not hang up while no driver has the
    /// slave open (a master read would fail with EIO in between).
    _slave: OwnedFd,
}

fn errno(e: nix::Error) -> io::Error {
    io::Error::from(e)
}

/// Creates a raw pseudo-terminal pair; returns the master stream and the
/// slave's device path (e.g. `/dev/pts/3`). Needs a tokio runtime with I/O
/// enabled (an error otherwise).
pub fn open_pty() -> io::Result<(PtyMaster, PathBuf)> {
    let pair = nix::pty::openpty(None, None).map_err(errno)?;
    for fd in [&pair.master, &pair.slave] {
        let mut termios = tcgetattr(fd.as_fd()).map_err(errno)?;
        cfmakeraw(&mut termios);
        tcsetattr(fd.as_fd(), SetArg::TCSANOW, &termios).map_err(errno)?;
    }
    let flags = fcntl(pair.master.as_raw_fd(), FcntlArg::F_GETFL).map_err(errno)?;
    let flags = OFlag::from_bits_truncate(flags) | OFlag::O_NONBLOCK;
    fcntl(pair.master.as_raw_fd(), FcntlArg::F_SETFL(flags)).map_err(errno)?;
    let path = nix::unistd::ttyname(pair.slave.as_fd()).map_err(errno)?;
    if tokio::runtime::Handle::try_current().is_err() {
        return Err(io::Error::other(
            "open_pty needs a tokio runtime with I/O enabled",
        ));
    }
    // SAFETY: the `OwnedFd` is a valid open descriptor that the `AsyncFd`
    // owns for its whole life; nothing else closes or replaces it.
    let master = unsafe { AsyncFd::register(pair.master) }.map_err(io::Error::from)?;
    Ok((
        PtyMaster {
            master,
            _slave: pair.slave,
        },
        path,
    ))
}

impl AsyncRead for PtyMaster {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        loop {
            let mut guard = ready!(self.master.poll_read_ready(cx))?;
            let unfilled = buf.initialize_unfilled();
            match guard
                .try_io(|fd| nix::unistd::read(fd.get_ref().as_raw_fd(), unfilled).map_err(errno))
            {
                Ok(Ok(n)) => {
                    buf.advance(n);
                    return Poll::Ready(Ok(()));
                }
                // Linux reports a hung-up line as EIO: that is the end of the stream.
                Ok(Err(e)) if e.raw_os_error() == Some(nix::libc::EIO) => {
                    return Poll::Ready(Ok(()))
                }
                Ok(Err(e)) => return Poll::Ready(Err(e)),
                Err(_would_block) => continue,
            }
        }
    }
}

impl AsyncWrite for PtyMaster {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        data: &[u8],
    ) -> Poll<io::Result<usize>> {
        loop {
            let mut guard = ready!(self.master.poll_write_ready(cx))?;
            match guard.try_io(|fd| nix::unistd::write(fd.get_ref(), data).map_err(errno)) {
                Ok(result) => return Poll::Ready(result),
                Err(_would_block) => continue,
            }
        }
    }

    fn poll_flush(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        // Writes go straight to the kernel: nothing is buffered here.
        Poll::Ready(Ok(()))
    }

    fn poll_shutdown(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Poll::Ready(Ok(()))
    }
}
