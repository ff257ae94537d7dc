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

    // The office's rooms are entered and covered on at least one seed of
    // three (today 2: coverage 0.97 and 0.98); the other worlds on at
    // least two (today 3 of 3 each).
    let groups = summary["groups"].as_array().expect("groups");
    assert_eq!(groups.len(), 3, "{table}");
    for g in groups {
        let passed = g["passed"].as_u64().expect("passed");
        let least = if g["world"] == "office" { 1 } else { 2 };
        assert!(
            passed >= least,
            "{}: {passed} of 3 passed\n{table}",
            g["world"]
        );
    }
    // The whole matrix: at least 7 of the 9 runs pass (today 8), with a
    // median e of at most 0.15 (today 0.112).
    let passed = summary["passed"].as_u64().expect("passed");
    assert!(passed >= 7, "{passed} of 9 passed\n{table}");
    let median = median_error(&report);
    assert!(median <= 0.15, "median e {median} over the matrix\n{table}");
    assert_runs_undisturbed(&report);
    for run in report["runs"].as_array().expect("runs") {
        let r = &run["report"];
        assert_eq!(r["collisions"].as_u64(), Some(0), "{r}");
    }
}

const CORRIDOR: &str = r#"
name = "nomad-corridor"
description = "the paper's corridor, for the test command"
robot = "nomad200"
duration = 10800.0
seeds = 3
worlds = ["corridor"]

[criteria]
min_coverage = 0.85
"#;

/// The paper's corridor (20 × 2.5 m, 0.45 m cabinets along both walls):
/// a Nomad passing a cabinet turns less than the turn that ends an edge,
/// so its face is found only as a step of the wall the side sonars range.
/// Every seed covers the corridor with e at most 0.20 (today 0.161, 0.175
/// and 0.177; 0.248, 0.224 and 0.227 before the step was detected, when
/// the learned outline was the corridor's rectangle without its cabinets).
#[test]
fn the_nomad_models_the_corridors_cabinets() {
    let dir = scratch_dir("nomad-corridor");
    let (report, table) = run_bench(&dir, CORRIDOR, &[]);
    assert_eq!(report["summary"]["runs"].as_u64(), Some(3), "{table}");
    for run in report["runs"].as_array().expect("runs") {
        let r = &run["report"];
        let e = r["error"].as_f64().expect("e");
        assert!(
            run["pass"].as_bool() == Some(true) && e <= 0.20,
            "seed {}: e {e}\n{table}",
            run["seed"]
        );
    }
    assert_runs_undisturbed(&report);
}
