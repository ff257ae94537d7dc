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
use cogmap_actors::msg::{ModellingOutcome, ObstacleModelled};
use cogmap_config::schema::{MapSection, MotionSection, NeuralSection, SimSection};
use cogmap_config::{RobotModel, World};
use cogmap_drivers::sim::Simulator;

const PERIOD: Duration = Duration::from_millis(100);

/// Runs one modelling episode to its end (or `limit` of simulated time).
fn model_episode(robot: &str, world_toml: &str, seed: u64, limit: Duration) -> ModellingOutcome {
    let model = RobotModel::resolve(robot).expect("preset");
    let world = World::from_toml_str(world_toml, "test world").expect("world");
    let sim_section = SimSection {
        seed,
        ..SimSection::default()
    };
    let mut sim = Simulator::new(model.clone(), world, &sim_section).expect("simulator");
    let mut controller = ReactiveController::new(&model, &MotionSection::default(), PERIOD);
    let mut interpreter =
        Interpreter::shipped(&model, NeuralSection::default().l_max).expect("shipped network");
    let mut modeller =
        ObstacleModeller::new(ModellerParams::new(&model, &MapSection::default()), vec![]);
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
        t += PERIOD;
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

const BLOCK_WORLD: &str = r#"
name = "block"
bounds = [0.0, 0.0, 1.0, 1.0]
start = [0.45, 0.35, 0.0]
[[obstacle]]
rect = [0.40, 0.40, 0.60, 0.55]
"#;

#[test]
fn khepera_models_a_block_from_outside() {
    let outcome = model_episode("khepera", BLOCK_WORLD, 7, Duration::from_secs(120));
    let ModellingOutcome::Modelled(modelled) = outcome else {
        panic!("not modelled: {outcome:?}");
    };
    eprintln!("{:?}", modelled.polygon.vertices());
    assert_eq!(modelled.polygon.vertices().len(), 4);
    let err = corner_error(
        &modelled,
        &[(0.40, 0.40), (0.60, 0.40), (0.60, 0.55), (0.40, 0.55)],
    );
    eprintln!("block corner error {err:.4}");
    assert!(err <= 0.03, "corner error {err:.4} m");
}

const ROOM_WORLD: &str = r#"
name = "room"
bounds = [0.0, 0.0, 0.5, 0.3]
start = [0.25, 0.06, 0.0]
"#;

#[test]
fn khepera_models_the_room_it_is_in() {
    let outcome = model_episode("khepera", ROOM_WORLD, 11, Duration::from_secs(200));
    let ModellingOutcome::Modelled(modelled) = outcome else {
        panic!("not modelled: {outcome:?}");
    };
    eprintln!("{:?}", modelled.polygon.vertices());
    assert_eq!(modelled.polygon.vertices().len(), 4);
    let err = corner_error(&modelled, &[(0.0, 0.0), (0.5, 0.0), (0.5, 0.3), (0.0, 0.3)]);
    eprintln!("room corner error {err:.4}");
    assert!(err <= 0.03, "corner error {err:.4} m");
}
