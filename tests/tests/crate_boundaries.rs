//! The learner never sees ground truth, by crate structure: the actors
//! crate's dependency closure (read from `cargo metadata`) holds neither
//! the simulator nor the Khepera driver nor the runtime, and its sources
//! never name the simulator's part of a robot file. See
//! docs/architecture.md, "Crates".

use std::collections::{BTreeSet, HashMap};
use std::path::Path;
use std::process::Command;

use serde_json::Value;

/// Crates the learner must not reach: they hold worlds, true poses, sensor
/// noise, the evaluation that reads them, or the replay driver (the
/// learner must not know whether its frames are live or replayed).
const FORBIDDEN: &[&str] = &[
    "cogmap-sim",
    "cogmap-khepera",
    "cogmap-replay",
    "cogmap-runtime",
];

fn workspace_root() -> &'static Path {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
}

/// Every workspace package's declared dependencies: name → [(dependency, kind)],
/// kind `None` for a normal dependency, else `"dev"` or `"build"`.
fn declared_dependencies() -> HashMap<String, Vec<(String, Option<String>)>> {
    let output = Command::new(env!("CARGO"))
        .args([
            "metadata",
            "--format-version",
            "1",
            "--no-deps",
            "--offline",
        ])
        .current_dir(workspace_root())
        .output()
        .expect("cargo metadata runs");
    assert!(
        output.status.success(),
        "cargo metadata failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let metadata: Value = serde_json::from_slice(&output.stdout).expect("metadata is JSON");
    let packages = metadata["packages"].as_array().expect("packages");
    packages
        .iter()
        .map(|p| {
            let name = p["name"].as_str().expect("name").to_string();
            let deps = p["dependencies"]
                .as_array()
                .expect("dependencies")
                .iter()
                .map(|d| {
                    (
                        d["name"].as_str().expect("dependency name").to_string(),
                        d["kind"].as_str().map(str::to_string),
                    )
                })
                .collect();
            (name, deps)
        })
        .collect()
}

/// The workspace crates `root` reaches: all of its own dependencies (dev
/// ones too, so that its tests cannot reach them either), then the normal
/// and build dependencies of each crate reached.
fn closure(root: &str, deps: &HashMap<String, Vec<(String, Option<String>)>>) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut stack: Vec<String> = deps[root].iter().map(|(d, _)| d.clone()).collect();
    while let Some(name) = stack.pop() {
        if !seen.insert(name.clone()) {
            continue;
        }
        if let Some(next) = deps.get(&name) {
            stack.extend(
                next.iter()
                    .filter(|(_, kind)| kind.as_deref() != Some("dev"))
                    .map(|(d, _)| d.clone()),
            );
        }
    }
    seen
}

#[test]
fn the_actors_cannot_reach_the_simulator_or_the_khepera_driver() {
    let deps = declared_dependencies();
    for root in ["cogmap-actors", "cogmap-robot", "cogmap-config"] {
        let reached = closure(root, &deps);
        let bad: Vec<&str> = FORBIDDEN
            .iter()
            .copied()
            .filter(|f| reached.contains(*f))
            .collect();
        assert!(
            bad.is_empty(),
            "{root} reaches {bad:?} (its closure: {reached:?}); the learner must not see the world"
        );
    }
    let actors = closure("cogmap-actors", &deps);
    assert!(actors.contains("cogmap-robot") && actors.contains("cogmap-config"));
}

#[test]
fn the_closure_check_sees_a_simulator_dependency() {
    // The check itself: a crate that does depend on the simulator is caught.
    let deps = declared_dependencies();
    assert!(closure("cogmap-runtime", &deps).contains("cogmap-sim"));
    assert!(closure("cogmap-khepera", &deps).contains("cogmap-sim"));
}

/// Every `.rs` file under `dir`.
fn sources(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("readable source dir") {
        let path = entry.expect("dir entry").path();
        if path.is_dir() {
            sources(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

#[test]
fn the_actors_never_name_the_simulators_part_of_a_robot_file() {
    // The robot file's noise and beam figures are parsed by the config
    // crate, which the actors depend on; they receive only `RobotModel`.
    let mut files = Vec::new();
    for dir in ["actors/src", "actors/benches", "drivers/interface/src"] {
        let path = workspace_root().join(dir);
        if path.is_dir() {
            sources(&path, &mut files);
        }
    }
    assert!(files.len() > 10, "found the actors' sources");
    for file in files {
        let text = std::fs::read_to_string(&file).expect("readable source");
        for name in [
            "RobotFile",
            "SensorPhysics",
            "IrPhysics",
            "SonarPhysics",
            "robot_file(",
        ] {
            assert!(
                !text.contains(name),
                "{} names `{name}`: the simulator's figures are not the learner's",
                file.display()
            );
        }
    }
}
