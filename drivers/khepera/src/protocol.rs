//! The Khepera serial protocol (docs/architecture.md §7), as pure code: typed commands and
//! replies, their encoding on the wire and their parsing, with typed errors.
//!
//! A line is an upper-case command letter (or a lower-case reply letter)
//! followed by comma-separated fields. The driver sends [`Command`]s ending
//! with `\n` and parses [`Reply`]s ending with CRLF or a bare LF; the
//! emulator parses commands ending with CR, LF or CRLF and answers with
//! CRLF. Nothing here does I/O and nothing panics on any input: malformed
//! text gives a [`ParseError`] that says what is wrong with which field.
//!
//! Ranges are the robot's: position counters are 32-bit signed, wheel
//! speeds are at most [`MAX_SPEED`] units (pulses per 10 ms) in magnitude,
//! proximity and ambient values are 10-bit ADC counts (0–[`MAX_SENSOR_VALUE`]).

use std::fmt;

/// Largest magnitude of a wheel speed, in units of pulses per 10 ms.
pub const MAX_SPEED: i32 = 127;

/// Largest proximity or ambient value (10-bit ADC).
pub const MAX_SENSOR_VALUE: u16 = 1023;

/// The Khepera has eight IR sensors, read out in this many values.
pub const SENSOR_COUNT: usize = 8;

/// The reply to a malformed command, without its line terminator.
pub const PROTOCOL_ERROR_TEXT: &str = "z,Protocol error";

/// Bits on the wire per character: 1 start, 8 data, 2 stop bits.
pub const BITS_PER_CHAR: u32 = 11;

/// Time `chars` characters take on a serial line at `baud` (11 bits each).
/// A zero baud rate means an instantaneous link.
pub fn wire_time(chars: usize, baud: u32) -> std::time::Duration {
    if baud == 0 {
        return std::time::Duration::ZERO;
    }
    let bits = chars as f64 * f64::from(BITS_PER_CHAR);
    std::time::Duration::from_secs_f64(bits / f64::from(baud))
}

/// What an `L` command does to an LED.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LedAction {
    /// `0`: switch off.
    Off,
    /// `1`: switch on.
    On,
    /// `2`: toggle.
    Toggle,
}

impl LedAction {
    fn code(self) -> i64 {
        match self {
            LedAction::Off => 0,
            LedAction::On => 1,
            LedAction::Toggle => 2,
        }
    }
}

/// A command from the host to the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Command {
    /// `B`: read the BIOS and protocol versions.
    ReadVersion,
    /// `D,l,r`: set the wheel speeds, units of pulses per 10 ms (|v| ≤ 127).
    SetSpeed {
        /// Left wheel speed.
        left: i32,
        /// Right wheel speed.
        right: i32,
    },
    /// `E`: read the wheel speeds.
    ReadSpeed,
    /// `G,l,r`: set the position (encoder) counters.
    SetPosition {
        /// New left counter.
        left: i32,
        /// New right counter.
        right: i32,
    },
    /// `H`: read the position (encoder) counters.
    ReadPosition,
    /// `K`: read the status of the motion controller.
    ReadMotionStatus,
    /// `L,led,action`: switch one of the two LEDs.
    SetLed {
        /// LED number, 0 or 1.
        led: u8,
        /// Off, on or toggle.
        action: LedAction,
    },
    /// `N`: read the eight proximity sensors.
    ReadProximity,
    /// `O`: read the eight ambient-light sensors.
    ReadAmbient,
    /// `C,l,r`: move the wheels to these counter positions (position mode).
    MoveTo {
        /// Target of the left counter.
        left: i32,
        /// Target of the right counter.
        right: i32,
    },
}

/// What one wheel's motion controller reports in a `K` reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct WheelStatus {
    /// `T`: whether the position target is reached (always true in speed mode).
    pub target_reached: bool,
    /// `M`: the control mode.
    pub mode: ControlMode,
    /// `E`: the controller's error: position error in pulses (position
    /// mode) or speed error in units (speed mode).
    pub error: i32,
}

