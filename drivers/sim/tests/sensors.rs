//! The IR, sonar and bump models at hand-computed poses.

use cogmap_config::{Pose, Rect, RobotFile};
use cogmap_sim::World;
use cogmap_sim::{Scene, SensorSuite};
use rand::SeedableRng;
use rand_pcg::Pcg64;

fn world(bounds: [f64; 4], obstacles: &[[f64; 4]]) -> World {
    let rects = obstacles.iter().map(|&r| Rect::from(r));
    World::from_rects("test", Rect::from(bounds), Pose::new(0.5, 0.5, 0.0), rects)
}

fn khepera() -> RobotFile {
    RobotFile::resolve("khepera").expect("khepera preset")
}

fn nomad() -> RobotFile {
    RobotFile::resolve("nomad200").expect("nomad200 preset")
}

/// The sensors of a robot file, with its noise.
fn suite_of(robot: &RobotFile) -> SensorSuite {
    SensorSuite::new(&robot.model, &robot.physics)
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

/// Reads sensor `index` `n` times.
fn sample(suite: &SensorSuite, scene: &Scene, pose: Pose, index: usize, n: usize) -> Vec<f64> {
    let mut rng = Pcg64::seed_from_u64(3);
    (0..n)
        .map(|_| suite.read(scene, pose, &mut rng).0[index])
        .collect()
}

#[test]
fn ir_at_one_centimetre_reads_the_table_value_with_gain_and_offset() {
    let mut model = khepera();
    model.model.sensors[2].gain = 0.9;
    model.model.sensors[2].offset = -30.0;
    // Sensor 2 sits 24.5 mm ahead of the centre, facing forward: 10 mm from
    // the right wall at x = 1.0 (the body itself stays 7 mm clear).
    let scene = Scene::new(&world([0.0, 0.0, 1.0, 0.6], &[]));
    let pose = Pose::new(1.0 - 0.0245 - 0.010, 0.3, 0.0);
    let expected = 0.9 * 1000.0 - 30.0;

    let readings = sample(&suite_of(&model), &scene, pose, 2, 400);
    let m = mean(&readings);
    assert!((m - expected).abs() < 15.0, "mean {m}, expected {expected}");

    let mut quiet = model.clone();
    quiet.physics.ir.noise_rel = 0.0;
    quiet.physics.ir.noise_abs = 0.0;
    let exact = sample(&suite_of(&quiet), &scene, pose, 2, 1)[0];
    assert!((exact - expected).abs() < 0.1, "noise-free {exact}");
    // Sensor 3 (gain 1, offset 0) sees the same wall at the same distance.
    let other = sample(&suite_of(&quiet), &scene, pose, 3, 1)[0];
    assert!((other - 1000.0).abs() < 0.1, "sensor 3 {other}");
}

#[test]
fn ir_beyond_its_range_reads_the_noise_floor() {
    let model = khepera();
    let scene = Scene::new(&world([0.0, 0.0, 1.0, 0.6], &[]));
    // The middle of an empty 1 × 0.6 m box: every wall 30 cm away or more.
    let pose = Pose::new(0.5, 0.3, 0.3);
    let suite = suite_of(&model);
    for (i, spec) in model.model.sensors.iter().enumerate() {
        // The floor through each sensor's own gain and offset.
        let floor = spec.gain * model.model.ir.noise_floor + spec.offset;
        let readings = sample(&suite, &scene, pose, i, 300);
        let m = mean(&readings);
        assert!(
            (m - floor).abs() < 3.0,
            "sensor {i}: mean {m}, floor {floor}"
        );
        assert!(readings.iter().all(|&r| (0.0..=1023.0).contains(&r)));
    }
}

#[test]
fn ir_response_interpolates_the_table() {
    let suite = suite_of(&khepera());
    assert_eq!(suite.ir_response(0.002), 1023.0);
    assert!((suite.ir_response(0.015) - 725.0).abs() < 1e-9);
    assert!((suite.ir_response(0.035) - 232.5).abs() < 1e-9);
    assert_eq!(suite.ir_response(0.5), 80.0);
}

#[test]
fn ir_reading_is_clamped_to_the_maximum() {
    let mut model = khepera();
    model.model.sensors[2].gain = 3.0;
    let scene = Scene::new(&world([0.0, 0.0, 1.0, 0.6], &[]));
    let pose = Pose::new(1.0 - 0.0245 - 0.010, 0.3, 0.0);
    let readings = sample(&suite_of(&model), &scene, pose, 2, 50);
    assert!(readings.iter().all(|&r| r == 1023.0), "{readings:?}");
}

#[test]
fn sonar_at_normal_incidence_reads_the_distance() {
    let mut model = nomad();
    model.physics.sonar.phantom_probability = 0.0;
    let scene = Scene::new(&world([0.0, 0.0, 10.0, 10.0], &[]));
    // Sonar 0 is 0.25 m ahead of the centre: 4.75 m from the wall at x = 10.
    let pose = Pose::new(5.0, 5.0, 0.0);
    let readings = sample(&suite_of(&model), &scene, pose, 0, 300);
    let m = mean(&readings);
    assert!((m - 4.75).abs() <= 0.01 * 4.75 * 0.2 + 0.0125, "mean {m}");
    for r in &readings {
        // Within 4σ of the ±1 % noise plus the 2.5 cm quantization.
        assert!((r - 4.75).abs() <= 4.0 * 0.01 * 4.75 + 0.0125, "{r}");
        let steps = r / 0.025;
        assert!((steps - steps.round()).abs() < 1e-9, "{r} is not quantized");
    }
}

#[test]
fn sonar_loses_the_echo_at_grazing_incidence_and_gets_it_from_a_corner() {
    let model = nomad();
    let suite = suite_of(&model);
    // The robot faces 35° down towards the bottom wall: its rays (±12.5°)
    // meet the wall 42.5–67.5° off normal, beyond the 17.5° critical angle,
    // and no room corner lies inside the cone.
    let pose = Pose::new(5.0, 1.5, (-35.0f64).to_radians());
    let empty = Scene::new(&world([0.0, 0.0, 10.0, 10.0], &[]));
    let lost = sample(&suite, &empty, pose, 0, 100);
    assert!(lost.iter().all(|&r| r == 6.5), "{lost:?}");

    // A box whose top-left (convex) corner lies on the sonar's axis 1 m away:
    // its faces are seen 22.5–67.5° off normal, so only the corner echoes.
    let (sx, sy) = pose.transform_point(0.25, 0.0);
    let (cx, cy) = (sx + pose.theta.cos(), sy + pose.theta.sin());
    let with_box = Scene::new(&world(
        [0.0, 0.0, 10.0, 10.0],
        &[[cx, cy - 0.3, cx + 0.3, cy]],
    ));
    let mut quiet = model.clone();
    quiet.physics.sonar.phantom_probability = 0.0;
    let echoes = sample(&suite_of(&quiet), &with_box, pose, 0, 100);
    let m = mean(&echoes);
    assert!((m - 1.0).abs() < 0.015, "mean {m}");
    assert!(
        echoes.iter().all(|&r| (r - 1.0).abs() <= 0.05),
        "{echoes:?}"
    );
}

#[test]
fn sonar_reads_occasional_phantoms_and_respects_its_limits() {
    let mut model = nomad();
    model.physics.sonar.phantom_probability = 0.5;
    let scene = Scene::new(&world([0.0, 0.0, 10.0, 10.0], &[]));
    let pose = Pose::new(5.0, 5.0, 0.0);
    let readings = sample(&suite_of(&model), &scene, pose, 0, 400);
    let long = readings.iter().filter(|&&r| r > 4.75 + 0.1).count();
    assert!((140..=260).contains(&long), "{long} phantoms of 400");
    assert!(readings.iter().all(|&r| (0.15..=6.5).contains(&r)));

    // Closer than the minimum range reads the minimum.
    let mut quiet = nomad();
    quiet.physics.sonar.phantom_probability = 0.0;
    let near = Pose::new(10.0 - 0.25 - 0.05, 5.0, 0.0);
    let r = sample(&suite_of(&quiet), &scene, near, 0, 10);
    assert!(r.iter().all(|&r| r == 0.15), "{r:?}");
}

#[test]
fn bumps_press_at_contact_in_their_arc_only() {
    let model = nomad();
    let suite = suite_of(&model);
    assert_eq!(suite.bump_count(), 20);
    let ranging = model
        .model
        .sensors
        .iter()
        .filter(|s| s.kind != cogmap_config::SensorKind::Bump)
        .count();
    assert_eq!(suite.reading_count(), ranging);
    let scene = Scene::new(&world([0.0, 0.0, 10.0, 10.0], &[]));
    let mut rng = Pcg64::seed_from_u64(1);

    // 1 mm from the right wall, facing it: the front switch (0°) only.
    let touching = Pose::new(10.0 - 0.265 - 0.001, 5.0, 0.0);
    let (_, bumps) = suite.read(&scene, touching, &mut rng);
    let pressed: Vec<usize> = (0..20).filter(|&i| bumps[i]).collect();
    assert_eq!(pressed, vec![0]);

    // Turned by 90°: the wall is on the right (−90°), switch 15.
    let turned = Pose::new(10.0 - 0.265 - 0.001, 5.0, std::f64::consts::FRAC_PI_2);
    let (_, bumps) = suite.read(&scene, turned, &mut rng);
    let pressed: Vec<usize> = (0..20).filter(|&i| bumps[i]).collect();
    assert_eq!(pressed, vec![15]);

    // 1 cm away: nothing pressed.
    let clear = Pose::new(10.0 - 0.265 - 0.01, 5.0, 0.0);
    let (_, bumps) = suite.read(&scene, clear, &mut rng);
    assert!(bumps.iter().all(|b| !b));

    // In a room corner: front and left switches both pressed (the walls at 0° and 90°).
    let corner = Pose::new(10.0 - 0.266, 10.0 - 0.266, 0.0);
    let (_, bumps) = suite.read(&scene, corner, &mut rng);
    assert!(bumps[0] && bumps[5], "{bumps:?}");
    assert_eq!(bumps.iter().filter(|b| **b).count(), 2);
}
