//! Fuzzing the loaders of outside input: configuration files, world files
//! and a persisted `map.json`. Malformed input must give an error — never a
//! panic — and a configuration or world error must point into the text: the
//! file's name, a line and column inside it, and, where one value is at
//! fault, the key that holds it.
//!
//! Bounded runs (fixed seeds; 10,000 malformed configs, 2,000 targeted
//! wrong-type values, 4,000 worlds, 4,000 maps); longer runs, as documented
//! in the README:
//!
//! ```sh
//! PROPTEST_CASES=200000 cargo test --release -p cogmap-tests --test fuzz_loaders
//! ```

use cogmap_actors::map::{MapState, PartitionParams};
use cogmap_config::{Config, ConfigError};
use cogmap_runtime::evaluation::ideal::{ideal_map, InsertionOrder};
use cogmap_sim::World;
use proptest::prelude::*;
use proptest::test_runner::{Config as RunnerConfig, RngAlgorithm, TestRng, TestRunner};

/// Every shipped example: the starting points of the mutations.
const CONFIGS: [&str; 3] = [
    include_str!("../../config/examples/khepera-sim.toml"),
    include_str!("../../config/examples/nomad200-sim.toml"),
    include_str!("../../config/examples/khepera-serial.toml"),
];
const WORLDS: [&str; 3] = [
    include_str!("../../drivers/sim/worlds/lab.toml"),
    include_str!("../../drivers/sim/worlds/office.toml"),
    include_str!("../../drivers/sim/worlds/corridor.toml"),
];

/// Bytes that make TOML (and JSON) go wrong in interesting ways.
const SPICE: &[u8] = b"[]{}=\",.#\n\r\t 0123456789-+eE_abcxyz'\\\x00\xc3\xa9";

fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// A runner with a fixed seed, so a run is the same run every time.
fn runner(default_cases: u32) -> TestRunner {
    let config = RunnerConfig {
        cases: cases(default_cases),
        failure_persistence: None,
        ..RunnerConfig::default()
    };
    TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]))
}

/// Byte edits of a text: (position, byte, kind: replace/delete/insert/cut).
fn edits() -> impl Strategy<Value = Vec<(usize, u8, u8)>> {
    proptest::collection::vec((any::<usize>(), any::<u8>(), 0u8..4), 1..8)
}

