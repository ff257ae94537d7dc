//! Sensor-frame cost of the simulator: one full Nomad 200 frame (16 sonars ×
//! rays with corners, 16 IR × rays, 20 bumps) in a generated 1,000-obstacle
//! world and in the built-in `office`, one Khepera
//! frame (8 IR × rays) in `lab`, a single indexed ray cast against brute
//! force in the 1,000-obstacle world, and one simulated second of Khepera
//! physics. Run: `cargo bench -p cogmap-sim --bench sensors`.

use std::hint::black_box;
use std::time::Duration;

use cogmap_config::schema::SimSection;
use cogmap_config::{Pose, Rect, RobotFile};
use cogmap_robot::VelocityCmd;
use cogmap_sim::Obstacle;
use cogmap_sim::World;
use cogmap_sim::{Scene, SensorSuite, Simulator};
use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// 1,000 random boxes (5–50 cm a side) in the 14.5 × 10.5 m office bounds.
fn thousand_obstacle_world() -> World {
    let mut rng = Pcg64::seed_from_u64(7);
    let obstacles = (0..1000)
        .map(|_| {
            let x = rng.random_range(0.0..14.0);
            let y = rng.random_range(0.0..10.0);
            let w = rng.random_range(0.05..0.5);
            let h = rng.random_range(0.05..0.5);
            Obstacle {
                rect: Rect::from([x, y, x + w, y + h]),
            }
        })
        .collect();
    World {
        name: "bench-1000".into(),
        bounds: Rect::from([0.0, 0.0, 14.5, 10.5]),
        start: Pose::new(7.0, 5.0, 0.0),
        obstacles,
    }
}

/// The free pose nearest the middle of the world where the body fits.
fn free_pose(scene: &Scene, radius: f64) -> Pose {
    let b = scene.bounds();
    let (cx, cy) = b.center();
    (0..200)
        .flat_map(|i| (0..200).map(move |j| (i, j)))
        .map(|(i, j)| (cx + (i - 100) as f64 * 0.05, cy + (j - 100) as f64 * 0.05))
        .filter(|&(x, y)| b.contains(x, y) && !scene.circle_collides(x, y, radius))
        .min_by(|a, c| {
            let da = (a.0 - cx).hypot(a.1 - cy);
            let dc = (c.0 - cx).hypot(c.1 - cy);
            da.total_cmp(&dc)
        })
        .map(|(x, y)| Pose::new(x, y, 0.3))
        .unwrap_or(Pose::new(cx, cy, 0.3))
}

fn bench(c: &mut Criterion) {
    let nomad = RobotFile::resolve("nomad200").expect("nomad200 preset");
    let khepera = RobotFile::resolve("khepera").expect("khepera preset");
    let big = Scene::new(&thousand_obstacle_world());
    let lab_world = World::resolve("lab").expect("lab world");
    let lab = Scene::new(&lab_world);

    let suite = SensorSuite::new(&nomad.model, &nomad.physics);
    let pose = free_pose(&big, nomad.model.body_radius);
    let mut rng = Pcg64::seed_from_u64(1);
    c.bench_function("nomad200 frame, 1000-obstacle world", |b| {
        b.iter(|| black_box(suite.read(&big, black_box(pose), &mut rng)))
    });

    let office_world = World::resolve("office").expect("office world");
    let office = Scene::new(&office_world);
    let pose = office_world.start;
    c.bench_function("nomad200 frame, office", |b| {
        b.iter(|| black_box(suite.read(&office, black_box(pose), &mut rng)))
    });

    let suite = SensorSuite::new(&khepera.model, &khepera.physics);
    let pose = Pose::new(0.2, 0.27, 0.4);
    c.bench_function("khepera frame, lab", |b| {
        b.iter(|| black_box(suite.read(&lab, black_box(pose), &mut rng)))
    });

    let origin = {
        let p = free_pose(&big, nomad.model.body_radius);
        (p.x, p.y)
    };
    let mut angle = 0.0f64;
    c.bench_function("ray cast 6.5 m, 1000-obstacle world, grid index", |b| {
        b.iter(|| {
            angle += 0.37;
            black_box(big.cast(origin, angle, 6.5))
        })
    });
    c.bench_function("ray cast 6.5 m, 1000-obstacle world, brute force", |b| {
        b.iter(|| {
            angle += 0.37;
            black_box(big.cast_brute_force(origin, angle, 6.5))
        })
    });

    let mut sim = Simulator::new(khepera, lab_world, &SimSection::default()).expect("simulator");
    // A 5 cm-radius circle near the start: moving, turning, never blocked.
    sim.set_command(VelocityCmd {
        v: 0.05,
        omega: 1.0,
    });
    c.bench_function(
        "khepera physics, 1 simulated second (100 steps), lab",
        |b| b.iter(|| sim.advance(Duration::from_secs(1))),
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
