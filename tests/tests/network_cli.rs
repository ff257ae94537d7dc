//! `cogmap train` and `cogmap eval-network` through the real binary, and the
//! shipped networks on held-out patterns:
//! - bad network files (corrupt, wrong version, other robot, missing) are
//!   refused with exit 2 and a message naming the file;
//! - the same seed gives a byte-identical network file (small problem);
//! - the eval report has the fields of the issue;
//! - each shipped network stays within a stated error bound on fresh
//!   patterns from the test worlds and beats the inverse sensor model.

use std::path::Path;
use std::process::Output;

use cogmap_actors::neural::encoding::GridLayout;
use cogmap_actors::neural::inverse_model::{InverseModelParams, InverseSensorModel};
use cogmap_config::{Config, RobotFile};
use cogmap_runtime::training::{evaluate, resolve_network, worlds_for, PatternSource};
use rand::SeedableRng;

use cogmap_tests::{run_cogmap as run, scratch_dir as scratch};

fn path_str(p: &Path) -> &str {
    p.to_str().expect("utf-8 temp path")
}

/// Exit code 2 and a message that names `file` and contains `what`.
fn assert_refused(output: &Output, file: &Path, what: &str) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    assert!(stderr.contains(path_str(file)), "stderr: {stderr}");
    assert!(stderr.contains(what), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "stderr: {stderr}");
}

#[test]
fn bad_network_files_are_refused_with_exit_2() {
    let dir = scratch("bad");
    let shipped_khepera = cogmap_config::networks::shipped("khepera").expect("shipped");
    let shipped_nomad = cogmap_config::networks::shipped("nomad200").expect("shipped");

    let corrupt = dir.join("corrupt.json");
    std::fs::write(&corrupt, &shipped_khepera[..shipped_khepera.len() / 3]).expect("write");
    let wrong_version = dir.join("v99.json");
    std::fs::write(
        &wrong_version,
        shipped_khepera.replacen("\"version\": 1", "\"version\": 99", 1),
    )
    .expect("write");
    let other_robot = dir.join("nomad.json");
    std::fs::write(&other_robot, shipped_nomad).expect("write");
    let missing = dir.join("missing.json");

    // The default configuration is a Khepera.
    for (file, what) in [
        (&corrupt, "not a cogmap network file"),
        (&wrong_version, "version 99"),
        (&other_robot, "trained for robot `nomad200`"),
        (&missing, "No such file"),
    ] {
        let output = run(&[
            "eval-network",
            "--network",
            path_str(file),
            "--patterns",
            "10",
        ]);
        assert_refused(&output, file, what);
    }

    // The same through the config's `neural.network`.
    let config = dir.join("cogmap.toml");
    std::fs::write(&config, "[neural]\nnetwork = \"v99.json\"\n").expect("write");
    let output = run(&[
        "eval-network",
        "--config",
        path_str(&config),
        "--patterns",
        "10",
    ]);
    assert_refused(&output, &wrong_version, "version 99");
}

