//! Fuzzing the Khepera link's parsers: random and near-valid serial input
//! through the line codec and the reply and command parsers, which must
//! never panic, must bound every line, and must give back exactly what
//! they parsed (a parsed reply re-encodes to a line that parses to it).
//!
//! The bulk run feeds 1,000,000 random lines (fixed seed) by default; the
//! proptest harness adds 10,000 shrinking cases of mutated valid replies.
//! Longer runs, as documented in the README:
//!
//! ```sh
//! FUZZ_LINES=20000000 cargo test --release -p cogmap-khepera --test fuzz_khepera
//! PROPTEST_CASES=1000000 cargo test --release -p cogmap-khepera --test fuzz_khepera
//! ```

use cogmap_khepera::codec::DEFAULT_MAX_LINE;
use cogmap_khepera::{Command, KheperaCodec, Reply};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use tokio_util::bytes::BytesMut;
use tokio_util::codec::Decoder;

fn env_count(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Valid replies of every kind, as the robot sends them.
const VALID: [&str; 11] = [
    "b,5.02,5.02\r\n",
    "d\r\n",
    "e,-127,127\r\n",
    "g\r\n",
    "h,-2147483648,2147483647\r\n",
    "k,1,0,-5,0,1,12\r\n",
    "l\r\n",
    "n,1023,450,275,190,150,125,110,80\r\n",
    "o,500,500,500,500,500,500,500,500\r\n",
    "c\r\n",
    "z,Protocol error\r\n",
];

/// Bytes that make near-valid lines: letters, digits, signs, separators,
/// terminators, and a few that are not ASCII.
const ALPHABET: &[u8] = b"bdeghklnocz BDEGHKLNOCZ0123456789,,,,--+..\r\n\t \x00\x7f\xff";

/// One random line, in one of three styles.
fn random_line(rng: &mut Pcg64) -> Vec<u8> {
    match rng.random_range(0..3) {
        // Any bytes at all.
        0 => (0..rng.random_range(0..48)).map(|_| rng.random()).collect(),
        // A reply letter and random fields from the near-valid alphabet.
        1 => {
            let mut line = vec![b"bdeghklnocz"[rng.random_range(0..11)]];
            for _ in 0..rng.random_range(0..12) {
                line.extend_from_slice(b",");
                for _ in 0..rng.random_range(0..12) {
                    line.push(ALPHABET[rng.random_range(0..ALPHABET.len())]);
                }
            }
            line.extend_from_slice(b"\r\n");
            line
        }
        // A valid reply with a few bytes changed, dropped or inserted.
        _ => {
            let mut line = VALID[rng.random_range(0..VALID.len())].as_bytes().to_vec();
            for _ in 0..rng.random_range(1..4) {
                let at = rng.random_range(0..line.len().max(1));
                match rng.random_range(0..3) {
                    0 if at < line.len() => {
                        line[at] = ALPHABET[rng.random_range(0..ALPHABET.len())]
                    }
                    1 if at < line.len() => {
                        line.remove(at);
                    }
                    _ => line.insert(
                        at.min(line.len()),
                        ALPHABET[rng.random_range(0..ALPHABET.len())],
                    ),
                }
            }
            line
        }
    }
}

/// Parses one decoded line both ways and checks the round trip.
fn check_line(text: &str) {
    assert!(
        text.len() <= DEFAULT_MAX_LINE,
        "an overlong line got through"
    );
    if let Ok(reply) = Reply::parse(text) {
        let again = Reply::parse(&reply.encode());
        assert_eq!(
            again.as_ref(),
            Ok(&reply),
            "{text:?} re-encoded differently"
        );
    }
    if let Ok(cmd) = Command::parse(text) {
        assert_eq!(Command::parse(&cmd.encode()), Ok(cmd), "{text:?}");
    }
}

#[test]
fn a_million_random_serial_lines_through_codec_and_parsers_without_a_panic() {
    let lines = env_count("FUZZ_LINES", 1_000_000);
    let mut rng = Pcg64::seed_from_u64(0x4b48_4550);
    let mut codec = KheperaCodec::default();
    let mut buf = BytesMut::new();
    let mut parsed = 0u64;
    let mut decoded = 0u64;
    let mut pending: Vec<u8> = Vec::new();
    for _ in 0..lines {
        pending.extend_from_slice(&random_line(&mut rng));
        // The line arrives in random pieces, as reads from a port do.
        while !pending.is_empty() {
            let piece = rng.random_range(1..=pending.len().min(32));
            buf.extend_from_slice(&pending[..piece]);
            pending.drain(..piece);
            while let Some(line) = codec.decode(&mut buf).expect("the codec never fails") {
                decoded += 1;
                if let Ok(text) = line {
                    check_line(&text);
                    parsed += u64::from(Reply::parse(&text).is_ok());
                }
            }
            assert!(buf.len() <= DEFAULT_MAX_LINE + 1, "the buffer is bounded");
        }
    }
    // The generator makes a fair share of decodable and of valid lines,
    // so the run exercised both paths (fixed seed: the counts are stable).
    assert!(decoded > lines / 2, "{decoded} lines decoded of {lines}");
    assert!(parsed > lines / 50, "{parsed} valid replies of {lines}");
}

fn mutated_reply() -> impl Strategy<Value = String> {
    (
        0..VALID.len(),
        proptest::collection::vec((0usize..64, any::<u8>(), 0u8..3), 0..6),
    )
        .prop_map(|(which, edits)| {
            let mut line = VALID[which].as_bytes().to_vec();
            for (at, byte, kind) in edits {
                let at = at % (line.len() + 1);
                match kind {
                    0 if at < line.len() => line[at] = byte,
                    1 if at < line.len() => {
                        line.remove(at);
                    }
                    _ => line.insert(at, byte),
                }
            }
            String::from_utf8_lossy(&line).into_owned()
        })
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: env_count("PROPTEST_CASES", 10_000) as u32,
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn mutated_replies_parse_or_fail_cleanly(line in mutated_reply()) {
        // Straight to the parsers (they strip one terminator themselves)...
        if let Ok(reply) = Reply::parse(&line) {
            prop_assert_eq!(Reply::parse(&reply.encode()), Ok(reply));
        }
        let _ = Command::parse(&line);
        // ...and through the codec.
        let mut codec = KheperaCodec::default();
        let mut buf = BytesMut::from(line.as_bytes());
        while let Some(Ok(text)) = codec.decode_eof(&mut buf).expect("no io error") {
            check_line(&text);
        }
    }
}