/// The mode of a wheel's motion controller, the `M` field of `K`.
///
/// The flag follows Player's REB driver (`server/drivers/mixed/reb/reb.cc`,
/// `REB::ReadStatus`: "mode is set to 1 if in position mode, 0 if velocity
/// mode"; the REB speaks the Khepera's ASCII protocol); the KiKS simulator
/// is reported to use the same flag. The emulator encodes it the same way.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControlMode {
    /// `1`: moving to a position target (`C`).
    Position,
    /// `0`: holding a speed (`D`).
    Speed,
}

/// A reply from the robot to the host.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum Reply {
    /// `b,bios,protocol`: the versions, as the robot prints them (e.g. `5.02`).
    Version {
        /// BIOS version text.
        bios: String,
        /// Protocol version text.
        protocol: String,
    },
    /// `d`: speeds set.
    SpeedSet,
    /// `e,l,r`: the current wheel speeds, units.
    Speed {
        /// Left wheel speed.
        left: i32,
        /// Right wheel speed.
        right: i32,
    },
    /// `g`: counters set.
    PositionSet,
    /// `h,l,r`: the position counters, pulses.
    Position {
        /// Left counter.
        left: i32,
        /// Right counter.
        right: i32,
    },
    /// `k,T_l,M_l,E_l,T_r,M_r,E_r`: the motion controllers' status.
    MotionStatus {
        /// Left wheel.
        left: WheelStatus,
        /// Right wheel.
        right: WheelStatus,
    },
    /// `l`: LED switched.
    LedSet,
    /// `n,p0,…,p7`: proximity values, 0–1023, higher = closer.
    Proximity([u16; SENSOR_COUNT]),
    /// `o,a0,…,a7`: ambient-light values, 0–1023, higher = darker.
    Ambient([u16; SENSOR_COUNT]),
    /// `c`: position target set.
    MoveToSet,
    /// `z,Protocol error`: the robot did not understand the command.
    ProtocolError,
}

/// What is wrong with a line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ParseError {
    /// The line is empty (after removing its terminator).
    #[error("empty line")]
    Empty,
    /// The line holds a byte that is not printable ASCII.
    #[error("byte {byte:#04x} at column {column} is not printable ASCII")]
    NotAscii {
        /// The offending byte.
        byte: u8,
        /// Its 1-based position in the line.
        column: usize,
    },
    /// The first character is not a known command (or reply) letter.
    #[error("unknown {what} letter {letter:?}")]
    UnknownLetter {
        /// `"command"` or `"reply"`.
        what: &'static str,
        /// The letter found.
        letter: char,
    },
    /// The letter is not followed by a comma or the end of the line.
    #[error("{letter:?} must be followed by ',' or the end of the line")]
    MissingComma {
        /// The line's letter.
        letter: char,
    },
    /// The line has the wrong number of fields.
    #[error("{letter:?} takes {expected} field(s), got {found}")]
    WrongFieldCount {
        /// The line's letter.
        letter: char,
        /// Fields it takes.
        expected: usize,
        /// Fields found.
        found: usize,
    },
    /// A field is not an integer.
    #[error("{letter:?} field {field}: {text:?} is not an integer")]
    NotAnInteger {
        /// The line's letter.
        letter: char,
        /// 1-based field index.
        field: usize,
        /// The field's text.
        text: String,
    },
    /// A field is an integer outside its range.
    #[error("{letter:?} field {field}: {value} is outside {min}..={max}")]
    OutOfRange {
        /// The line's letter.
        letter: char,
        /// 1-based field index.
        field: usize,
        /// The value found.
        value: i64,
        /// Smallest allowed value.
        min: i64,
        /// Largest allowed value.
        max: i64,
    },
    /// A version field of `b` is empty or holds something else than digits and dots.
    #[error("'b' field {field}: {text:?} is not a version number")]
    BadVersion {
        /// 1-based field index.
        field: usize,
        /// The field's text.
        text: String,
    },
    /// A `z` reply with another text than `Protocol error`.
    #[error("'z' reply with unexpected text {text:?}")]
    BadErrorReply {
        /// The text after `z,`.
        text: String,
    },
}

