//! `cogmap bench` and `cogmap worlds generate` through the real binary:
//! the `smoke` suite runs end to end with two jobs and writes a report of
//! worlds × seeds × variations runs with every field, each judged by the
//! suite's criteria, and a contact sheet with one thumbnail per run; a
//! bench run is the same run as `cogmap sim` with that seed; a bad suite
//! exits 2 at its line; generated worlds are deterministic and load.

use std::path::Path;
use std::process::{Command, Output};

use cogmap_tests::{cogmap_binary, scratch_dir};
use serde_json::Value;

fn cogmap_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(cogmap_binary())
        .current_dir(dir)
        .args(args)
        .output()
        .expect("run cogmap")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The fields docs/architecture.md §5 and issue 7 promise in every sim report.
const REPORT_FIELDS: &[&str] = &[
    "world",
    "robot",
    "seed",
    "explorer",
    "partitions",
    "free_partitions",
    "error",
    "coverage",
    "sim_time_s",
    "wall_time_s",
    "distance_m",
    "obstacles_modelled",
    "actor_restarts",
    "utility_curve",
    "coverage_curve",
    "error_curve",
    "time_to_coverage",
    "distance_to_coverage",
    "collisions",
    "escalated",
    "modelling",
    "p_min",
    "partitions_over_p_min",
    "speedup",
];

