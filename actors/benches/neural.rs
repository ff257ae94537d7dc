//! Criterion benchmark of the neural interpretation: one whole local grid
//! (every cell through the network) for the Nomad 200's 28×28 grid (goal:
//! ≤ 50 µs) and the Khepera's 14×14 grid.
//!
//! `cargo bench -p cogmap-actors --bench neural`

use cogmap_actors::neural::encoding::GridLayout;
use cogmap_actors::neural::grid::{GridInterpreter, OccupancyGrid};
use cogmap_actors::neural::network::Network;
use cogmap_config::{Pose, RobotModel};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use rand::SeedableRng;
use rand_pcg::Pcg64;

/// A network of the size training ends with (a few hidden units in two layers).
fn network() -> Network {
    Network::random(&[6, 2], 1.0, &mut Pcg64::seed_from_u64(1))
}

fn whole_grid(c: &mut Criterion) {
    for (robot, readings) in [
        (
            "nomad200",
            (0..16).map(|k| 0.3 + 0.4 * k as f64).collect::<Vec<_>>(),
        ),
        ("khepera", (0..8).map(|k| 80.0 + 110.0 * k as f64).collect()),
    ] {
        let model = RobotModel::resolve(robot).expect("shipped preset");
        let layout = GridLayout::new(&model).expect("layout");
        let n = layout.n;
        let interpreter = GridInterpreter::from_network(&network(), layout);
        let mut out = vec![0.0; n * n];
        c.bench_function(&format!("grid_{robot}_{n}x{n}"), |b| {
            b.iter(|| {
                interpreter
                    .interpret_into(black_box(&readings), &mut out)
                    .expect("readings match the model");
                black_box(&out);
            })
        });
        let mut grid = OccupancyGrid::new(n, model.local_grid.cell_size, 4.6);
        let mut step = 0.0;
        c.bench_function(&format!("integrate_{robot}_{n}x{n}"), |b| {
            b.iter(|| {
                step += 1.0;
                let pose = Pose::new(step * 0.001, 0.0, 0.01 * step);
                grid.update(pose, black_box(&out)).expect("n² cells");
            })
        });
    }
}

criterion_group!(benches, whole_grid);
criterion_main!(benches);