/// Removes one trailing line terminator: CRLF, LF or CR.
fn strip_terminator(line: &str) -> &str {
    line.strip_suffix("\r\n")
        .or_else(|| line.strip_suffix('\n'))
        .or_else(|| line.strip_suffix('\r'))
        .unwrap_or(line)
}

/// A line split into its letter and its fields, checked for printable ASCII.
struct Fields<'a> {
    letter: char,
    fields: Vec<&'a str>,
}

impl<'a> Fields<'a> {
    fn split(line: &'a str) -> Result<Fields<'a>, ParseError> {
        let line = strip_terminator(line);
        if let Some((i, &byte)) = line
            .as_bytes()
            .iter()
            .enumerate()
            .find(|(_, b)| !(b' '..=b'~').contains(*b))
        {
            return Err(ParseError::NotAscii {
                byte,
                column: i + 1,
            });
        }
        let mut chars = line.chars();
        let letter = chars.next().ok_or(ParseError::Empty)?;
        let rest = chars.as_str();
        let fields = if rest.is_empty() {
            Vec::new()
        } else if let Some(list) = rest.strip_prefix(',') {
            list.split(',').collect()
        } else {
            return Err(ParseError::MissingComma { letter });
        };
        Ok(Fields { letter, fields })
    }

    fn expect_count(&self, expected: usize) -> Result<(), ParseError> {
        if self.fields.len() == expected {
            Ok(())
        } else {
            Err(ParseError::WrongFieldCount {
                letter: self.letter,
                expected,
                found: self.fields.len(),
            })
        }
    }

    /// Field `index` (0-based) as an integer in `min..=max`.
    fn int(&self, index: usize, min: i64, max: i64) -> Result<i64, ParseError> {
        let text = self.fields[index];
        let value: i64 = text.parse().map_err(|_| ParseError::NotAnInteger {
            letter: self.letter,
            field: index + 1,
            text: text.to_string(),
        })?;
        if (min..=max).contains(&value) {
            Ok(value)
        } else {
            Err(ParseError::OutOfRange {
                letter: self.letter,
                field: index + 1,
                value,
                min,
                max,
            })
        }
    }

    fn counter(&self, index: usize) -> Result<i32, ParseError> {
        // In range by construction, so the conversion cannot fail.
        self.int(index, i32::MIN.into(), i32::MAX.into())
            .map(|v| v as i32)
    }

    fn speed(&self, index: usize) -> Result<i32, ParseError> {
        self.int(index, (-MAX_SPEED).into(), MAX_SPEED.into())
            .map(|v| v as i32)
    }

    fn pair(
        &self,
        field: impl Fn(&Self, usize) -> Result<i32, ParseError>,
    ) -> Result<(i32, i32), ParseError> {
        self.expect_count(2)?;
        Ok((field(self, 0)?, field(self, 1)?))
    }

    fn sensor_values(&self) -> Result<[u16; SENSOR_COUNT], ParseError> {
        self.expect_count(SENSOR_COUNT)?;
        let mut values = [0u16; SENSOR_COUNT];
        for (i, value) in values.iter_mut().enumerate() {
            *value = self.int(i, 0, MAX_SENSOR_VALUE.into())? as u16;
        }
        Ok(values)
    }

    fn wheel_status(&self, first: usize) -> Result<WheelStatus, ParseError> {
        let target_reached = self.int(first, 0, 1)? == 1;
        let mode = if self.int(first + 1, 0, 1)? == 1 {
            ControlMode::Position
        } else {
            ControlMode::Speed
        };
        let error = self.counter(first + 2)?;
        Ok(WheelStatus {
            target_reached,
            mode,
            error,
        })
    }

    fn version(&self, index: usize) -> Result<String, ParseError> {
        let text = self.fields[index];
        let valid = !text.is_empty()
            && text.bytes().all(|b| b.is_ascii_digit() || b == b'.')
            && text.bytes().any(|b| b.is_ascii_digit());
        if valid {
            Ok(text.to_string())
        } else {
            Err(ParseError::BadVersion {
                field: index + 1,
                text: text.to_string(),
            })
        }
    }
}

impl Command {
    /// The command's letter.
    pub fn letter(&self) -> char {
        match self {
            Command::ReadVersion => 'B',
            Command::SetSpeed { .. } => 'D',
            Command::ReadSpeed => 'E',
            Command::SetPosition { .. } => 'G',
            Command::ReadPosition => 'H',
            Command::ReadMotionStatus => 'K',
            Command::SetLed { .. } => 'L',
            Command::ReadProximity => 'N',
            Command::ReadAmbient => 'O',
            Command::MoveTo { .. } => 'C',
        }
    }