#[test]
fn the_same_seed_gives_a_byte_identical_network_file() {
    let dir = scratch("seed");
    let config = dir.join("small.toml");
    std::fs::write(
        &config,
        "[neural.training]\nsamples = 400\nepochs_per_cycle = 3\nmax_cycles = 2\nmax_hidden_units = 2\n",
    )
    .expect("write");
    let train = |seed: &str, out: &Path| {
        let output = run(&[
            "train",
            "--config",
            path_str(&config),
            "--seed",
            seed,
            "--out",
            path_str(out),
        ]);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        std::fs::read(out).expect("network written")
    };
    let a = train("5", &dir.join("a.json"));
    let b = train("5", &dir.join("b.json"));
    let c = train("6", &dir.join("c.json"));
    assert_eq!(a, b, "same seed, different files");
    assert_ne!(a, c, "different seeds, same file");
    let text = String::from_utf8(a).expect("utf-8");
    assert!(text.contains("\"robot\": \"khepera\"") && text.contains("\"seed\": 5"));

    // The trained file is accepted by eval-network, whose report has the fields.
    let report = dir.join("report.json");
    let svg = dir.join("error.svg");
    let output = run(&[
        "eval-network",
        "--network",
        path_str(&dir.join("a.json")),
        "--patterns",
        "200",
        "--report",
        path_str(&report),
        "--svg",
        path_str(&svg),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("report")).expect("json");
    for field in [
        "cross_entropy",
        "accuracy",
        "baseline_cross_entropy",
        "baseline_accuracy",
        "hidden_units",
        "hidden_layers",
        "grid_us",
    ] {
        assert!(report[field].is_number(), "{field} missing in {report}");
    }
    assert_eq!(report["patterns"], 200);
    assert!(report["grid_us"].as_f64().is_some_and(|t| t > 0.0));
    let picture = std::fs::read_to_string(&svg).expect("svg");
    assert!(picture.starts_with("<svg") && picture.matches("<rect").count() > 14 * 14);
}

/// Evaluates the shipped network of `robot` on fresh test-world patterns.
fn shipped_on_held_out(robot: &str, patterns: usize) -> cogmap_runtime::training::Evaluation {
    let file = RobotFile::resolve(robot).expect("preset");
    let model = file.model.clone();
    let layout = GridLayout::new(&model).expect("layout");
    let trained = resolve_network(&Config::default(), &model, None).expect("shipped network");
    let source = PatternSource::new(
        &file,
        &layout,
        worlds_for(&model, true).expect("test worlds"),
    )
    .expect("worlds");
    let mut rng = rand_pcg::Pcg64::seed_from_u64(2024);
    let held_out = source
        .generate(patterns, 16, &mut rng, &mut |_| {})
        .expect("patterns");
    let inverse = InverseSensorModel::new(
        &model,
        &layout,
        file.physics.ir.noise_abs,
        InverseModelParams::default(),
    );
    evaluate(&trained, &layout, &inverse, &held_out)
}

#[test]
fn shipped_networks_stay_within_their_error_bound_and_beat_the_inverse_model() {
    // Bounds: mean cross-entropy per pattern on 3000 fresh test-world
    // patterns (the shipped files measure about 0.15 and 0.33).
    for (robot, bound) in [("khepera", 0.20), ("nomad200", 0.40)] {
        let e = shipped_on_held_out(robot, 3_000);
        assert!(e.cross_entropy < bound, "{robot}: {e:?}");
        assert!(e.cross_entropy < e.baseline_cross_entropy, "{robot}: {e:?}");
        assert!(e.accuracy > e.baseline_accuracy, "{robot}: {e:?}");
    }
}

#[test]
fn bad_training_arguments_exit_2() {
    let output = run(&["train", "--samples", "5", "--out", "/dev/null"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    assert!(stderr.contains("training.samples"), "stderr: {stderr}");
    let output = run(&["eval-network", "--patterns", "0"]);
    assert_eq!(output.status.code(), Some(2));
    // Absurd counts are refused up front, not a failed allocation (a panic).
    let huge = u64::MAX.to_string();
    let output = run(&["train", "--samples", &huge, "--out", "/dev/null"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    assert!(
        stderr.contains("training.samples: must be in [10, 2000000]"),
        "stderr: {stderr}"
    );
    let output = run(&["eval-network", "--patterns", &huge]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    assert!(
        stderr.contains("--patterns must be in [1, 2000000]"),
        "stderr: {stderr}"
    );
    // An output path in a missing directory is refused before training starts.
    let output = run(&[
        "train",
        "--samples",
        "100",
        "--out",
        "/nonexistent-dir/net.json",
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    assert!(
        stderr.contains("/nonexistent-dir") && !stderr.contains("epoch"),
        "stderr: {stderr}"
    );
}
