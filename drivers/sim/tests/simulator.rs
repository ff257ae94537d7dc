//! The simulator core: odometry against the true pose, drift, collisions,
//! Khepera speed quantization, determinism; and the async driver on a
//! paused tokio clock.

use std::time::Duration;

use cogmap_config::schema::{OdometryErrors, SimSection};
use cogmap_config::{Pose, Rect, RobotFile, RobotModel};
use cogmap_robot::{RobotDriver, VelocityCmd};
use cogmap_sim::kinematics::{quantize_speed, Drive};
use cogmap_sim::World;
use cogmap_sim::{SimDriver, Simulator};

fn world(bounds: [f64; 4], start: [f64; 3], obstacles: &[[f64; 4]]) -> World {
    let rects = obstacles.iter().map(|&r| Rect::from(r));
    World::from_rects("test", Rect::from(bounds), Pose::from(start), rects)
}

fn khepera() -> RobotFile {
    RobotFile::resolve("khepera").expect("khepera preset")
}

fn nomad() -> RobotFile {
    RobotFile::resolve("nomad200").expect("nomad200 preset")
}

fn sim_section(seed: u64, errors: OdometryErrors) -> SimSection {
    SimSection {
        seed,
        real_time: false,
        step_ms: 10,
        odometry: errors,
        ..SimSection::default()
    }
}

fn no_errors() -> OdometryErrors {
    OdometryErrors {
        wheel_diameter_ratio: 1.0,
        wheel_base_ratio: 1.0,
        slip: 0.0,
    }
}

fn cmd(v: f64, omega: f64) -> VelocityCmd {
    VelocityCmd { v, omega }
}

fn secs(s: f64) -> Duration {
    Duration::from_secs_f64(s)
}

/// Drives a path with turns: `(v, ω, seconds)` legs.
fn drive(sim: &mut Simulator, legs: &[(f64, f64, f64)]) {
    for &(v, omega, t) in legs {
        sim.set_command(cmd(v, omega));
        sim.advance(secs(t));
    }
}

fn pose_error(a: Pose, b: Pose) -> (f64, f64) {
    (
        a.distance_to(&b),
        cogmap_config::geom::normalize_angle(a.theta - b.theta).abs(),
    )
}

#[test]
fn zero_noise_odometry_equals_the_true_pose_after_turns() {
    let legs = [
        (0.05, 0.0, 2.0),
        (0.03, 0.8, 3.0),
        (0.0, -1.5, 1.0),
        (0.06, 0.3, 4.0),
        (-0.02, -0.5, 2.0),
    ];
    let mut k = Simulator::new(
        khepera(),
        world([0.0, 0.0, 2.0, 2.0], [1.0, 1.0, 0.0], &[]),
        &sim_section(1, no_errors()),
    )
    .expect("simulator");
    drive(&mut k, &legs);
    let (d, a) = pose_error(k.odometry(), k.true_pose());
    assert!(d < 1e-9 && a < 1e-9, "khepera: {d} m, {a} rad");
    assert!(k.distance_travelled() > 0.3, "{}", k.distance_travelled());
    assert!(k.true_pose().distance_to(&Pose::new(1.0, 1.0, 0.0)) > 0.1);

    let legs: Vec<_> = legs
        .iter()
        .map(|&(v, w, t)| (v * 8.0, w * 0.5, t))
        .collect();
    let mut n = Simulator::new(
        nomad(),
        world([0.0, 0.0, 20.0, 20.0], [10.0, 10.0, 0.0], &[]),
        &sim_section(1, no_errors()),
    )
    .expect("simulator");
    drive(&mut n, &legs);
    let (d, a) = pose_error(n.odometry(), n.true_pose());
    assert!(d < 1e-9 && a < 1e-9, "nomad: {d} m, {a} rad");
    assert!(n.distance_travelled() > 3.0, "{}", n.distance_travelled());
}

/// Mean odometry position error after driving straight `metres`, over seeds.
fn mean_drift(model: &RobotFile, speed: f64, metres: f64, seeds: u64) -> f64 {
    let total: f64 = (1..=seeds)
        .map(|seed| {
            let mut sim = Simulator::new(
                model.clone(),
                world([0.0, 0.0, 20.0, 20.0], [10.0, 10.0, 0.0], &[]),
                &sim_section(seed, OdometryErrors::default()),
            )
            .expect("simulator");
            drive(&mut sim, &[(speed, 0.0, metres / speed)]);
            sim.odometry().distance_to(&sim.true_pose())
        })
        .sum();
    total / seeds as f64
}

