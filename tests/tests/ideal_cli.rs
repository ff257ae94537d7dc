//! `cogmap ideal` and `cogmap render` through the real binary: the report's
//! fields and figures on the built-in worlds, determinism of the random
//! order, and exit code 2 with a message naming the file for bad input.

use std::path::Path;

use cogmap_actors::map::{MapState, PartitionParams};
use cogmap_runtime::evaluation::ideal::{ideal_map, InsertionOrder};
use cogmap_sim::World;

use cogmap_tests::{run_cogmap as run, scratch_dir};

/// A file in this test process's scratch directory.
fn scratch(name: &str) -> std::path::PathBuf {
    static DIR: std::sync::OnceLock<std::path::PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| scratch_dir("ideal-cli")).join(name)
}

fn report(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("report written"))
        .expect("report is JSON")
}

#[test]
fn ideal_reports_the_goals_on_builtin_worlds() {
    for world in ["lab", "office", "corridor"] {
        let local = scratch(&format!("{world}-local.json"));
        let svg = scratch(&format!("{world}.svg"));
        let out = run(&[
            "ideal",
            "--world",
            world,
            "--report",
            local.to_str().unwrap(),
            "--svg",
            svg.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{world}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(stdout.contains("p_min"), "{stdout}");
        let r = report(&local);
        for key in [
            "partitions",
            "free_partitions",
            "p_min",
            "error",
            "coverage",
            "graph_nodes",
            "graph_arcs",
        ] {
            assert!(r.get(key).is_some(), "{world}: no {key} in {r}");
        }
        assert_eq!(r["world"], world);
        // The default strategy: the paper's rule plus local re-partitioning.
        assert_eq!(r["strategy"], "local");
        let (p, p_min) = (
            r["partitions"].as_u64().unwrap(),
            r["p_min"].as_u64().unwrap(),
        );
        assert!(
            p as f64 <= 1.1 * p_min as f64,
            "{world}: P = {p}, p_min = {p_min}"
        );
        assert_eq!(r["error"].as_f64(), Some(0.0));
        assert_eq!(r["coverage"].as_f64(), Some(1.0));
        assert_eq!(r["graph_nodes"], r["free_partitions"]);
        let text = std::fs::read_to_string(&svg).expect("svg written");
        assert!(text.starts_with("<svg") && text.matches("data-id=").count() as u64 == p);

        let minimal = scratch(&format!("{world}-minimal.json"));
        let out = run(&[
            "ideal",
            "--world",
            world,
            "--strategy",
            "minimal",
            "--report",
            minimal.to_str().unwrap(),
        ]);
        assert!(out.status.success());
        let m = report(&minimal);
        assert_eq!(
            m["partitions"], m["p_min"],
            "{world}: minimal must reach p_min"
        );
    }
}

#[test]
fn random_order_is_deterministic_per_seed() {
    let a = scratch("office-a.json");
    let b = scratch("office-b.json");
    for path in [&a, &b] {
        let out = run(&[
            "ideal",
            "--world",
            "office",
            "--order",
            "random",
            "--seed",
            "7",
            "--report",
            path.to_str().unwrap(),
        ]);
        assert!(out.status.success());
    }
    assert_eq!(
        std::fs::read_to_string(&a).unwrap(),
        std::fs::read_to_string(&b).unwrap()
    );
    let r = report(&a);
    assert_eq!(
        (r["order"].as_str(), r["seed"].as_u64()),
        (Some("random"), Some(7))
    );
    // Whatever the order, `local` stays within 1.1·p_min (issue 9).
    let (p, p_min) = (
        r["partitions"].as_u64().unwrap(),
        r["p_min"].as_u64().unwrap(),
    );
    assert!(p as f64 <= 1.1 * p_min as f64, "P = {p}, p_min = {p_min}");
}

#[test]
fn bad_worlds_exit_2_with_the_file_named() {
    let unknown_key = scratch("unknown-key.toml");
    std::fs::write(
        &unknown_key,
        "name = \"w\"\nbounds = [0.0, 0.0, 1.0, 1.0]\nstart = [0.5, 0.5, 0.0]\ncolour = 3\n",
    )
    .unwrap();
    let out = run(&["ideal", "--world", unknown_key.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("unknown-key.toml:4:"), "{err}");

    let out = run(&[
        "ideal",
        "--world",
        scratch("missing.toml").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.toml"));

    let start_in_obstacle = scratch("start-in-obstacle.toml");
    std::fs::write(
        &start_in_obstacle,
        "name = \"w\"\nbounds = [0.0, 0.0, 1.0, 1.0]\nstart = [0.5, 0.5, 0.0]\n[[obstacle]]\nrect = [0.4, 0.4, 0.6, 0.6]\n",
    )
    .unwrap();
    let out = run(&["ideal", "--world", start_in_obstacle.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("start-in-obstacle.toml") && err.contains("inside"),
        "{err}"
    );

    let out = run(&["ideal", "--world", "lab", "--order", "sideways"]);
    assert_eq!(out.status.code(), Some(2));

    // An unknown name is blamed on the flag that gave it, not on a config key.
    let out = run(&["ideal", "--world", "atlantis"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--world") && err.contains("atlantis") && !err.contains("sim.world"),
        "{err}"
    );
    let out = run(&["ideal", "--world", "lab", "--robot", "r2d2"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--robot") && err.contains("r2d2"), "{err}");
}

#[test]
fn render_draws_a_persisted_map_and_refuses_a_corrupt_one() {
    let world = World::resolve("lab").unwrap();
    let (map, _) = ideal_map(&world, PartitionParams::default(), InsertionOrder::Given, 0).unwrap();
    let snapshot = scratch("lab-state.json");
    std::fs::write(&snapshot, MapState::capture(&map, &[]).to_json()).unwrap();
    let svg = scratch("lab-render.svg");
    let out = run(&[
        "render",
        snapshot.to_str().unwrap(),
        "--svg",
        svg.to_str().unwrap(),
        "--world",
        "lab",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    assert_eq!(text.matches("data-id=").count(), map.len());

    let corrupt = scratch("corrupt-state.json");
    std::fs::write(&corrupt, "{\"version\": 1, \"partitions\": [").unwrap();
    let out = run(&[
        "render",
        corrupt.to_str().unwrap(),
        "--svg",
        svg.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("corrupt-state.json"));
}
