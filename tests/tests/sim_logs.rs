//! What `cogmap sim` logs: every line carries the simulated time
//! (`t=12.3s`), a heartbeat comes every `log.status_interval_s` simulated
//! seconds with readable figures, and no INFO line dumps a Rust structure
//! (`RectilinearPolygon { … }`), even across a modelling episode.

use cogmap_tests::{run_cogmap, scratch_dir};

/// Struct dumps that must never reach an INFO line.
const DUMPS: &[&str] = &[
    "RectilinearPolygon {",
    "ObstacleModelled {",
    "MapSnapshot {",
    "Partitioning {",
    "Partition {",
    "AxisLine {",
    "Rect {",
    "Some((",
];

#[test]
fn sim_logs_carry_sim_time_heartbeats_and_no_struct_dumps() {
    let dir = scratch_dir("sim-logs");
    let config = dir.join("cogmap.toml");
    std::fs::write(
        &config,
        "[log]\nfilter = \"info\"\nstatus_interval_s = 20.0\n",
    )
    .expect("config");
    // 300 s of the lab: the first obstacle is modelled at about 225 s.
    let out = run_cogmap(&[
        "sim",
        "--config",
        config.to_str().expect("utf-8"),
        "--duration",
        "300",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let lines: Vec<&str> = stderr.lines().collect();
    assert!(
        lines.iter().any(|l| l.contains("modelling finished")),
        "no modelling episode in 300 s: {stderr}"
    );
    let mut times = Vec::new();
    for line in &lines {
        let t = line
            .strip_prefix("t=")
            .and_then(|rest| rest.split_once("s "))
            .and_then(|(t, _)| t.parse::<f64>().ok())
            .unwrap_or_else(|| panic!("no simulated time at the start of: {line}"));
        times.push(t);
        for dump in DUMPS {
            assert!(!line.contains(dump), "a structure dump ({dump}) in: {line}");
        }
        assert!(line.len() < 400, "a {}-character line: {line}", line.len());
    }
    assert!(
        times.windows(2).all(|w| w[0] <= w[1]),
        "time goes back: {times:?}"
    );
    assert_eq!(times.last().copied(), Some(300.0));
    let beats: Vec<&&str> = lines.iter().filter(|l| l.contains(" heartbeat ")).collect();
    // At 20, 40, …, 300 s.
    assert!(
        (14..=16).contains(&beats.len()),
        "{} heartbeats: {beats:#?}",
        beats.len()
    );
    assert!(beats[0].starts_with("t=20.0s"), "{}", beats[0]);
    let last = beats.last().expect("a heartbeat");
    for field in [
        "mode=",
        " partitions=",
        "free_partitions=",
        "distance_m=",
        "u_m=",
        "last_event=",
    ] {
        assert!(last.contains(field), "{field} missing: {last}");
    }
    // Readable values: a known mode, counts and a distance as numbers.
    let value = |key: &str| {
        last.split_whitespace()
            .find_map(|kv| kv.strip_prefix(key))
            .unwrap_or_default()
            .to_string()
    };
    assert!(
        ["exploring", "modelling"].contains(&value("mode=").as_str()),
        "{last}"
    );
    let partitions: u64 = value("partitions=").parse().expect("a count");
    let free: u64 = value("free_partitions=").parse().expect("a count");
    assert!(partitions >= free && partitions > 0, "{last}");
    let distance: f64 = value("distance_m=").parse().expect("metres");
    assert!(distance > 0.0, "{last}");
    let start = lines
        .iter()
        .find(|l| l.contains("starting a new map in the state directory"))
        .expect("the state directory is named");
    assert!(start.contains("state_dir="), "{start}");
    let _ = std::fs::remove_dir_all(&dir);
}