#[test]
fn with_noise_odometry_drift_grows_with_distance() {
    let k1 = mean_drift(&khepera(), 0.08, 1.0, 6);
    let k5 = mean_drift(&khepera(), 0.08, 5.0, 6);
    assert!(k1 > 1e-3, "khepera drift after 1 m: {k1}");
    assert!(k5 > 3.0 * k1, "khepera drift 1 m {k1} vs 5 m {k5}");
    let n1 = mean_drift(&nomad(), 0.4, 1.0, 6);
    let n5 = mean_drift(&nomad(), 0.4, 5.0, 6);
    assert!(n1 > 1e-4, "nomad drift after 1 m: {n1}");
    assert!(n5 > 3.0 * n1, "nomad drift 1 m {n1} vs 5 m {n5}");
}

#[test]
fn driving_into_an_obstacle_stops_at_contact_never_through() {
    let obstacle = Rect::from([0.30, 0.20, 0.45, 0.35]);
    let mut sim = Simulator::new(
        khepera(),
        world(
            [0.0, 0.0, 1.0, 0.6],
            [0.2, 0.3, 0.0],
            &[[0.30, 0.20, 0.45, 0.35]],
        ),
        &sim_section(5, OdometryErrors::default()),
    )
    .expect("simulator");
    let r = sim.model().body_radius;
    sim.set_command(cmd(0.1, 0.0));
    for _ in 0..300 {
        sim.advance(Duration::from_millis(10));
        let p = sim.true_pose();
        assert_eq!(sim.scene().circle_penetration(p.x, p.y, r), 0.0, "{p:?}");
        assert!(obstacle.distance_to(p.x, p.y) >= r, "{p:?}");
    }
    let p = sim.true_pose();
    assert!(
        obstacle.distance_to(p.x, p.y) - r < 1e-6,
        "not at contact: {p:?}"
    );
    assert!(sim.in_contact());
    assert_eq!(sim.collisions(), 1);
    // The front IR sensors see the obstacle at point-blank range.
    let frame = sim.sense(sim.time());
    assert!(
        frame.readings[2] > 800.0 && frame.readings[3] > 800.0,
        "{:?}",
        frame.readings
    );
    // Backing off frees it.
    sim.set_command(cmd(-0.05, 0.0));
    sim.advance(secs(1.0));
    assert!(!sim.in_contact());
    assert!(obstacle.distance_to(sim.true_pose().x, sim.true_pose().y) > r + 0.03);
}

#[test]
fn nomad_bumps_are_pressed_after_running_into_a_wall() {
    let mut sim = Simulator::new(
        nomad(),
        world([0.0, 0.0, 5.0, 5.0], [4.0, 2.5, 0.0], &[]),
        &sim_section(2, OdometryErrors::default()),
    )
    .expect("simulator");
    let before = sim.sense(Duration::ZERO);
    assert!(before.bumps.iter().all(|b| !b));
    sim.set_command(cmd(0.5, 0.0));
    sim.advance(secs(4.0));
    let p = sim.true_pose();
    assert!(p.x <= 5.0 - 0.265 && p.x > 5.0 - 0.265 - 1e-6, "{p:?}");
    let frame = sim.sense(sim.time());
    assert!(frame.bumps[0], "front bump not pressed: {:?}", frame.bumps);
    assert!(!frame.bumps[10], "rear bump pressed: {:?}", frame.bumps);
    assert_eq!(sim.collisions(), 1);
}

