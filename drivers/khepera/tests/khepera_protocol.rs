//! Property tests of the Khepera protocol and its line codec: every command
//! and reply survives encode → decode → parse, however the bytes are split
//! into reads; arbitrary bytes never panic the codec or the parsers.

use cogmap_khepera::protocol::{ControlMode, LedAction, WheelStatus};
use cogmap_khepera::{Command, KheperaCodec, Reply};
use proptest::prelude::*;
use tokio_util::bytes::BytesMut;
use tokio_util::codec::Decoder;

fn speed() -> impl Strategy<Value = i32> {
    -127i32..=127
}

fn command() -> impl Strategy<Value = Command> {
    prop_oneof![
        Just(Command::ReadVersion),
        (speed(), speed()).prop_map(|(left, right)| Command::SetSpeed { left, right }),
        Just(Command::ReadSpeed),
        (any::<i32>(), any::<i32>()).prop_map(|(left, right)| Command::SetPosition { left, right }),
        Just(Command::ReadPosition),
        Just(Command::ReadMotionStatus),
        (
            0u8..=1,
            prop_oneof![
                Just(LedAction::Off),
                Just(LedAction::On),
                Just(LedAction::Toggle)
            ]
        )
            .prop_map(|(led, action)| Command::SetLed { led, action }),
        Just(Command::ReadProximity),
        Just(Command::ReadAmbient),
        (any::<i32>(), any::<i32>()).prop_map(|(left, right)| Command::MoveTo { left, right }),
    ]
}

fn wheel_status() -> impl Strategy<Value = WheelStatus> {
    (any::<bool>(), any::<bool>(), any::<i32>()).prop_map(|(target_reached, speed, error)| {
        WheelStatus {
            target_reached,
            mode: if speed {
                ControlMode::Speed
            } else {
                ControlMode::Position
            },
            error,
        }
    })
}

fn reply() -> impl Strategy<Value = Reply> {
    let version = "[0-9]{1,2}\\.[0-9]{2}";
    prop_oneof![
        (version, version).prop_map(|(bios, protocol)| Reply::Version { bios, protocol }),
        Just(Reply::SpeedSet),
        (speed(), speed()).prop_map(|(left, right)| Reply::Speed { left, right }),
        Just(Reply::PositionSet),
        (any::<i32>(), any::<i32>()).prop_map(|(left, right)| Reply::Position { left, right }),
        (wheel_status(), wheel_status())
            .prop_map(|(left, right)| Reply::MotionStatus { left, right }),
        Just(Reply::LedSet),
        prop::array::uniform8(0u16..=1023).prop_map(Reply::Proximity),
        prop::array::uniform8(0u16..=1023).prop_map(Reply::Ambient),
        Just(Reply::MoveToSet),
        Just(Reply::ProtocolError),
    ]
}

/// Feeds `bytes` to a fresh codec in pieces of the given sizes; returns the
/// decoded lines (and text for errors, to compare).
fn decode_in_chunks(bytes: &[u8], chunks: &[usize]) -> Vec<Result<String, String>> {
    let mut codec = KheperaCodec::default();
    let mut buf = BytesMut::new();
    let mut out = Vec::new();
    let mut rest = bytes;
    let mut sizes = chunks.iter().cycle();
    while !rest.is_empty() {
        let n = sizes
            .next()
            .copied()
            .unwrap_or(rest.len())
            .clamp(1, rest.len());
        buf.extend_from_slice(&rest[..n]);
        rest = &rest[n..];
        while let Some(line) = codec.decode(&mut buf).expect("the codec does no I/O") {
            out.push(line.map_err(|e| e.to_string()));
        }
    }
    out
}

proptest! {
    // A fixed seed: the same cases on every run.
    #![proptest_config(ProptestConfig {
        cases: 512,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x4b48_4550),
        ..ProptestConfig::default()
    })]

    #[test]
    fn commands_round_trip(cmds in prop::collection::vec(command(), 1..8),
                           chunks in prop::collection::vec(1usize..16, 1..4)) {
        let wire: String = cmds.iter().map(Command::encode).collect();
        let lines = decode_in_chunks(wire.as_bytes(), &chunks);
        let parsed: Vec<_> = lines
            .into_iter()
            .map(|l| Command::parse(&l.expect("a valid line")).expect("parses"))
            .collect();
        prop_assert_eq!(parsed, cmds);
    }

    #[test]
    fn replies_round_trip(replies in prop::collection::vec(reply(), 1..8),
                          chunks in prop::collection::vec(1usize..16, 1..4)) {
        let wire: String = replies.iter().map(Reply::encode).collect();
        let lines = decode_in_chunks(wire.as_bytes(), &chunks);
        let parsed: Vec<_> = lines
            .into_iter()
            .map(|l| Reply::parse(&l.expect("a valid line")).expect("parses"))
            .collect();
        prop_assert_eq!(parsed, replies);
    }

    #[test]
    fn commands_parse_with_any_terminator(cmd in command(),
                                          end in prop_oneof![Just("\r"), Just("\n"), Just("\r\n")]) {
        let line = cmd.encode().trim_end().to_string() + end;
        prop_assert_eq!(Command::parse(&line), Ok(cmd));
        let lines = decode_in_chunks(line.as_bytes(), &[3]);
        prop_assert_eq!(lines.len(), 1);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..400),
                                   chunks in prop::collection::vec(1usize..64, 1..4)) {
        let mut longest = 0;
        for line in decode_in_chunks(&bytes, &chunks).into_iter().flatten() {
            longest = longest.max(line.len());
            let _ = Command::parse(&line);
            let _ = Reply::parse(&line);
        }
        prop_assert!(longest <= KheperaCodec::default().max_line());
        // The parsers take any text, terminators and all.
        let text = String::from_utf8_lossy(&bytes);
        let _ = Command::parse(&text);
        let _ = Reply::parse(&text);
    }

    #[test]
    fn near_miss_lines_never_panic(letter in "[A-Za-z]",
                                   fields in prop::collection::vec("-?[0-9]{0,12}|[a-z .]{0,6}", 0..10)) {
        let line = if fields.is_empty() { letter } else { format!("{letter},{}", fields.join(",")) };
        // Never a panic; and whatever is accepted means what its own encoding means.
        if let Ok(cmd) = Command::parse(&line) {
            prop_assert_eq!(Command::parse(&cmd.encode()), Ok(cmd));
        }
        if let Ok(reply) = Reply::parse(&line) {
            prop_assert_eq!(Reply::parse(&reply.encode()), Ok(reply));
        }
    }
}
