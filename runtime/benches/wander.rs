//! Simulated seconds per wall second of the wander loop (sensor-poll +
//! motion under the supervisor, over the simulator) in `lab`, in paused
//! time on a current-thread runtime — the way `cogmap sim` runs. Goal:
//! ≥ 1,000× real time.
//!
//! Each iteration is one 60-simulated-second batch run. Besides criterion's
//! time per iteration, the bench prints the speed-up directly.
//!
//! `cargo bench -p cogmap-runtime --bench wander`

use std::time::{Duration, Instant};

use cogmap_config::Config;
use cogmap_runtime::commands::sim::{run_batch, BatchOptions};
use criterion::{criterion_group, criterion_main, Criterion};

const SIM_SECONDS: u64 = 60;

fn config() -> Config {
    let mut config = Config::default();
    config.sim.real_time = false;
    config.state.dir =
        std::env::temp_dir().join(format!("cogmap-bench-wander-{}", std::process::id()));
    config
}

/// One batch run; returns the wall time it took.
fn one_run(config: &Config) -> Duration {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .start_paused(true)
        .build()
        .expect("a runtime");
    let options = BatchOptions {
        duration: Duration::from_secs(SIM_SECONDS),
        ..BatchOptions::default()
    };
    let start = Instant::now();
    let run = runtime
        .block_on(run_batch(config, &options))
        .expect("the run completes");
    let wall = start.elapsed();
    assert_eq!(run.report.sim_time_s, SIM_SECONDS as f64);
    wall
}

fn wander(c: &mut Criterion) {
    let config = config();
    let mut group = c.benchmark_group("wander");
    group.sample_size(10);
    group.bench_function("lab_60_sim_s_paused", |b| {
        b.iter_custom(|iters| (0..iters).map(|_| one_run(&config)).sum())
    });
    group.finish();

    let runs = 10;
    let wall: Duration = (0..runs).map(|_| one_run(&config)).sum();
    let ratio = (runs * SIM_SECONDS) as f64 / wall.as_secs_f64();
    println!(
        "wander in lab: {ratio:.0} simulated seconds per wall second \
         ({runs} runs of {SIM_SECONDS} sim s in {:.3} s wall)",
        wall.as_secs_f64()
    );
    let _ = std::fs::remove_dir_all(&config.state.dir);
}

criterion_group!(benches, wander);
criterion_main!(benches);
