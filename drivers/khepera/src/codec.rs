//! The line codec of the Khepera link, for `tokio_util::codec::Framed`.
//!
//! Decoding splits the byte stream into lines at CR, LF or CRLF (a CRLF is
//! one terminator: the empty line between its CR and LF is dropped, so are
//! all empty lines) and bounds the length of a line, so a peer that never
//! ends a line cannot grow the buffer. A line that is too long or not
//! printable ASCII is not an I/O error: it is decoded as a [`LineError`]
//! item and the stream goes on (a decoder error would end a `Framed`
//! stream for good), so the emulator can answer `z` and the driver can
//! report a protocol error. Encoding writes typed [`Command`]s and
//! [`Reply`]s with their terminators (`\n` and CRLF).

use tokio_util::bytes::{Buf, BufMut, BytesMut};
use tokio_util::codec::{Decoder, Encoder};

use crate::protocol::{Command, Reply};

/// Longest line accepted by default, bytes without the terminator. The
/// longest valid line (`k` with six 11-character fields) is well under it.
pub const DEFAULT_MAX_LINE: usize = 128;

/// A line that could not be decoded as text.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LineError {
    /// The line ran past the limit before its terminator; the rest of it up
    /// to the next terminator is discarded.
    #[error("line longer than {limit} bytes")]
    TooLong {
        /// The limit in force.
        limit: usize,
    },
    /// The line holds a byte that is not printable ASCII.
    #[error("byte {byte:#04x} at column {column} is not printable ASCII")]
    NotAscii {
        /// The offending byte.
        byte: u8,
        /// Its 1-based position in the line.
        column: usize,
    },
}

/// One decoded line: its text without terminator, or what was wrong with it.
pub type Line = Result<String, LineError>;

/// Splits on CR, LF or CRLF, bounds line length, encodes commands and replies.
#[derive(Debug, Clone)]
pub struct KheperaCodec {
    /// Longest line accepted, bytes.
    max_line: usize,
    /// Whether the current line already ran past `max_line`: its bytes are
    /// dropped until the next terminator.
    discarding: bool,
}

impl Default for KheperaCodec {
    fn default() -> Self {
        KheperaCodec::new(DEFAULT_MAX_LINE)
    }
}

impl KheperaCodec {
    /// A codec accepting lines of at most `max_line` bytes (at least 1).
    pub fn new(max_line: usize) -> KheperaCodec {
        KheperaCodec {
            max_line: max_line.max(1),
            discarding: false,
        }
    }

    /// The line-length limit, bytes.
    pub fn max_line(&self) -> usize {
        self.max_line
    }
}

fn is_terminator(b: &u8) -> bool {
    *b == b'\r' || *b == b'\n'
}

fn to_text(bytes: &[u8]) -> Line {
    match bytes
        .iter()
        .enumerate()
        .find(|(_, b)| !(b' '..=b'~').contains(*b))
    {
        Some((i, &byte)) => Err(LineError::NotAscii {
            byte,
            column: i + 1,
        }),
        // Printable ASCII is valid UTF-8.
        None => Ok(bytes.iter().map(|&b| char::from(b)).collect()),
    }
}

impl Decoder for KheperaCodec {
    type Item = Line;
    type Error = std::io::Error;

    fn decode(&mut self, buf: &mut BytesMut) -> Result<Option<Line>, std::io::Error> {
        loop {
            match buf.iter().position(is_terminator) {
                Some(end) => {
                    let line = buf.split_to(end);
                    buf.advance(1);
                    if self.discarding {
                        // The tail of an overlong line, already reported.
                        self.discarding = false;
                        continue;
                    }
                    if line.is_empty() {
                        continue;
                    }
                    if line.len() > self.max_line {
                        return Ok(Some(Err(LineError::TooLong {
                            limit: self.max_line,
                        })));
                    }
                    return Ok(Some(to_text(&line)));
                }
                None if buf.len() > self.max_line => {
                    buf.clear();
                    if self.discarding {
                        return Ok(None);
                    }
                    self.discarding = true;
                    return Ok(Some(Err(LineError::TooLong {
                        limit: self.max_line,
                    })));
                }
                None => {
                    if self.discarding {
                        buf.clear();
                    }
                    return Ok(None);
                }
            }
        }
    }