    /// The line sent on the wire, ending with `\n`.
    pub fn encode(&self) -> String {
        let letter = self.letter();
        match *self {
            Command::SetSpeed { left, right }
            | Command::SetPosition { left, right }
            | Command::MoveTo { left, right } => format!("{letter},{left},{right}\n"),
            Command::SetLed { led, action } => format!("{letter},{led},{}\n", action.code()),
            _ => format!("{letter}\n"),
        }
    }

    /// Parses a command line, with or without its terminator (CR, LF or CRLF).
    pub fn parse(line: &str) -> Result<Command, ParseError> {
        let f = Fields::split(line)?;
        let no_fields = |cmd: Command| f.expect_count(0).map(|()| cmd);
        match f.letter {
            'B' => no_fields(Command::ReadVersion),
            'D' => f
                .pair(Fields::speed)
                .map(|(left, right)| Command::SetSpeed { left, right }),
            'E' => no_fields(Command::ReadSpeed),
            'G' => f
                .pair(Fields::counter)
                .map(|(left, right)| Command::SetPosition { left, right }),
            'H' => no_fields(Command::ReadPosition),
            'K' => no_fields(Command::ReadMotionStatus),
            'L' => {
                f.expect_count(2)?;
                let led = f.int(0, 0, 1)? as u8;
                let action = match f.int(1, 0, 2)? {
                    0 => LedAction::Off,
                    1 => LedAction::On,
                    _ => LedAction::Toggle,
                };
                Ok(Command::SetLed { led, action })
            }
            'N' => no_fields(Command::ReadProximity),
            'O' => no_fields(Command::ReadAmbient),
            'C' => f
                .pair(Fields::counter)
                .map(|(left, right)| Command::MoveTo { left, right }),
            letter => Err(ParseError::UnknownLetter {
                what: "command",
                letter,
            }),
        }
    }

    /// Whether `reply` is this command's answer (the same letter in lower
    /// case). A `z` answers no command: it says the command was not understood.
    pub fn is_answered_by(&self, reply: &Reply) -> bool {
        reply.letter() == self.letter().to_ascii_lowercase()
    }
}

impl fmt::Display for Command {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.encode().trim_end())
    }
}

fn join(values: &[u16]) -> String {
    values
        .iter()
        .map(u16::to_string)
        .collect::<Vec<_>>()
        .join(",")
}

fn status_fields(s: &WheelStatus) -> String {
    let mode = match s.mode {
        ControlMode::Position => 1,
        ControlMode::Speed => 0,
    };
    format!("{},{mode},{}", u8::from(s.target_reached), s.error)
}

impl Reply {
    /// The reply's letter.
    pub fn letter(&self) -> char {
        match self {
            Reply::Version { .. } => 'b',
            Reply::SpeedSet => 'd',
            Reply::Speed { .. } => 'e',
            Reply::PositionSet => 'g',
            Reply::Position { .. } => 'h',
            Reply::MotionStatus { .. } => 'k',
            Reply::LedSet => 'l',
            Reply::Proximity(_) => 'n',
            Reply::Ambient(_) => 'o',
            Reply::MoveToSet => 'c',
            Reply::ProtocolError => 'z',
        }
    }

