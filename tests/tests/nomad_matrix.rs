//! The learning loop on the Nomad 200 over a small matrix of the
//! `nomad200` bench suite, through the real binary (`cogmap bench`): the
//! paper's office (rooms off a 1.5 m corridor through 1.0 m doorways), a
//! test world of the neural interpretation (a wall with a 1.2 m doorway)
//! and a generated world — three seeds each, 10,800 simulated s, judged by
//! the suite's criterion (coverage ≥ 0.85).
//!
//! Regression guards a margin below what this matrix measured when they
//! were set (8 of 9; README, "The learned maps", has the whole suite). At
//! the session before, the office passed on no seed — the robot followed
//! its corridor past every door (coverage 0.15) — and the test world on
//! one in three, its robot held still between a desk's end and a wall.
//! The corridor runs on its own: its cabinets are learned only as steps
//! of the wall beside.

use cogmap_tests::{assert_runs_undisturbed, median_error, run_bench, scratch_dir};

const SUITE: &str = r#"
name = "nomad-matrix"
description = "a small matrix of the nomad200 suite for the test command"
robot = "nomad200"
duration = 10800.0
seeds = 3
worlds = ["office", "nomad-test-b", "generated:nomad200:4"]

[criteria]
min_coverage = 0.85
"#;

#[test]
fn the_nomad_learns_rooms_behind_doorways() {
    let dir = scratch_dir("nomad-matrix");
    let (report, table) = run_bench(&dir, SUITE, &[]);
    let summary = &report["summary"];
    assert_eq!(summary["runs"].as_u64(), Some(3 * 3), "{table}");

    // The office's rooms are entered and covered on every seed (today
    // coverage 1.00 on all three, e 0.035, 0.034 and 0.168: seed 3's trace
    // passed a doorway and left that room out), and its e median is within
    // the paper's 0.0676 (today 0.035); the other worlds pass on every
    // seed too.
    let groups = summary["groups"].as_array().expect("groups");
    assert_eq!(groups.len(), 3, "{table}");
    for g in groups {
        let passed = g["passed"].as_u64().expect("passed");
        assert!(passed == 3, "{}: {passed} of 3 passed\n{table}", g["world"]);
    }
    let mut office: Vec<f64> = report["runs"]
        .as_array()
        .expect("runs")
        .iter()
        .filter(|r| r["world"] == "office")
        .map(|r| r["report"]["error"].as_f64().expect("e"))
        .collect();
    office.sort_by(f64::total_cmp);
    assert_eq!(office.len(), 3, "{table}");
    assert!(office[1] <= 0.0676, "office e {office:?}\n{table}");
    // The whole matrix: every run passes (today 9 of 9), with a median e
    // of at most 0.06 (today 0.036; 0.037 before ties of utility went to
    // the trip that visits most, 0.043 before an outline's faces within
    // a grid cell went in on one line, 0.054 before a line's face came from
    // the side of it the robot is on, 0.042 before the trace went into the
    // office's rooms, 0.068 before lines were placed on the sonars'
    // ranges).
    let passed = summary["passed"].as_u64().expect("passed");
    assert!(passed == 9, "{passed} of 9 passed\n{table}");
    let median = median_error(&report);
    assert!(median <= 0.06, "median e {median} over the matrix\n{table}");
    assert_runs_undisturbed(&report);
    for run in report["runs"].as_array().expect("runs") {
        let r = &run["report"];
        assert_eq!(r["collisions"].as_u64(), Some(0), "{r}");
    }
}

const CORRIDOR: &str = r#"
[robot]
model = "nomad200"
[sim]
world = "corridor"
real_time = false
"#;