#[test]
fn the_smoke_suite_runs_end_to_end_with_a_report_and_a_contact_sheet() {
    let dir = scratch_dir("bench-smoke");
    let out = cogmap_in(
        &dir,
        &[
            "bench", "--suite", "smoke", "--seeds", "2", "--jobs", "2", "--report", "r.json",
            "--svg", "s.svg",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let table = String::from_utf8_lossy(&out.stdout).into_owned();
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("r.json")).expect("report"))
            .expect("JSON");

    // 2 worlds × 2 seeds × 2 variations, each combination once.
    let runs = report["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 2 * 2 * 2, "{table}");
    let mut combos: Vec<(String, String, u64)> = runs
        .iter()
        .map(|r| {
            (
                r["world"].as_str().expect("world").to_string(),
                r["variation"].as_str().expect("variation").to_string(),
                r["seed"].as_u64().expect("seed"),
            )
        })
        .collect();
    combos.sort();
    combos.dedup();
    assert_eq!(combos.len(), 8);
    for w in ["lab", "generated:khepera:1"] {
        for v in ["base", "scale-1.5"] {
            for s in [1, 2] {
                assert!(combos.contains(&(w.into(), v.into(), s)), "{w} {v} {s}");
            }
        }
    }

    let mut passed = 0;
    for run in runs {
        assert!(run["run_error"].is_null(), "{run}");
        let r = &run["report"];
        for field in REPORT_FIELDS {
            assert!(r.get(field).is_some(), "field {field} missing in {r}");
        }
        for key in ["50", "90", "95"] {
            assert!(r["time_to_coverage"].get(key).is_some(), "{r}");
            assert!(r["distance_to_coverage"].get(key).is_some(), "{r}");
        }
        // A curve point every 10 simulated s, from 0 to the end (400 s).
        let curve = r["coverage_curve"].as_array().expect("curve");
        assert_eq!(curve.len(), 41, "{r}");
        assert_eq!(r["error_curve"].as_array().expect("curve").len(), 41);
        assert_eq!(curve.last().expect("point")[0].as_f64(), Some(400.0));
        assert_eq!(r["sim_time_s"].as_f64(), Some(400.0));
        assert!(r["p_min"].as_u64().expect("p_min") > 0);
        assert!(
            r["modelling"]["aborted"].get("lost-contact").is_some(),
            "{r}"
        );
        // The verdict follows the suite's criteria: coverage ≥ 0.9, e ≤ 0.15.
        let coverage = r["coverage"].as_f64().expect("coverage");
        let error = r["error"].as_f64().expect("error");
        let escalated = r["escalated"].as_bool().expect("escalated");
        let pass = coverage >= 0.9 && error <= 0.15 && !escalated;
        assert_eq!(run["pass"].as_bool(), Some(pass), "{run}");
        assert_eq!(run["failed"].as_array().expect("failed").is_empty(), pass);
        passed += usize::from(pass);
        // The scaled variation runs in the scaled world.
        if run["variation"] == "scale-1.5" && run["world"] == "lab" {
            assert!(r["p_min"].as_u64() == Some(19), "{r}");
        }
    }
    let summary = &report["summary"];
    assert_eq!(summary["runs"].as_u64(), Some(8));
    assert_eq!(summary["passed"].as_u64(), Some(passed as u64));
    let groups = summary["groups"].as_array().expect("groups");
    assert_eq!(groups.len(), 4);
    for g in groups {
        assert_eq!(g["runs"].as_u64(), Some(2));
        // Every group appears in the table with its pass count.
        let row = table
            .lines()
            .find(|l| {
                l.starts_with(g["world"].as_str().expect("world"))
                    && l.contains(g["variation"].as_str().expect("variation"))
            })
            .unwrap_or_else(|| panic!("no row for {g} in\n{table}"));
        assert!(row.contains(&format!("{}/2", g["passed"])), "{row}");
    }

    // The contact sheet parses and holds one thumbnail (a map picture) per run.
    let mut thumbnails = 0;
    let mut nested_svgs = 0;
    for event in svg::open(dir.join("s.svg"), &mut String::new()).expect("SVG parses") {
        if let svg::parser::Event::Tag(name, svg::node::element::tag::Type::Start, attrs) = event {
            if name == "g" && attrs.get("class").map(|v| v.to_string()) == Some("thumbnail".into())
            {
                thumbnails += 1;
            }
            if name == "svg" {
                nested_svgs += 1;
            }
        }
    }
    assert_eq!(thumbnails, 8);
    // The sheet's own root plus a frame and the picture per run.
    assert_eq!(nested_svgs, 1 + 2 * 8);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bench_run_is_the_sim_run_of_its_seed() {
    let dir = scratch_dir("bench-vs-sim");
    std::fs::write(
        dir.join("one.toml"),
        "name = \"one\"\nrobot = \"khepera\"\nduration = 300.0\nworlds = [\"lab\"]\n",
    )
    .expect("suite");
    let bench = cogmap_in(
        &dir,
        &[
            "bench", "--suite", "one.toml", "--seeds", "2", "--jobs", "2", "--report", "b.json",
        ],
    );
    assert!(bench.status.success(), "{}", stderr(&bench));
    let sim = cogmap_in(
        &dir,
        &[
            "sim",
            "--world",
            "lab",
            "--seed",
            "2",
            "--duration",
            "300",
            "--report",
            "s.json",
        ],
    );
    assert!(sim.status.success(), "{}", stderr(&sim));
    let b: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("b.json")).expect("b"))
        .expect("JSON");
    let mut from_bench = b["runs"][1]["report"].clone();
    assert_eq!(from_bench["seed"].as_u64(), Some(2));
    let mut from_sim: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("s.json")).expect("s"))
            .expect("JSON");
    for r in [&mut from_bench, &mut from_sim] {
        let o = r.as_object_mut().expect("object");
        o.remove("wall_time_s");
        o.remove("speedup");
    }
    assert_eq!(from_bench, from_sim);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn explorers_are_compared_with_curves() {
    let dir = scratch_dir("bench-explorers");
    std::fs::write(
        dir.join("one.toml"),
        "name = \"one\"\nrobot = \"khepera\"\nduration = 200.0\nworlds = [\"lab\"]\n",
    )
    .expect("suite");
    let out = cogmap_in(
        &dir,
        &[
            "bench",
            "--suite",
            "one.toml",
            "--seeds",
            "2",
            "--explorer",
            "active,random",
            "--report",
            "r.json",
            "--svg",
            "s.svg",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let r: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("r.json")).expect("r"))
        .expect("JSON");
    assert_eq!(r["explorers"], serde_json::json!(["active", "random"]));
    let runs = r["runs"].as_array().expect("runs");
    assert_eq!(runs.len(), 4);
    for e in ["active", "random"] {
        assert_eq!(runs.iter().filter(|x| x["explorer"] == e).count(), 2, "{e}");
        assert_eq!(
            runs.iter()
                .filter(|x| x["explorer"] == e && x["report"]["explorer"] == e)
                .count(),
            2
        );
    }
    let groups = r["summary"]["groups"].as_array().expect("groups");
    assert_eq!(groups.len(), 2);
    for g in groups {
        // Coverage quartiles every 10 s from 0 to 200 s.
        assert_eq!(
            g["coverage_band"].as_array().expect("band").len(),
            21,
            "{g}"
        );
        assert!(g.get("utility_band").is_some());
    }
    let svg = std::fs::read_to_string(dir.join("s.svg")).expect("svg");
    assert_eq!(svg.matches("class=\"curves\"").count(), 1);
    assert_eq!(svg.matches("class=\"plot\"").count(), 2);
    assert_eq!(svg.matches("class=\"thumbnail\"").count(), 4);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_suite_exits_2_at_its_line() {
    let dir = scratch_dir("bench-bad");
    std::fs::write(
        dir.join("bad.toml"),
        "name = \"bad\"\nduration = 60.0\nworlds = [\"lab\"]\n\n[[variation]]\nname = \"x\"\nscale = -2.0\n",
    )
    .expect("suite");
    let out = cogmap_in(&dir, &["bench", "--suite", "bad.toml"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("bad.toml:7:9: variation[0].scale"),
        "{}",
        stderr(&out)
    );
    let out = cogmap_in(&dir, &["bench", "--suite", "no-such-suite"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(stderr(&out).contains("--suite"), "{}", stderr(&out));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn generated_worlds_are_deterministic_and_load() {
    let dir = scratch_dir("worlds-generate");
    let printed = cogmap_in(
        &dir,
        &["worlds", "generate", "--robot", "khepera", "--seed", "5"],
    );
    assert!(printed.status.success(), "{}", stderr(&printed));
    let to_file = cogmap_in(
        &dir,
        &[
            "worlds", "generate", "--robot", "khepera", "--seed", "5", "--out", "w.toml",
        ],
    );
    assert!(to_file.status.success(), "{}", stderr(&to_file));
    let text = std::fs::read_to_string(dir.join("w.toml")).expect("world file");
    assert_eq!(text, String::from_utf8_lossy(&printed.stdout));
    assert!(text.contains("name = \"generated-khepera-5\""), "{text}");
    let other = cogmap_in(
        &dir,
        &["worlds", "generate", "--robot", "nomad200", "--seed", "5"],
    );
    assert_ne!(other.stdout, printed.stdout);
    // The file is a world every command takes: the ideal map of it is exact.
    let ideal = cogmap_in(&dir, &["ideal", "--world", "w.toml"]);
    assert!(ideal.status.success(), "{}", stderr(&ideal));
    assert!(
        String::from_utf8_lossy(&ideal.stdout).contains("error = 0.0000"),
        "{}",
        String::from_utf8_lossy(&ideal.stdout)
    );
    // `generated:ROBOT:SEED` names the same world wherever a world is named.
    let sim = cogmap_in(
        &dir,
        &[
            "sim",
            "--world",
            "generated:khepera:5",
            "--duration",
            "20",
            "--report",
            "g.json",
        ],
    );
    assert!(sim.status.success(), "{}", stderr(&sim));
    let g: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("g.json")).expect("g"))
        .expect("JSON");
    assert_eq!(g["world"], "generated-khepera-5");
    let bad = cogmap_in(
        &dir,
        &["worlds", "generate", "--robot", "r2d2", "--seed", "1"],
    );
    assert_eq!(bad.status.code(), Some(2));
    assert!(stderr(&bad).contains("--robot"), "{}", stderr(&bad));
    let _ = std::fs::remove_dir_all(&dir);
}
