//! The Khepera link in figures: one `N`+`H`+`D` control cycle of the
//! driver against the emulator on a real pseudo-terminal (tokio-serial on
//! the slave, real time, emulated wire time; the robot turns in place so
//! the counters change) at 9600 and 115200 baud, and
//! the host-side CPU cost of parsing the replies of one cycle; and the
//! stop latency at 9600 baud with an `N`+`H`+`D` cycle in flight.
//!
//! The stop latency is the time from the stop request to the moment the
//! `D,0,0` bytes are written into the serial device (a tap around the
//! tokio-serial stream records when that write returns). The request
//! overtakes the cycle as the runtime's driver actor does: the in-flight
//! cycle is dropped mid-exchange (a `tokio::select!` against the stop) and
//! the stop sent at once; the request arrives at a different point of the
//! cycle each iteration (5–65 ms into its ≈ 79 ms). The actor's own channel
//! hop, microseconds, is not included.
//!
//! `cargo bench -p cogmap-khepera --bench khepera`

use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll};
use std::time::{Duration, Instant};

use cogmap_config::schema::{DriverKind, DriverSection, SimSection};
use cogmap_config::{Pose, Rect, RobotFile, RobotModel};
use cogmap_khepera::{open_pty, Command, KheperaDriver, KheperaEmulator, Reply};
use cogmap_sim::Simulator;
use cogmap_sim::World;
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio_serial::SerialPortBuilderExt;

fn khepera() -> RobotModel {
    RobotModel::resolve("khepera").expect("khepera preset")
}

/// The khepera preset with the simulator's sensor physics, for an emulated robot.
fn khepera_file() -> RobotFile {
    RobotFile::resolve("khepera").expect("khepera preset")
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
            let sim = Simulator::new(khepera_file(), arena(), &SimSection::default()).expect("sim");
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

/// A byte stream that records when a write holding `D,0,0` returned.
struct Tap<S> {
    inner: S,
    stop_written: Arc<Mutex<Option<Instant>>>,
}

impl<S: AsyncRead + Unpin> AsyncRead for Tap<S> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl<S: AsyncWrite + Unpin> AsyncWrite for Tap<S> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        data: &[u8],
    ) -> Poll<std::io::Result<usize>> {
        let result = Pin::new(&mut self.inner).poll_write(cx, data);
        if matches!(result, Poll::Ready(Ok(_))) && data.windows(6).any(|w| w == b"D,0,0\n") {
            let now = Instant::now();
            *self.stop_written.lock().unwrap_or_else(|e| e.into_inner()) = Some(now);
        }
        result
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

async fn run_cycle(driver: &mut KheperaDriver) {
    // Errors are impossible on this healthy link; a cut-off cycle is the point.
    let _ = driver.request(Command::ReadProximity).await;
    let _ = driver.request(Command::ReadPosition).await;
    let _ = driver
        .request(Command::SetSpeed {
            left: 10,
            right: -10,
        })
        .await;
}

fn stop_latency(c: &mut Criterion) {
    let runtime = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .expect("runtime");
    let baud = 9600;
    let stop_written = Arc::new(Mutex::new(None));
    let (_emulator, mut driver) = runtime.block_on(async {
        let (master, slave) = open_pty().expect("pty");
        let sim = Simulator::new(khepera_file(), arena(), &SimSection::default()).expect("sim");
        let emulator = KheperaEmulator::spawn(master, sim, baud).expect("emulator");
        let port = tokio_serial::new(slave.to_string_lossy(), baud)
            .data_bits(tokio_serial::DataBits::Eight)
            .parity(tokio_serial::Parity::None)
            .stop_bits(tokio_serial::StopBits::Two)
            .open_native_async()
            .expect("open the slave");
        let tap = Tap {
            inner: port,
            stop_written: stop_written.clone(),
        };
        let driver = KheperaDriver::from_stream(tap, khepera(), Duration::from_millis(1000))
            .await
            .expect("open");
        (emulator, driver)
    });
    let mut group = c.benchmark_group("khepera_stop");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(8));
    let mut round: u64 = 0;
    group.bench_function(
        "stop request -> D,0,0 on the wire, N+H+D in flight, 9600 baud",
        |b| {
            b.iter_custom(|iters| {
                runtime.block_on(async {
                    let mut total = Duration::ZERO;
                    for _ in 0..iters {
                        round += 1;
                        // 5, 17, 29, 41, 53, 65 ms into the cycle, in turn.
                        let offset = Duration::from_millis(5 + 12 * (round % 6));
                        let arrives = tokio::time::Instant::now() + offset;
                        {
                            let cycle = run_cycle(&mut driver);
                            tokio::pin!(cycle);
                            tokio::select! {
                                biased;
                                _ = tokio::time::sleep_until(arrives) => {}
                                _ = &mut cycle => {}
                            }
                        }
                        let requested = Instant::now();
                        driver
                            .request(Command::SetSpeed { left: 0, right: 0 })
                            .await
                            .expect("stop confirmed");
                        let written = stop_written
                            .lock()
                            .unwrap_or_else(|e| e.into_inner())
                            .take()
                            .expect("the stop was written");
                        total += written.saturating_duration_since(requested);
                    }
                    total
                })
            })
        },
    );
    group.finish();
}

criterion_group!(benches, cycle, parse, stop_latency);
criterion_main!(benches);
