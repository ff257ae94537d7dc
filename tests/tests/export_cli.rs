//! `cogmap export` checked with independent readers: the ROS map_server
//! PGM + YAML through Pillow and PyYAML, the GeoJSON through Python's
//! `json` (`tests/python/check_export.py`), on a hand-written map.json
//! with known free and occupied places and on a map learned by a short
//! `cogmap sim` run; and the exit-2 cases of bad input.
//!
//! Python 3 with Pillow and PyYAML is needed (`.ci/run` installs Pillow);
//! without them the reader checks are skipped with a note, except under CI
//! (`CI` set), where they fail.

use std::path::Path;
use std::process::Command;

use cogmap_tests::{repo_file, run_cogmap, scratch_dir};

/// A 1.0 × 0.6 m room: the bottom half free, the top half occupied except a
/// free pocket on the right (so the image's orientation matters).
const HAND_MAP: &str = r#"{
  "version": 1, "strategy": "paper", "universe_margin": 0.1,
  "universe": [0.0, 0.0, 1.0, 0.6], "enclosed": true,
  "partitions": [
    {"id": 0, "rect": [0.0, 0.0, 1.0, 0.3], "label": "free", "visits": 2.5},
    {"id": 1, "rect": [0.0, 0.3, 0.7, 0.6], "label": "occupied", "visits": 0.0},
    {"id": 2, "rect": [0.7, 0.3, 1.0, 0.6], "label": "free", "visits": 1.0}
  ],
  "lines": [], "negative": [], "next_id": 3,
  "robot": "khepera", "frame": "lab"
}"#;

/// Whether python3 can import Pillow and PyYAML; fails under CI if not.
fn readers_available() -> bool {
    let ok = Command::new("python3")
        .args(["-c", "import PIL, yaml"])
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        assert!(
            std::env::var_os("CI").is_none(),
            "python3 with Pillow and PyYAML is required under CI (.ci/run installs them)"
        );
        eprintln!("note: python3 with Pillow and PyYAML not found; reader checks skipped");
    }
    ok
}

fn check_with_python(map_json: &Path, name: &Path, points: Option<&Path>) {
    let mut cmd = Command::new("python3");
    cmd.arg(repo_file("tests/python/check_export.py"))
        .arg(map_json)
        .arg(name);
    if let Some(p) = points {
        cmd.arg(p);
    }
    let out = cmd.output().expect("python3 runs");
    assert!(
        out.status.success(),
        "check_export.py failed:\n{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprint!("{}", String::from_utf8_lossy(&out.stdout));
}

fn export(input: &Path, format: &str, out: &Path, extra: &[&str]) {
    let mut args = vec![
        "export",
        input.to_str().expect("utf-8 path"),
        "--format",
        format,
        "--out",
        out.to_str().expect("utf-8 path"),
    ];
    args.extend_from_slice(extra);
    let run = run_cogmap(&args);
    assert!(
        run.status.success(),
        "cogmap {args:?}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
}

#[test]
fn a_hand_written_map_exports_with_known_pixels() {
    let dir = scratch_dir("export-hand");
    let map = dir.join("map.json");
    std::fs::write(&map, HAND_MAP).expect("map written");
    let name = dir.join("hand");
    export(&map, "ros", &name, &["--resolution", "0.01"]);
    export(&map, "geojson", &name, &[]);
    let yaml = std::fs::read_to_string(dir.join("hand.yaml")).expect("yaml");
    assert!(yaml.contains("resolution: 0.01\n"), "{yaml}");
    assert!(yaml.contains("origin: [0, 0, 0.0]\n"), "{yaml}");
    let pgm = std::fs::read(dir.join("hand.pgm")).expect("pgm");
    let header = b"P5\n100 60\n255\n";
    assert!(pgm.starts_with(header), "{:?}", &pgm[..16]);
    let pixels = &pgm[header.len()..];
    assert_eq!(pixels.len(), 100 * 60);
    // The top row is y = 0.595: occupied on the left, free on the right.
    assert_eq!(pixels[0], 0);
    assert_eq!(pixels[99], 254);
    // The bottom row is y = 0.005: free.
    assert_eq!(pixels[59 * 100], 254);
    if readers_available() {
        let points = dir.join("points.json");
        std::fs::write(
            &points,
            "[[0.1, 0.1, 254], [0.9, 0.1, 254], [0.35, 0.45, 0], [0.85, 0.5, 254], [0.05, 0.55, 0]]",
        )
        .expect("points written");
        check_with_python(&map, &name, Some(&points));
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_learned_map_exports_from_its_state_directory() {
    let dir = scratch_dir("export-sim");
    let state = dir.join("state");
    let run = run_cogmap(&[
        "sim",
        "--duration",
        "300",
        "--state-dir",
        state.to_str().expect("utf-8 path"),
    ]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let name = dir.join("lab");
    // The default resolution: a quarter of the Khepera's 1 cm grid cell.
    export(&state, "ros", &name, &[]);
    export(&state, "geojson", &name, &[]);
    let yaml = std::fs::read_to_string(dir.join("lab.yaml")).expect("yaml");
    assert!(yaml.contains("resolution: 0.0025\n"), "{yaml}");
    if readers_available() {
        check_with_python(&state.join("map.json"), &name, None);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_input_exits_2_naming_the_problem() {
    let dir = scratch_dir("export-bad");
    let map = dir.join("map.json");
    std::fs::write(&map, HAND_MAP).expect("map written");
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).expect("dir");
    let broken = dir.join("broken.json");
    std::fs::write(&broken, "{\"version\": 1,").expect("written");
    let out = dir.join("out").to_str().expect("utf-8").to_string();
    let cases: Vec<(Vec<String>, &str)> = vec![
        (
            vec![dir.join("missing.json").display().to_string()],
            "missing.json",
        ),
        (vec![empty.display().to_string()], "no map learned"),
        (vec![broken.display().to_string()], "broken.json"),
        (
            vec![map.display().to_string(), "--resolution".into(), "0".into()],
            "--resolution",
        ),
        (
            vec![
                map.display().to_string(),
                "--resolution".into(),
                "1e-7".into(),
            ],
            "coarser",
        ),
    ];
    for (input, needle) in cases {
        let mut args: Vec<String> = vec!["export".into()];
        args.extend(input);
        args.extend(["--format".into(), "ros".into(), "--out".into(), out.clone()]);
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let run = run_cogmap(&argv);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(2), "{argv:?}: {stderr}");
        assert!(stderr.contains(needle), "{argv:?}: {stderr}");
    }
    let run = run_cogmap(&[
        "export",
        map.to_str().expect("utf-8"),
        "--format",
        "geojson",
        "--resolution",
        "0.1",
        "--out",
        &out,
    ]);
    assert_eq!(run.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}
