//! Closed-loop tests of obstacle modelling: the real [`Simulator`] gives
//! frames (raw readings and encoder odometry with the default noise), the
//! [`Interpreter`] integrates the shipped network's grid, the
//! [`ObstacleModeller`] decides, and the [`ReactiveController`] turns its
//! goals into velocity commands for the simulator. No tokio: time is stepped.
//!
//! Odometry starts at the world's start pose (`Simulator::new`), so the
//! outline (odometry frame) is compared with the true corners directly.

use std::time::Duration;

use cogmap_actors::boundary_follow::{ModellerParams, ObstacleModeller, Step};
use cogmap_actors::interpret::Interpreter;
use cogmap_actors::motion::ReactiveController;
use cogmap_actors::msg::{AbortReason, ModellingOutcome, ObstacleModelled};
use cogmap_config::schema::{MapSection, MotionSection, NeuralSection, SimSection};
use cogmap_config::{RobotFile, RobotModel};
use cogmap_sim::Simulator;
use cogmap_sim::World;

/// The `[map]` section and frame period used for a robot: the defaults are
/// Khepera-scale (d_ε = 3 cm, σ = 5 mm for 1 cm cells); the Nomad 200's
/// 13 cm cells need them scaled (σ about half a cell, d_ε 20 cm), and its
/// example config polls at 5 Hz.
fn robot_settings(model: &RobotModel) -> (MapSection, Duration) {
    if model.name == "nomad200" {
        let map = MapSection {
            d_epsilon: Some(0.2),
            point_sigma: Some(0.065),
            ..MapSection::default()
        };
        (map, Duration::from_millis(200))
    } else {
        (MapSection::default(), Duration::from_millis(100))
    }
}

/// Runs one modelling episode to its end (or `limit` of simulated time).
fn model_episode(robot: &str, world_toml: &str, seed: u64, limit: Duration) -> ModellingOutcome {
    let file = RobotFile::resolve(robot).expect("preset");
    let model = file.model.clone();
    let (map, period) = robot_settings(&model);
    let world = World::from_toml_str(world_toml, "test world").expect("world");
    let sim_section = SimSection {
        seed,
        ..SimSection::default()
    };
    let mut sim = Simulator::new(file, world, &sim_section).expect("simulator");
    let mut controller = ReactiveController::new(&model, &MotionSection::default(), period);
    let mut interpreter =
        Interpreter::shipped(&model, NeuralSection::default().l_max).expect("shipped network");
    let mut modeller = ObstacleModeller::new(
        ModellerParams::new(&model, &map, &MotionSection::default()),
        vec![],
    );
    let mut t = Duration::ZERO;
    while t < limit {
        sim.advance_to(t);
        let frame = sim.sense(t);
        let grid = interpreter.on_frame(&frame).expect("frame fits the grid");
        let step = modeller.on_frame(&frame, grid);
        controller.on_frame(t, frame.clone());
        match step {
            Step::Continue { goal, reset_grid } => {
                if reset_grid {
                    interpreter.reset();
                }
                if let Some(goal) = goal {
                    controller.on_goal(t, goal);
                }
            }
            Step::Done(outcome) => return outcome,
        }
        if std::env::var_os("MODELLING_TRACE").is_some() {
            let p = frame.odometry;
            eprintln!(
                "{:6.1} odo ({:.3},{:.3},{:5.1}°) {:?} lines {:?}",
                t.as_secs_f64(),
                p.x,
                p.y,
                p.theta.to_degrees(),
                modeller.phase(),
                modeller
                    .lines()
                    .iter()
                    .map(|l| (l.orientation, (l.offset * 1000.0).round() / 1000.0))
                    .collect::<Vec<_>>()
            );
        }
        sim.set_command(controller.decide(t).cmd);
        t += period;
    }
    panic!(
        "no outcome within {limit:?}; lines so far {:?}",
        modeller.lines()
    );
}