#[test]
fn khepera_speed_commands_are_quantized_to_whole_units() {
    // 0.013 m/s = 1.625 units of 8 mm/s: rounded to nearest, 2 units (16 mm/s).
    assert_eq!(quantize_speed(0.013, 0.008), 2);
    assert_eq!(quantize_speed(0.011, 0.008), 1);
    assert_eq!(quantize_speed(-0.013, 0.008), -2);
    assert_eq!(
        quantize_speed(0.004, 0.008),
        1,
        "half a unit rounds away from zero"
    );
    assert_eq!(quantize_speed(5.0, 0.008), 127);

    let mut sim = Simulator::new(
        khepera(),
        world([0.0, 0.0, 2.0, 2.0], [1.0, 1.0, 0.0], &[]),
        &sim_section(1, no_errors()),
    )
    .expect("simulator");
    sim.set_command(cmd(0.013, 0.0));
    let Drive::Differential(d) = sim.drive() else {
        panic!("the Khepera has a differential drive");
    };
    assert_eq!(d.wheel_units(), (2, 2));
    sim.advance(secs(1.0));
    assert!(
        (sim.true_pose().x - 1.016).abs() < 1e-12,
        "{:?}",
        sim.true_pose()
    );
    let Drive::Differential(d) = sim.drive() else {
        panic!("the Khepera has a differential drive");
    };
    // 2 pulses per 10 ms for 1 s.
    assert_eq!(d.encoder_counts(), (200, 200));
}

fn frames(seed: u64) -> Vec<cogmap_robot::SensorFrame> {
    let mut sim = Simulator::new(
        khepera(),
        World::resolve("lab").expect("lab"),
        &sim_section(seed, OdometryErrors::default()),
    )
    .expect("simulator");
    let mut out = Vec::new();
    for (i, &(v, w)) in [(0.05, 0.0), (0.03, 1.0), (0.06, -0.4), (0.0, 2.0)]
        .iter()
        .enumerate()
    {
        sim.set_command(cmd(v, w));
        for j in 0..10 {
            sim.advance(Duration::from_millis(100));
            out.push(sim.sense(Duration::from_millis(100 * (10 * i + j + 1) as u64)));
        }
    }
    out
}

#[test]
fn the_same_seed_gives_the_same_frames_and_another_seed_others() {
    let a = frames(42);
    let b = frames(42);
    assert_eq!(a, b);
    let c = frames(43);
    assert_ne!(a, c);
    // Bit for bit, not just approximately.
    assert_eq!(a[39].odometry.x.to_bits(), b[39].odometry.x.to_bits());
}

#[test]
fn a_start_pose_inside_a_wall_is_refused() {
    let err = Simulator::new(
        khepera(),
        world([0.0, 0.0, 1.0, 0.6], [0.01, 0.3, 0.0], &[]),
        &sim_section(1, no_errors()),
    )
    .expect_err("start too close to the wall");
    assert!(err.to_string().contains("start pose"), "{err}");
    let err = Simulator::new(
        khepera(),
        world([0.0, 0.0, 1.0, 0.6], [0.3, 0.3, 0.0], &[]),
        &SimSection {
            step_ms: 0,
            ..sim_section(1, no_errors())
        },
    )
    .expect_err("zero step");
    assert!(err.to_string().contains("step_ms"), "{err}");
}

#[tokio::test(start_paused = true)]
async fn sim_driver_follows_the_paused_tokio_clock() {
    let (mut driver, probe) = SimDriver::new(
        khepera(),
        world([0.0, 0.0, 2.0, 2.0], [0.5, 1.0, 0.0], &[]),
        &sim_section(9, no_errors()),
    )
    .expect("driver");
    assert_eq!(driver.model().name, "khepera");
    driver.command(cmd(0.04, 0.0)).await.expect("command");
    tokio::time::sleep(Duration::from_secs(10)).await;
    let frame = driver.read_frame().await.expect("frame");
    assert_eq!(frame.t, Duration::from_secs(10));
    // 0.04 m/s is exactly 5 units: 0.4 m in 10 s.
    assert!(
        (frame.odometry.x - 0.9).abs() < 1e-9,
        "{:?}",
        frame.odometry
    );
    assert!((probe.pose().x - 0.9).abs() < 1e-9, "{:?}", probe.pose());
    assert!((probe.distance() - 0.4).abs() < 1e-9);
    assert_eq!(frame.readings.len(), 8);
    driver.stop().await.expect("stop");
    tokio::time::sleep(Duration::from_secs(5)).await;
    let frame = driver.read_frame().await.expect("frame");
    assert!(
        (frame.odometry.x - 0.9).abs() < 1e-9,
        "moved after stop: {:?}",
        frame.odometry
    );
    assert!(!probe.trajectory().is_empty());
}