/// The share of the corridor's cabinets (its obstacles deeper than its
/// 0.1 m walls) that the map persisted in `state` labels occupied.
fn cabinets_occupied(state: &std::path::Path) -> f64 {
    let map: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(state.join("map.json")).expect("map.json"))
            .expect("map.json is JSON");
    let occupied: Vec<[f64; 4]> = map["partitions"]
        .as_array()
        .expect("partitions")
        .iter()
        .filter(|p| p["label"] == "occupied")
        .map(|p| {
            let r = p["rect"].as_array().expect("rect");
            std::array::from_fn(|k| r[k].as_f64().expect("a coordinate"))
        })
        .collect();
    let world = cogmap_sim::World::resolve("corridor").expect("the corridor");
    let cabinets: Vec<_> = world
        .obstacle_rects()
        .filter(|r| r.y1 - r.y0 > 0.2)
        .collect();
    assert_eq!(cabinets.len(), 6, "the corridor's six cabinets");
    let overlap = |c: &cogmap_config::Rect, o: &[f64; 4]| {
        (c.x1.min(o[2]) - c.x0.max(o[0])).max(0.0) * (c.y1.min(o[3]) - c.y0.max(o[1])).max(0.0)
    };
    let total: f64 = cabinets.iter().map(|c| c.area()).sum();
    let covered: f64 = cabinets
        .iter()
        .map(|c| occupied.iter().map(|o| overlap(c, o)).sum::<f64>())
        .sum();
    covered / total
}

/// The paper's corridor (20 × 2.5 m, 0.45 m cabinets along both walls):
/// a Nomad passing a cabinet turns less than the turn that ends an edge,
/// so its face is found only as a step of the wall the side sonars range.
/// Before the step was detected the learned outline was the corridor's
/// rectangle without its cabinets: none of their area occupied. Now, over
/// seeds 1–3, every map covers the corridor (≥ 0.85), labels at least half
/// of the cabinets' area occupied on every seed and 80 % in the median
/// (today 0.78, 0.92 and 0.89).
#[test]
fn the_nomad_models_the_corridors_cabinets() {
    let dir = scratch_dir("nomad-corridor");
    std::fs::write(dir.join("corridor.toml"), CORRIDOR).expect("config");
    let runs: Vec<(f64, f64)> = std::thread::scope(|scope| {
        let handles: Vec<_> = (1..=3)
            .map(|seed| {
                let dir = &dir;
                scope.spawn(move || {
                    let state = dir.join(format!("state-{seed}"));
                    let report = dir.join(format!("report-{seed}.json"));
                    let out = cogmap_tests::run_cogmap(&[
                        "sim",
                        "--config",
                        dir.join("corridor.toml").to_str().expect("utf-8"),
                        "--seed",
                        &seed.to_string(),
                        "--duration",
                        "10800",
                        "--state-dir",
                        state.to_str().expect("utf-8"),
                        "--report",
                        report.to_str().expect("utf-8"),
                    ]);
                    assert!(
                        out.status.success(),
                        "seed {seed}: {}",
                        String::from_utf8_lossy(&out.stderr)
                    );
                    let r: serde_json::Value =
                        serde_json::from_str(&std::fs::read_to_string(&report).expect("report"))
                            .expect("the report is JSON");
                    assert!(!r["escalated"].as_bool().unwrap_or(true), "{r}");
                    assert_eq!(r["actor_restarts"].as_u64(), Some(0), "{r}");
                    let coverage = r["coverage"].as_f64().expect("coverage");
                    (coverage, cabinets_occupied(&state))
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().expect("a run"))
            .collect()
    });
    for (k, &(coverage, cabinets)) in runs.iter().enumerate() {
        assert!(
            coverage >= 0.85 && cabinets >= 0.5,
            "seed {}: coverage {coverage}, cabinets occupied {cabinets}",
            k + 1
        );
    }
    let mut shares: Vec<f64> = runs.iter().map(|r| r.1).collect();
    shares.sort_by(f64::total_cmp);
    assert!(
        shares[1] >= 0.8,
        "median share of the cabinets occupied: {shares:?}"
    );
}