    /// The line sent on the wire, ending with CRLF.
    pub fn encode(&self) -> String {
        let letter = self.letter();
        let body = match self {
            Reply::Version { bios, protocol } => format!("{letter},{bios},{protocol}"),
            Reply::Speed { left, right } | Reply::Position { left, right } => {
                format!("{letter},{left},{right}")
            }
            Reply::MotionStatus { left, right } => {
                format!("{letter},{},{}", status_fields(left), status_fields(right))
            }
            Reply::Proximity(values) | Reply::Ambient(values) => {
                format!("{letter},{}", join(values))
            }
            Reply::ProtocolError => PROTOCOL_ERROR_TEXT.to_string(),
            Reply::SpeedSet | Reply::PositionSet | Reply::LedSet | Reply::MoveToSet => {
                letter.to_string()
            }
        };
        body + "\r\n"
    }

    /// Parses a reply line, with or without its terminator (CRLF or LF).
    pub fn parse(line: &str) -> Result<Reply, ParseError> {
        let f = Fields::split(line)?;
        let no_fields = |reply: Reply| f.expect_count(0).map(|()| reply);
        match f.letter {
            'b' => {
                f.expect_count(2)?;
                Ok(Reply::Version {
                    bios: f.version(0)?,
                    protocol: f.version(1)?,
                })
            }
            'd' => no_fields(Reply::SpeedSet),
            'e' => f
                .pair(Fields::speed)
                .map(|(left, right)| Reply::Speed { left, right }),
            'g' => no_fields(Reply::PositionSet),
            'h' => f
                .pair(Fields::counter)
                .map(|(left, right)| Reply::Position { left, right }),
            'k' => {
                f.expect_count(6)?;
                Ok(Reply::MotionStatus {
                    left: f.wheel_status(0)?,
                    right: f.wheel_status(3)?,
                })
            }
            'l' => no_fields(Reply::LedSet),
            'n' => f.sensor_values().map(Reply::Proximity),
            'o' => f.sensor_values().map(Reply::Ambient),
            'c' => no_fields(Reply::MoveToSet),
            'z' => {
                let text = f.fields.join(",");
                if text == "Protocol error" {
                    Ok(Reply::ProtocolError)
                } else {
                    Err(ParseError::BadErrorReply { text })
                }
            }
            letter => Err(ParseError::UnknownLetter {
                what: "reply",
                letter,
            }),
        }
    }
}