fn mutate(text: &str, edits: &[(usize, u8, u8)]) -> String {
    let mut bytes = text.as_bytes().to_vec();
    for &(at, byte, kind) in edits {
        let at = at % (bytes.len() + 1);
        let spice = SPICE[usize::from(byte) % SPICE.len()];
        match kind {
            0 if at < bytes.len() => bytes[at] = spice,
            1 if at < bytes.len() => {
                bytes.remove(at);
            }
            // Cut the text short (a truncated file).
            3 => bytes.truncate(at),
            _ => bytes.insert(at, spice),
        }
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

/// An `Invalid` error points into `src`, named `origin`.
fn assert_points_into(e: &ConfigError, src: &str, origin: &str) -> Result<(), TestCaseError> {
    if let ConfigError::Invalid {
        origin: o,
        line,
        column,
        key,
        message,
    } = e
    {
        prop_assert_eq!(o, origin);
        let lines = src.lines().count().max(1);
        prop_assert!(
            (1..=lines + 1).contains(line),
            "line {} of {} lines: {}",
            line,
            lines,
            e
        );
        prop_assert!(*column >= 1, "{}", e);
        prop_assert!(!key.is_empty() && !message.is_empty(), "{}", e);
    }
    Ok(())
}

#[test]
fn ten_thousand_malformed_configs_give_errors_with_positions_never_a_panic() {
    let failures = std::cell::Cell::new(0u32);
    runner(10_000)
        .run(&(0..CONFIGS.len(), edits()), |(which, edits)| {
            let src = mutate(CONFIGS[which], &edits);
            if let Err(e) = Config::from_toml_str(&src, "fuzz.toml") {
                failures.set(failures.get() + 1);
                assert_points_into(&e, &src, "fuzz.toml")?;
            }
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{e}"));
    // Most mutations break the file (comments absorb some).
    assert!(
        failures.get() > cases(10_000) / 3,
        "{} rejected",
        failures.get()
    );
}

/// `(line index, key)` of every `key = value` line of a TOML text.
fn key_lines(src: &str) -> Vec<(usize, String)> {
    src.lines()
        .enumerate()
        .filter_map(|(i, line)| {
            let (key, value) = line.split_once('=')?;
            let key = key.trim();
            let plain = !key.is_empty()
                && key.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_')
                && !value.trim().is_empty();
            plain.then(|| (i, key.to_string()))
        })
        .collect()
}

#[test]
fn a_value_of_the_wrong_type_is_blamed_on_its_line_and_key() {
    let targets: Vec<(usize, usize, String)> = CONFIGS
        .iter()
        .enumerate()
        .flat_map(|(c, src)| key_lines(src).into_iter().map(move |(l, k)| (c, l, k)))
        .collect();
    assert!(targets.len() > 20, "the examples set many keys");
    let tokens = ["\"text\"", "true", "[1, 2]", "{ x = 1 }", "1.5", "-7"];
    let blamed = std::cell::Cell::new(0u32);
    runner(2_000)
        .run(&(0..targets.len(), 0..tokens.len()), |(target, token)| {
            let (config, line, key) = &targets[target];
            let src: String = CONFIGS[*config]
                .lines()
                .enumerate()
                .map(|(i, text)| {
                    if i == *line {
                        format!("{key} = {}\n", tokens[token])
                    } else {
                        format!("{text}\n")
                    }
                })
                .collect();
            match Config::from_toml_str(&src, "fuzz.toml") {
                // The token may be of the key's own type.
                Ok(_) => {}
                Err(e @ ConfigError::Invalid { .. }) => {
                    assert_points_into(&e, &src, "fuzz.toml")?;
                    if let ConfigError::Invalid {
                        line: at, key: k, ..
                    } = &e
                    {
                        prop_assert_eq!(*at, line + 1, "{}", e);
                        // `driver.kind`, or `driver.kind.x` inside an inline table.
                        prop_assert!(
                            k.split('.').any(|part| part == key),
                            "{} blamed for {}",
                            k,
                            key
                        );
                    }
                    blamed.set(blamed.get() + 1);
                }
                Err(e) => prop_assert!(false, "a wrong type is Invalid: {}", e),
            }
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(blamed.get() > cases(2_000) / 2, "{} blamed", blamed.get());
}

#[test]
fn malformed_worlds_give_errors_with_positions_never_a_panic() {
    let failures = std::cell::Cell::new(0u32);
    runner(4_000)
        .run(&(0..WORLDS.len(), edits()), |(which, edits)| {
            let src = mutate(WORLDS[which], &edits);
            match World::from_toml_str(&src, "fuzz-world.toml") {
                Ok(world) => {
                    // A world that loads is usable: these must not panic.
                    let _ = world.check_start_clearance(0.03);
                    let _ = world.is_solid(0.5, 0.5);
                }
                Err(e) => {
                    failures.set(failures.get() + 1);
                    assert_points_into(&e, &src, "fuzz-world.toml")?;
                }
            }
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        failures.get() > cases(4_000) / 3,
        "{} rejected",
        failures.get()
    );
}

fn lab_map_json() -> String {
    let world = World::resolve("lab").expect("lab");
    let (map, _) = ideal_map(&world, PartitionParams::default(), InsertionOrder::Given, 0)
        .expect("ideal lab map");
    MapState::capture(&map, &[]).to_json()
}

#[test]
fn malformed_map_json_is_refused_with_its_position_never_a_panic() {
    let valid = lab_map_json();
    assert!(MapState::from_json(&valid, "map.json")
        .expect("valid")
        .restore()
        .is_ok());
    let refused = std::cell::Cell::new(0u32);
    runner(4_000)
        .run(&edits(), |edits| {
            let text = mutate(&valid, &edits);
            match MapState::from_json(&text, "map.json") {
                // A map that parses is checked when restored: an error or a
                // map, never a panic.
                Ok(state) => {
                    if state.restore().is_err() {
                        refused.set(refused.get() + 1);
                    }
                }
                Err(e) => {
                    refused.set(refused.get() + 1);
                    let msg = e.to_string();
                    prop_assert!(msg.contains("map.json:"), "{}", msg);
                }
            }
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(
        refused.get() > cases(4_000) / 3,
        "{} refused",
        refused.get()
    );
}
