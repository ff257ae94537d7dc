//! The learning loop over a small matrix of the `khepera` bench suite,
//! through the real binary (`cogmap bench`): the lab, a test world of the
//! neural interpretation, two generated worlds (one of rooms behind thin
//! walls with doorways), the lab at 1.5× and started at another heading,
//! and robots with other sensor gains and with the low close-range
//! response (each its own trained network) — three seeds each, 3,600
//! simulated s, judged by the suite's criteria (coverage ≥ 0.9, e ≤ 0.15).
//!
//! The bounds are regression guards a margin below what this matrix
//! measured when they were set (24 of 24; README, "The learned maps", has
//! the whole suite), not the issue's goals: a change that makes the loop fail
//! on more seeds, or learn worse maps where it succeeds, fails here. Not
//! one known-good seed: every group has three, and the bounds are on pass
//! counts and medians.

use cogmap_tests::{assert_runs_undisturbed, median_error, run_bench, scratch_dir};

const SUITE: &str = r#"
name = "learning-matrix"
description = "a small matrix of the khepera suite for the test command"
robot = "khepera"
duration = 3600.0
seeds = 3
worlds = ["lab", "khepera-test-b", "generated:khepera:11", "generated:khepera:13"]

[criteria]
min_coverage = 0.9
max_error = 0.15

[[variation]]
name = "base"

[[variation]]
name = "scale-1.5"
worlds = ["lab"]
scale = 1.5

[[variation]]
name = "heading-0.3"
worlds = ["lab"]
heading = 0.3

[[variation]]
name = "khepera-spread"
worlds = ["lab"]
robot = "khepera-spread"

[[variation]]
name = "khepera-low"
worlds = ["lab"]
robot = "khepera-low"
"#;

#[test]
fn the_loop_learns_most_of_a_matrix_of_worlds_scales_headings_and_sensors() {
    let dir = scratch_dir("learning-matrix");
    let (report, table) = run_bench(&dir, SUITE, &[]);
    let summary = &report["summary"];
    assert_eq!(summary["runs"].as_u64(), Some(8 * 3), "{table}");

    // Every group learns on at least two of three seeds (today: all 3 of
    // 3); the lab with a median e of at most 0.05, half the issue's goal
    // (today 0.019; the paper's real Khepera: 0.1275).
    let groups = summary["groups"].as_array().expect("groups");
    assert_eq!(groups.len(), 8, "{table}");
    for g in groups {
        let name = format!("{} / {}", g["world"], g["variation"]);
        let passed = g["passed"].as_u64().expect("passed");
        assert!(passed >= 2, "{name}: {passed} of 3 passed\n{table}");
        if g["world"] == "lab" && g["variation"] == "base" {
            let median = g["error"]["median"].as_f64().expect("median e");
            assert!(median <= 0.05, "{name}: median e {median}\n{table}");
        }
    }
    // The whole matrix: at least 22 of the 24 runs pass (today 24), and the
    // median e over all 24 is under 0.04 (today 0.024; 0.021 before ties
    // of utility went to the trip that visits most).
    let passed = summary["passed"].as_u64().expect("passed");
    assert!(passed >= 22, "{passed} of 24 passed\n{table}");
    let median = median_error(&report);
    assert!(median <= 0.04, "median e {median} over the matrix\n{table}");
    assert_runs_undisturbed(&report);
}
