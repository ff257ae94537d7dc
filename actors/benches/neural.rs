//! Criterion benchmark of the neural interpretation with the shipped
//! networks: one whole local grid (every cell through the network) for the
//! Nomad 200's 28×28 grid (goal: ≤ 50 µs) and the Khepera's 14×14 grid, and
//! one Bayes integration + registration step of each.
//!
//! `cargo bench -p cogmap-actors --bench neural`

use cogmap_actors::neural::encoding::GridLayout;
use cogmap_actors::neural::file::TrainedNetwork;
use cogmap_actors::neural::grid::{GridInterpreter, OccupancyGrid};
use cogmap_config::{Pose, RobotModel};
use criterion::{black_box, criterion_group, criterion_main, Criterion};

fn whole_grid(c: &mut Criterion) {
    for (robot, readings) in [
        (
            "nomad200",
            (0..32)
                .map(|k| 0.3 + 0.4 * (k % 16) as f64)
                .collect::<Vec<_>>(),
        ),
        ("khepera", (0..8).map(|k| 80.0 + 110.0 * k as f64).collect()),
    ] {
        let model = RobotModel::resolve(robot).expect("shipped preset");
        let layout = GridLayout::new(&model).expect("layout");
        let n = layout.n;
        // The network the daemon uses: the shipped one.
        let text = cogmap_config::networks::shipped(robot).expect("a network ships for the preset");
        let trained = TrainedNetwork::from_json(text, robot).expect("the shipped network loads");
        let interpreter = GridInterpreter::new(&trained, &layout);
        let mut out = vec![0.0; n * n];
        let hidden = trained.network.hidden();
        c.bench_function(&format!("grid_{robot}_{n}x{n}_hidden_{hidden:?}"), |b| {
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
