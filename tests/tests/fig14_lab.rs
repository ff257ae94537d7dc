//! The paper's Fig. 14 on the lab, over seeds: counter-based active
//! exploration keeps the median map uncertainty U_m(t) below the random
//! walk's after the first target.
//!
//! Ten seeds of each explorer (1,800 simulated s, the release binary's
//! `cogmap bench --explorer active,random`), on both of the axes
//! `tests/scripts/fig14.py` reads:
//! - the paper's, t counting exploring trajectories: the median over seeds
//!   of U_m after the t-th selection, for every t from 1 (the selection
//!   after the first target's trip; at t = 0 both have the same map and
//!   counters) to the fewest selections of any run;
//! - simulated time: on a 10 s grid from the latest first selection of any
//!   run, each run's value after its last selection at or before t.
//!
//! Today active's median lies below random's at every t on both. The test
//! asks for every t on the paper's axis, nine in ten grid times and the end
//! of the run on the time axis. Fewer seeds do not show it reliably (at an
//! earlier release 3 seeds showed it at 94 % of the grid times, 5 at 84 %),
//! which is why it takes ten.

use cogmap_tests::{run_bench, scratch_dir};

const SUITE: &str = r#"
name = "fig14-lab"
description = "the lab, 1,800 s, for the Fig. 14 comparison"
robot = "khepera"
duration = 1800.0
seeds = 10
worlds = ["lab"]

[criteria]
min_coverage = 0.95
max_error = 0.10

[[variation]]
name = "base"
"#;

/// A run's U_m after its last selection at or before `t`, if any.
fn utility_at(curve: &[(f64, f64)], t: f64) -> Option<f64> {
    curve
        .iter()
        .take_while(|(at, _)| *at <= t)
        .last()
        .map(|&(_, u)| u)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

#[test]
fn active_exploration_keeps_the_lab_less_uncertain_than_a_random_walk() {
    let dir = scratch_dir("fig14-lab");
    let (report, table) = run_bench(&dir, SUITE, &["--explorer", "active,random"]);
    let curves = |explorer: &str| -> Vec<Vec<(f64, f64)>> {
        report["runs"]
            .as_array()
            .expect("runs")
            .iter()
            .filter(|r| r["explorer"] == explorer)
            .map(|r| {
                r["report"]["utility_curve"]
                    .as_array()
                    .expect("utility_curve")
                    .iter()
                    .map(|p| {
                        let u = p.as_array().expect("[t, U_m]");
                        (u[0].as_f64().expect("t"), u[1].as_f64().expect("U_m"))
                    })
                    .collect()
            })
            .collect()
    };
    let (active, random) = (curves("active"), curves("random"));
    assert_eq!((active.len(), random.len()), (10, 10), "{table}");
    for c in active.iter().chain(&random) {
        assert!(!c.is_empty(), "every run selects a target\n{table}");
        assert!(c.iter().all(|(_, u)| u.is_finite()), "U_m finite: {c:?}");
    }
    let start = active
        .iter()
        .chain(&random)
        .map(|c| c[0].0)
        .fold(0.0, f64::max);
    let grid: Vec<f64> = (0..)
        .map(|k| start + 10.0 * k as f64)
        .take_while(|t| *t <= 1800.0)
        .collect();
    assert!(grid.len() > 100, "the first targets come early: {start} s");
    let median_at = |runs: &[Vec<(f64, f64)>], t: f64| {
        median(runs.iter().filter_map(|c| utility_at(c, t)).collect())
    };
    let below: Vec<bool> = grid
        .iter()
        .map(|&t| median_at(&active, t) < median_at(&random, t))
        .collect();
    let share = below.iter().filter(|b| **b).count() as f64 / grid.len() as f64;
    assert!(
        share >= 0.9,
        "active's median U_m below random's at {:.0} % of the grid times\n{table}",
        share * 100.0
    );
    // The paper's axis: after the t-th selection, t ≥ 1.
    let fewest = active
        .iter()
        .chain(&random)
        .map(Vec::len)
        .min()
        .expect("runs");
    assert!(fewest > 10, "every run selects often: {fewest} selections");
    let median_after =
        |runs: &[Vec<(f64, f64)>], t: usize| median(runs.iter().map(|c| c[t].1).collect());
    for t in 1..fewest {
        let (a, r) = (median_after(&active, t), median_after(&random, t));
        assert!(
            a < r,
            "after {t} trajectories active's median U_m {a:.3} is not below random's {r:.3}\n{table}"
        );
    }
    assert!(
        below.last() == Some(&true),
        "at the end: active {} vs random {}",
        median_at(&active, 1800.0),
        median_at(&random, 1800.0)
    );
}