/// The largest distance from each true corner to the nearest modelled one.
fn corner_error(modelled: &ObstacleModelled, truth: &[(f64, f64)]) -> f64 {
    truth
        .iter()
        .map(|&(x, y)| {
            modelled
                .polygon
                .vertices()
                .iter()
                .map(|&(u, v)| (u - x).hypot(v - y))
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max)
}

/// The block's true corners, and a box around it with the Khepera just
/// below its bottom edge, heading +x (block on its left).
const BLOCK: [(f64, f64); 4] = [(0.40, 0.40), (0.60, 0.40), (0.60, 0.55), (0.40, 0.55)];
const BLOCK_WORLD: &str = r#"
name = "block"
bounds = [0.0, 0.0, 1.0, 1.0]
start = [0.45, 0.35, 0.0]
[[obstacle]]
rect = [0.40, 0.40, 0.60, 0.55]
"#;

/// A plain room, the Khepera inside near its bottom wall.
const ROOM: [(f64, f64); 4] = [(0.0, 0.0), (0.5, 0.0), (0.5, 0.3), (0.0, 0.3)];
const ROOM_WORLD: &str = r#"
name = "room"
bounds = [0.0, 0.0, 0.5, 0.3]
start = [0.25, 0.06, 0.0]
"#;

/// The Khepera's outlines must have their corners within this of the truth
/// (two grid cells; measured over seeds 1–12 of the four block/room starts
/// below: at most 1.14 cm block, 0.65 cm block on the right, 1.44 cm block
/// met head on, 0.55 cm room).
const KHEPERA_TOLERANCE: f64 = 0.02;

/// Models `world` with the Khepera for each seed and checks the outline.
fn check_khepera(world: &str, truth: &[(f64, f64)], seeds: std::ops::RangeInclusive<u64>) {
    for seed in seeds {
        let outcome = model_episode("khepera", world, seed, Duration::from_secs(200));
        let ModellingOutcome::Modelled(modelled) = outcome else {
            panic!("seed {seed}: not modelled: {outcome:?}");
        };
        assert_eq!(
            modelled.polygon.vertices().len(),
            truth.len(),
            "seed {seed}: {:?}",
            modelled.polygon.vertices()
        );
        assert_eq!(modelled.lines.len(), truth.len());
        let err = corner_error(&modelled, truth);
        assert!(
            err <= KHEPERA_TOLERANCE,
            "seed {seed}: corner error {err:.4} m, outline {:?}",
            modelled.polygon.vertices()
        );
    }
}

#[test]
fn khepera_models_a_block_from_outside() {
    check_khepera(BLOCK_WORLD, &BLOCK, 1..=3);
}

#[test]
fn khepera_models_a_block_kept_on_its_right() {
    let world = BLOCK_WORLD.replace("start = [0.45, 0.35, 0.0]", "start = [0.55, 0.35, 3.14159]");
    check_khepera(&world, &BLOCK, 1..=2);
}

#[test]
fn khepera_models_a_block_met_head_on() {
    let world = BLOCK_WORLD.replace("start = [0.45, 0.35, 0.0]", "start = [0.30, 0.47, 0.0]");
    check_khepera(&world, &BLOCK, 1..=2);
}

#[test]
fn khepera_models_the_room_it_is_in() {
    check_khepera(ROOM_WORLD, &ROOM, 1..=3);
}

/// In the cluttered `lab` world (the table in the middle has a desk 16 cm
/// to its right and a partition 6 cm above its corner) the robot may drift
/// to a neighbouring obstacle and modelling may then abort, but it must
/// never report a wrong outline.
#[test]
fn khepera_in_clutter_aborts_rather_than_reporting_a_wrong_outline() {
    let table = [(0.40, 0.26), (0.56, 0.26), (0.56, 0.36), (0.40, 0.36)];
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../drivers/sim/worlds/lab.toml"
    ))
    .expect("the lab world file");
    let world = text.replace("start = [0.10, 0.10, 0.0]", "start = [0.45, 0.21, 0.0]");
    let mut modelled_count = 0;
    for seed in 1..=6 {
        match model_episode("khepera", &world, seed, Duration::from_secs(300)) {
            ModellingOutcome::Modelled(m) => {
                let err = corner_error(&m, &table);
                assert_eq!(
                    m.polygon.vertices().len(),
                    4,
                    "seed {seed}: {:?}",
                    m.polygon.vertices()
                );
                assert!(
                    err <= KHEPERA_TOLERANCE,
                    "seed {seed}: wrong outline, error {err:.3} m"
                );
                modelled_count += 1;
            }
            ModellingOutcome::Aborted(reason) => {
                assert!(
                    matches!(
                        reason,
                        AbortReason::BadOutline(_) | AbortReason::NoLine | AbortReason::LostContact
                    ),
                    "seed {seed}: {reason:?}"
                );
            }
        }
    }
    // Measured: seeds 3 and 5 close the outline.
    assert!(
        modelled_count >= 2,
        "only {modelled_count} of 6 seeds modelled the table"
    );
}

/// The Nomad 200 inside a 5 × 4 m room, sonar grid of 13 cm cells: the
/// outline is within 1.5 cells of the true corners (measured: 9–16 cm; the
/// interpreted walls sit about a cell towards the robot).
#[test]
fn nomad_models_the_room_it_is_in() {
    let room = r#"
name = "nroom"
bounds = [0.0, 0.0, 5.0, 4.0]
start = [2.5, 0.6, 0.0]
"#;
    let truth = [(0.0, 0.0), (5.0, 0.0), (5.0, 4.0), (0.0, 4.0)];
    for seed in 1..=2 {
        let outcome = model_episode("nomad200", room, seed, Duration::from_secs(600));
        let ModellingOutcome::Modelled(m) = outcome else {
            panic!("seed {seed}: not modelled: {outcome:?}");
        };
        assert_eq!(m.polygon.vertices().len(), 4);
        let err = corner_error(&m, &truth);
        assert!(err <= 0.2, "seed {seed}: corner error {err:.3} m");
    }
}

#[test]
fn a_seed_gives_the_same_outline_bit_for_bit() {
    let first = model_episode("khepera", BLOCK_WORLD, 5, Duration::from_secs(200));
    let again = model_episode("khepera", BLOCK_WORLD, 5, Duration::from_secs(200));
    assert!(matches!(first, ModellingOutcome::Modelled(_)));
    assert_eq!(first, again);
    let other = model_episode("khepera", BLOCK_WORLD, 6, Duration::from_secs(200));
    assert_ne!(first, other, "the seed must matter (sensor noise, slip)");
}