    fn decode_eof(&mut self, buf: &mut BytesMut) -> Result<Option<Line>, std::io::Error> {
        if let Some(line) = self.decode(buf)? {
            return Ok(Some(line));
        }
        // An unterminated last line is dropped: the peer hung up mid-line.
        buf.clear();
        self.discarding = false;
        Ok(None)
    }
}

impl Encoder<Command> for KheperaCodec {
    type Error = std::io::Error;

    fn encode(&mut self, cmd: Command, dst: &mut BytesMut) -> Result<(), std::io::Error> {
        dst.put_slice(cmd.encode().as_bytes());
        Ok(())
    }
}

impl Encoder<&Reply> for KheperaCodec {
    type Error = std::io::Error;

    fn encode(&mut self, reply: &Reply, dst: &mut BytesMut) -> Result<(), std::io::Error> {
        dst.put_slice(reply.encode().as_bytes());
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode_all(codec: &mut KheperaCodec, bytes: &[u8]) -> Vec<Line> {
        let mut buf = BytesMut::from(bytes);
        let mut out = Vec::new();
        while let Some(line) = codec.decode(&mut buf).expect("no io error") {
            out.push(line);
        }
        out
    }

    #[test]
    fn splits_on_cr_lf_and_crlf_without_empty_lines() {
        let mut codec = KheperaCodec::default();
        let lines = decode_all(&mut codec, b"N\rH\nD,1,2\r\n\r\nB\n");
        assert_eq!(
            lines,
            vec![
                Ok("N".to_string()),
                Ok("H".into()),
                Ok("D,1,2".into()),
                Ok("B".into())
            ]
        );
    }

    #[test]
    fn partial_lines_wait_for_their_terminator() {
        let mut codec = KheperaCodec::default();
        let mut buf = BytesMut::from(&b"n,1,2"[..]);
        assert_eq!(codec.decode(&mut buf).expect("io"), None);
        buf.extend_from_slice(b",3\r");
        assert_eq!(
            codec.decode(&mut buf).expect("io"),
            Some(Ok("n,1,2,3".into()))
        );
        // The LF of the CRLF arriving later makes no empty line.
        buf.extend_from_slice(b"\n");
        assert_eq!(codec.decode(&mut buf).expect("io"), None);
        assert!(buf.is_empty());
    }

    #[test]
    fn overlong_lines_are_reported_once_and_skipped() {
        let mut codec = KheperaCodec::new(4);
        let mut buf = BytesMut::from(&b"ABCDEFGH"[..]);
        assert_eq!(
            codec.decode(&mut buf).expect("io"),
            Some(Err(LineError::TooLong { limit: 4 }))
        );
        assert!(buf.is_empty(), "the buffer does not grow past the limit");
        buf.extend_from_slice(b"IJKLMNOP\nN\n");
        assert_eq!(codec.decode(&mut buf).expect("io"), Some(Ok("N".into())));
        // An overlong line that arrives whole is reported too.
        assert_eq!(
            decode_all(&mut codec, b"ABCDEF\nH\n"),
            vec![Err(LineError::TooLong { limit: 4 }), Ok("H".into())]
        );
    }

    #[test]
    fn non_ascii_bytes_are_an_item_not_an_io_error() {
        let mut codec = KheperaCodec::default();
        assert_eq!(
            decode_all(&mut codec, b"N\xff\nH\n"),
            vec![
                Err(LineError::NotAscii {
                    byte: 0xff,
                    column: 2
                }),
                Ok("H".into())
            ]
        );
    }

    #[test]
    fn encodes_commands_and_replies_with_their_terminators() {
        let mut codec = KheperaCodec::default();
        let mut buf = BytesMut::new();
        codec
            .encode(Command::SetSpeed { left: 1, right: -1 }, &mut buf)
            .expect("encode");
        codec.encode(&Reply::SpeedSet, &mut buf).expect("encode");
        assert_eq!(&buf[..], b"D,1,-1\nd\r\n");
    }
}