/// A crude wander from raw readings only: back off while a front bump is
/// pressed, turn on the spot while anything ahead is close (IR high, sonar
/// short), else forward.
fn wander_command(model: &RobotModel, frame: &cogmap_robot::SensorFrame) -> VelocityCmd {
    use cogmap_config::SensorKind;
    let bump_ahead = model
        .sensors
        .iter()
        .filter(|s| s.kind == SensorKind::Bump)
        .zip(&frame.bumps)
        .any(|(s, &b)| b && s.heading_deg.abs() < 90.0);
    let close_ahead = model
        .sensors
        .iter()
        .filter(|s| s.kind != SensorKind::Bump)
        .zip(&frame.readings)
        .any(|(s, &r)| {
            s.heading_deg.abs() <= 50.0
                && match s.kind {
                    SensorKind::Ir => r > 0.5 * model.ir.max_value,
                    _ => r < 2.0 * model.body_radius,
                }
        });
    let turn = model.drive.max_turn_rate * 0.5;
    if bump_ahead {
        cmd(-0.3 * model.drive.max_speed, turn)
    } else if close_ahead {
        cmd(0.0, turn)
    } else {
        cmd(model.drive.max_speed * 0.5, 0.0)
    }
}

#[test]
fn every_built_in_world_takes_its_robot_and_is_never_penetrated() {
    use cogmap_sim::builtin;
    let sets = [
        (
            "khepera",
            builtin::load_set(builtin::TRAINING_WORLDS_KHEPERA),
        ),
        ("khepera", builtin::load_set(builtin::TEST_WORLDS_KHEPERA)),
        (
            "nomad200",
            builtin::load_set(builtin::TRAINING_WORLDS_NOMAD),
        ),
        ("nomad200", builtin::load_set(builtin::TEST_WORLDS_NOMAD)),
    ];
    let mut worlds: Vec<(&str, World)> = vec![
        ("khepera", World::resolve("lab").expect("lab")),
        ("nomad200", World::resolve("office").expect("office")),
        ("nomad200", World::resolve("corridor").expect("corridor")),
    ];
    for (robot, set) in sets {
        worlds.extend(set.expect("world set").into_iter().map(|w| (robot, w)));
    }
    for (robot, w) in worlds {
        let file = RobotFile::resolve(robot).expect("preset");
        let model = file.model.clone();
        let name = w.name.clone();
        // Fixed errors (not the defaults), so the test's path does not move with them.
        let errors = OdometryErrors {
            wheel_diameter_ratio: 1.002,
            wheel_base_ratio: 1.01,
            slip: 0.01,
        };
        let mut sim = Simulator::new(file, w, &sim_section(3, errors))
            .unwrap_or_else(|e| panic!("{robot} in {name}: {e}"));
        let r = model.body_radius;
        for i in 0..600 {
            let frame = sim.sense(Duration::from_millis(100 * i));
            sim.set_command(wander_command(&model, &frame));
            sim.advance(Duration::from_millis(100));
            let p = sim.true_pose();
            assert_eq!(
                sim.scene().circle_penetration(p.x, p.y, r),
                0.0,
                "{robot} in {name} penetrates at {p:?}"
            );
            assert!(frame.readings.iter().all(|v| v.is_finite()));
        }
        assert!(
            sim.distance_travelled() > 10.0 * r,
            "{robot} in {name} stuck"
        );
    }
}

#[test]
fn a_long_physics_step_does_not_tunnel_through_a_thin_wall() {
    // One-second steps at 0.1 m/s move 10 cm, more than the 5.5 cm body plus
    // the 1 cm wall 2 cm ahead of it: only probing along the arc stops it.
    let mut sim = Simulator::new(
        khepera(),
        world(
            [0.0, 0.0, 1.0, 0.6],
            [0.2, 0.3, 0.0],
            &[[0.2475, 0.1, 0.2575, 0.5]],
        ),
        &SimSection {
            step_ms: 1000,
            ..sim_section(1, no_errors())
        },
    )
    .expect("simulator");
    sim.set_command(cmd(0.1, 0.0));
    sim.advance(secs(3.0));
    let x = sim.true_pose().x;
    assert!(
        x <= 0.2475 - 0.0275 && x > 0.2475 - 0.0275 - 1e-6,
        "x = {x}"
    );
    assert_eq!(sim.collisions(), 1);
}
