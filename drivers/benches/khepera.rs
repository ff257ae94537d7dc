//! The Khepera link in figures: one `N`+`H`+`D` control cycle of the
//! driver against the emulator on a real pseudo-terminal (tokio-serial on
//! the slave, real time, emulated wire time; the robot turns in place so
//! the counters change) at 9600 and 115200 baud, and
//! the host-side CPU cost of parsing the replies of one cycle.
//!
//! `cargo bench -p cogmap-drivers --bench khepera`

use std::time::{Duration, Instant};

use cogmap_config::schema::{DriverKind, DriverSection, SimSection};
use cogmap_config::{Pose, Rect, RobotModel, World};
use cogmap_drivers::khepera::{open_pty, Command, KheperaDriver, KheperaEmulator, Reply};
use cogmap_drivers::sim::Simulator;
use criterion::{black_box, criterion_group, criterion_main, Criterion};

fn khepera() -> RobotModel {
    RobotModel::resolve("khepera").expect("khepera preset")
}

fn arena() -> World {
    World::from_rects(
        "arena",
        Rect::from([0.0, 0.0, 1.0, 0.6]),
        Pose::from([0.1, 0.3, 0.0]),
        [Rect::from([0.16, 0.25, 0.2, 0.35])],
    )
}

fn cycle(c: &mut Criterion) {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    let mut group = c.benchmark_group("khepera_cycle_pty");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(6));
    for baud in [9600u32, 115_200] {
        let (_emulator, mut driver) = runtime.block_on(async {
            let (master, slave) = open_pty().expect("pty");
            let sim = Simulator::new(khepera(), arena(), &SimSection::default()).expect("sim");
            let emulator = KheperaEmulator::spawn(master, sim, baud).expect("emulator");
            let section = DriverSection {
                kind: DriverKind::KheperaSerial,
                port: slave.to_string_lossy().into_owned(),
                baud,
                timeout_ms: 1000,
            };
            let mut driver = KheperaDriver::open(&section, khepera())
                .await
                .expect("open");
            // Counters as after some 10 m of travel: replies of usual length.
            driver
                .request(Command::SetPosition {
                    left: 123_456,
                    right: -123_456,
                })
                .await
                .expect("G");
            (emulator, driver)
        });
        group.bench_function(format!("N+H+D at {baud} baud"), |b| {
            b.iter_custom(|iters| {
                runtime.block_on(async {
                    let begin = Instant::now();
                    for _ in 0..iters {
                        driver.request(Command::ReadProximity).await.expect("N");
                        driver.request(Command::ReadPosition).await.expect("H");
                        driver
                            .request(Command::SetSpeed {
                                left: 10,
                                right: -10,
                            })
                            .await
                            .expect("D");
                    }
                    begin.elapsed()
                })
            })
        });
    }
    group.finish();
}

fn parse(c: &mut Criterion) {
    let replies = [
        "n,1023,450,275,190,150,125,110,80\r\n",
        "h,-2147483000,123456\r\n",
        "d\r\n",
    ];
    c.bench_function("khepera_parse_cycle_replies", |b| {
        b.iter(|| {
            for line in replies {
                black_box(Reply::parse(black_box(line)).expect("valid"));
            }
        })
    });
}

criterion_group!(benches, cycle, parse);
criterion_main!(benches);
