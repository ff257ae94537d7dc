//! The learner's pure cores against the simulator: tests that used to sit
//! inside `cogmap-actors` and need a simulated robot in a world, which the
//! actors crate cannot name (it never depends on the simulator).

use std::time::Duration;

use cogmap_actors::motion::ReactiveController;
use cogmap_actors::neural::encoding::GridLayout;
use cogmap_actors::neural::file::TrainedNetwork;
use cogmap_actors::neural::grid::LocalGridBuilder;
use cogmap_config::{Pose, Rect, RobotFile};
use cogmap_sim::{Scene, SensorSuite, World};
use rand::SeedableRng;
use rand_pcg::Pcg64;

/// The motion actor's control period in these tests.
const PERIOD: Duration = Duration::from_millis(100);

fn wander_with_one_period_latency(world: &str, seed: u64, seconds: u32) -> (f64, u64) {
    let mut config = cogmap_config::Config::default();
    config.sim.world = world.into();
    config.sim.seed = seed;
    let robot = config.robot_file().expect("robot file");
    let model = robot.model.clone();
    let mut sim = cogmap_sim::Simulator::new(
        robot,
        World::of_config(&config).expect("world"),
        &config.sim,
    )
    .expect("simulator");
    let mut c = ReactiveController::new(&model, &config.motion, PERIOD);
    for k in 0..seconds * 10 {
        let t = PERIOD * k;
        sim.advance_to(t);
        let frame = sim.sense(t);
        let decision = c.decide(t);
        c.on_frame(t, frame);
        sim.set_command(decision.cmd);
    }
    (sim.distance_travelled(), sim.collisions())
}

#[test]
fn wanders_lab_and_office_without_contact_despite_a_period_of_latency() {
    for (world, seed) in [("lab", 1), ("lab", 2), ("office", 1)] {
        let (distance, collisions) = wander_with_one_period_latency(world, seed, 600);
        assert_eq!(collisions, 0, "{world} seed {seed}");
        assert!(distance > 15.0, "{world} seed {seed}: only {distance} m");
    }
}

#[test]
fn the_shipped_khepera_network_sees_a_wall_ahead() {
    let robot = RobotFile::resolve("khepera").expect("preset");
    let model = &robot.model;
    let layout = GridLayout::new(model).expect("layout");
    let text = cogmap_config::networks::shipped("khepera").expect("shipped");
    let trained = TrainedNetwork::from_json(text, "khepera").expect("loads");
    let mut builder = LocalGridBuilder::new(&trained, &layout, 4.6);
    let world = World {
        name: "wall".into(),
        bounds: Rect::from([0.0, 0.0, 1.0, 0.6]),
        start: Pose::new(0.5, 0.3, 0.0),
        obstacles: vec![],
    };
    let scene = Scene::new(&world);
    let suite = SensorSuite::new(&robot.model, &robot.physics);
    let mut rng = Pcg64::seed_from_u64(3);
    // Facing the wall x = 1.0 from 4.75 cm (centre), sliding along it: the
    // wall face runs through column i = 11, 2.5 mm from its far edge
    // (the world-fixed patch quantizes by up to half a cell; this pose
    // keeps local and patch cells a quarter cell apart).
    for step in 0..10 {
        let pose = Pose::new(0.9525, 0.25 + 0.002 * step as f64, 0.0);
        let (readings, _) = suite.read(&scene, pose, &mut rng);
        builder.observe(pose, &readings).expect("8 readings");
    }
    let view = builder.robot_frame();
    let at = |i: usize, j: usize| view[layout.index(i, j)];

    // Columns 12 and 13 lie beyond the wall face: occupied.
    for j in 3..11 {
        assert!(at(12, j) > 0.7, "cell (12, {j}): {}", at(12, j));
        assert!(at(13, j) > 0.7, "cell (13, {j}): {}", at(13, j));
    }
    // Column 9 (2 to 3 cm ahead), between the front sensors and the wall:
    // free. (Column 10, within a centimetre of the face, is where a
    // single frame hesitates.)
    for j in 4..10 {
        assert!(at(9, j) < 0.3, "cell (9, {j}): {}", at(9, j));
    }
    // Behind the robot nothing is there: free.
    assert!(at(0, 7) < 0.3);
    builder.clear();
    assert!(builder.robot_frame().iter().all(|&p| p == 0.5));
}