impl fmt::Display for Reply {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.encode().trim_end())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_encode_as_the_manual_writes_them() {
        assert_eq!(Command::ReadProximity.encode(), "N\n");
        assert_eq!(
            Command::SetSpeed {
                left: -5,
                right: 127
            }
            .encode(),
            "D,-5,127\n"
        );
        assert_eq!(
            Command::SetLed {
                led: 1,
                action: LedAction::Toggle
            }
            .encode(),
            "L,1,2\n"
        );
        assert_eq!(
            Command::SetPosition {
                left: i32::MIN,
                right: 0
            }
            .encode(),
            "G,-2147483648,0\n"
        );
    }

    #[test]
    fn command_terminators_cr_lf_and_crlf_are_all_accepted() {
        for line in ["D,3,-4\n", "D,3,-4\r", "D,3,-4\r\n", "D,3,-4"] {
            assert_eq!(
                Command::parse(line),
                Ok(Command::SetSpeed { left: 3, right: -4 }),
                "{line:?}"
            );
        }
    }

    #[test]
    fn replies_parse_with_crlf_or_bare_lf() {
        let crlf = Reply::parse("n,10,20,30,40,50,60,70,1023\r\n");
        let lf = Reply::parse("n,10,20,30,40,50,60,70,1023\n");
        assert_eq!(
            crlf,
            Ok(Reply::Proximity([10, 20, 30, 40, 50, 60, 70, 1023]))
        );
        assert_eq!(crlf, lf);
        assert_eq!(
            Reply::parse("z,Protocol error\r\n"),
            Ok(Reply::ProtocolError)
        );
        assert_eq!(
            Reply::parse("b,5.02,5.02\r\n"),
            Ok(Reply::Version {
                bios: "5.02".into(),
                protocol: "5.02".into()
            })
        );
        assert_eq!(
            Reply::parse("k,1,0,0,0,1,-12\r\n"),
            Ok(Reply::MotionStatus {
                left: WheelStatus {
                    target_reached: true,
                    mode: ControlMode::Speed,
                    error: 0
                },
                right: WheelStatus {
                    target_reached: false,
                    mode: ControlMode::Position,
                    error: -12
                },
            })
        );
    }

    #[test]
    fn malformed_commands_give_typed_errors() {
        assert_eq!(Command::parse("\r\n"), Err(ParseError::Empty));
        assert_eq!(
            Command::parse("X"),
            Err(ParseError::UnknownLetter {
                what: "command",
                letter: 'X'
            })
        );
        assert_eq!(
            Command::parse("D,128,0"),
            Err(ParseError::OutOfRange {
                letter: 'D',
                field: 1,
                value: 128,
                min: -127,
                max: 127
            })
        );
        assert_eq!(
            Command::parse("D,1"),
            Err(ParseError::WrongFieldCount {
                letter: 'D',
                expected: 2,
                found: 1
            })
        );
        assert_eq!(
            Command::parse("D,1,x"),
            Err(ParseError::NotAnInteger {
                letter: 'D',
                field: 2,
                text: "x".into()
            })
        );
        assert_eq!(
            Command::parse("N1"),
            Err(ParseError::MissingComma { letter: 'N' })
        );
        assert_eq!(
            Command::parse("N,"),
            Err(ParseError::WrongFieldCount {
                letter: 'N',
                expected: 0,
                found: 1
            })
        );
        assert_eq!(
            Command::parse("G,2147483648,0"),
            Err(ParseError::OutOfRange {
                letter: 'G',
                field: 1,
                value: 2_147_483_648,
                min: i32::MIN.into(),
                max: i32::MAX.into()
            })
        );
        assert_eq!(
            Command::parse("H\u{7f}"),
            Err(ParseError::NotAscii {
                byte: 0x7f,
                column: 2
            })
        );
        // A lower-case letter is a reply, not a command.
        assert!(matches!(
            Command::parse("n"),
            Err(ParseError::UnknownLetter { letter: 'n', .. })
        ));
    }

    #[test]
    fn malformed_replies_give_typed_errors() {
        assert_eq!(
            Reply::parse("n,1,2,3,4,5,6,7,1024\r\n"),
            Err(ParseError::OutOfRange {
                letter: 'n',
                field: 8,
                value: 1024,
                min: 0,
                max: 1023
            })
        );
        assert_eq!(
            Reply::parse("h,1\r\n"),
            Err(ParseError::WrongFieldCount {
                letter: 'h',
                expected: 2,
                found: 1
            })
        );
        assert_eq!(
            Reply::parse("z,oops"),
            Err(ParseError::BadErrorReply {
                text: "oops".into()
            })
        );
        assert_eq!(
            Reply::parse("b,,1"),
            Err(ParseError::BadVersion {
                field: 1,
                text: String::new()
            })
        );
    }

    #[test]
    fn replies_answer_their_own_command_only() {
        assert!(Command::ReadPosition.is_answered_by(&Reply::Position { left: 0, right: 0 }));
        assert!(!Command::ReadPosition.is_answered_by(&Reply::Proximity([0; 8])));
        assert!(!Command::ReadPosition.is_answered_by(&Reply::ProtocolError));
        assert!(Command::MoveTo { left: 1, right: 1 }.is_answered_by(&Reply::MoveToSet));
    }

    #[test]
    fn wire_time_is_eleven_bits_per_character() {
        // 960 characters at 9600 baud: 10560 bits = 1.1 s.
        assert_eq!(wire_time(960, 9600).as_secs_f64(), 1.1);
        assert_eq!(wire_time(10, 0), std::time::Duration::ZERO);
    }
}
