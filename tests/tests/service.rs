//! `cogmap run` as a service, against a notify socket of the test's own
//! (a Unix datagram socket named by `NOTIFY_SOCKET`, as systemd gives one):
//! `READY=1` after the state directory is checked and the first sensor
//! frame came, `STATUS=` lines, `WATCHDOG=1` every half `WATCHDOG_USEC`,
//! `STOPPING=1` after SIGTERM; the pings stop within one watchdog period
//! after an actor is made to stall (`--inject-stall`). The shipped unit
//! passes `systemd-analyze verify` where that tool exists, and its config
//! passes `cogmap check-config`.

use std::io::{BufRead, BufReader};
use std::os::unix::net::UnixDatagram;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;

use cogmap_tests::{cogmap_binary as cogmap, repo_file, run_cogmap, scratch_dir};

/// One datagram from the daemon, with when it came.
struct Note {
    at: Instant,
    text: String,
}

/// A `cogmap run` under the test's fake service manager.
struct Service {
    child: Child,
    notes: mpsc::Receiver<Note>,
    lines: mpsc::Receiver<String>,
    _dir: PathBuf,
}

impl Service {
    /// Starts `cogmap run` on the simulator in real time with `state` as
    /// its state directory, a 1 s watchdog and a heartbeat every 0.5 s.
    fn start(dir: &Path, state: &Path, extra: &[&str]) -> Service {
        let config = dir.join("cogmap.toml");
        std::fs::write(
            &config,
            format!(
                "[state]\ndir = {:?}\n[log]\nfilter = \"info\"\nstatus_interval_s = 0.5\n",
                state.display().to_string()
            ),
        )
        .expect("config written");
        let socket_path = dir.join("notify.sock");
        let _ = std::fs::remove_file(&socket_path);
        let socket = UnixDatagram::bind(&socket_path).expect("notify socket");
        let child = Command::new(cogmap())
            .args(["run", "--config"])
            .arg(&config)
            .args(extra)
            .env_remove("RUST_LOG")
            .env_remove("WATCHDOG_PID")
            .env("NOTIFY_SOCKET", &socket_path)
            .env("WATCHDOG_USEC", "1000000")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("cogmap starts");
        let (note_tx, notes) = mpsc::channel();
        std::thread::spawn(move || {
            let mut buf = [0u8; 4096];
            while let Ok(n) = socket.recv(&mut buf) {
                let note = Note {
                    at: Instant::now(),
                    text: String::from_utf8_lossy(&buf[..n]).to_string(),
                };
                if note_tx.send(note).is_err() {
                    break;
                }
            }
        });
        let mut child = child;
        let stderr = child.stderr.take().expect("piped");
        let (line_tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if line_tx.send(line).is_err() {
                    break;
                }
            }
        });
        Service {
            child,
            notes,
            lines,
            _dir: dir.to_path_buf(),
        }
    }

    /// The datagrams that come within `span`.
    fn notes_for(&self, span: Duration) -> Vec<Note> {
        let end = Instant::now() + span;
        let mut notes = Vec::new();
        while let Ok(n) = self
            .notes
            .recv_timeout(end.saturating_duration_since(Instant::now()))
        {
            notes.push(n);
        }
        notes
    }

    /// The first datagram, which must be READY=1 (within a minute: the
    /// binary may still be starting on a loaded machine).
    fn ready(&self) -> Note {
        let note = self
            .notes
            .recv_timeout(Duration::from_secs(60))
            .expect("a READY=1 notification");
        assert!(note.text.starts_with("READY=1\n"), "{:?}", note.text);
        note
    }

    /// SIGTERM; waits for the exit code and returns it with the log.
    fn terminate(mut self) -> (Option<i32>, Vec<Note>, Vec<String>) {
        let pid = Pid::from_raw(i32::try_from(self.child.id()).expect("pid fits"));
        kill(pid, Signal::SIGTERM).expect("signal sent");
        let sent = Instant::now();
        let status = loop {
            if let Some(status) = self.child.try_wait().expect("wait") {
                break status;
            }
            if sent.elapsed() > Duration::from_secs(10) {
                let _ = self.child.kill();
                panic!("cogmap run ignored SIGTERM");
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let notes = self.notes_for(Duration::from_millis(300));
        let mut lines = Vec::new();
        while let Ok(line) = self.lines.recv_timeout(Duration::from_secs(2)) {
            lines.push(line);
        }
        (status.code(), notes, lines)
    }
}

fn position(lines: &[String], needle: &str) -> usize {
    lines
        .iter()
        .position(|l| l.contains(needle))
        .unwrap_or_else(|| panic!("no {needle:?} in the log: {lines:#?}"))
}

#[test]
fn ready_after_the_first_frame_then_status_watchdog_and_stopping() {
    let dir = scratch_dir("service-notify");
    let state = dir.join("state");
    // A map to resume: the startup log says so.
    let sim = run_cogmap(&[
        "sim",
        "--duration",
        "300",
        "--state-dir",
        state.to_str().expect("utf-8"),
    ]);
    assert!(
        sim.status.success(),
        "{}",
        String::from_utf8_lossy(&sim.stderr)
    );
    // What the sim persisted, before the daemon may change it.
    let persisted: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(state.join("map.json")).expect("the sim's map.json"),
    )
    .expect("map.json is JSON");
    let count = persisted["partitions"]
        .as_array()
        .expect("partitions")
        .len();
    assert!(count > 0, "the sim learned a map");
    let service = Service::start(&dir, &state, &[]);
    let ready = service.ready();
    // (The resumed map may be published a moment after the first frame.)
    assert!(
        ready.text.contains("\nSTATUS=exploring, ") && ready.text.contains(" m travelled"),
        "{:?}",
        ready.text
    );
    let notes = service.notes_for(Duration::from_secs(3));
    let (code, tail, lines) = service.terminate();
    assert_eq!(code, Some(0), "{lines:#?}");

    // READY=1 only after the state was checked and the first frame came.
    let resumed = position(&lines, "resuming the map of the state directory");
    assert!(
        lines[resumed].contains(&format!("partitions={count}")),
        "{} (the sim persisted {count})",
        lines[resumed]
    );
    let starting = position(&lines, "daemon starting");
    assert!(
        lines[starting].contains("robot=khepera")
            && lines[starting].contains("driver=sim (world lab)"),
        "{}",
        lines[starting]
    );
    let first_frame = position(&lines, "first sensor frame: READY=1");
    assert!(resumed < starting && starting < first_frame);

    // Pings every half second (half of WATCHDOG_USEC), never a gap of a period.
    let pings: Vec<Instant> = notes
        .iter()
        .filter(|n| n.text == "WATCHDOG=1\n")
        .map(|n| n.at)
        .collect();
    assert!(pings.len() >= 4, "{} pings in 3 s", pings.len());
    let mut last = ready.at;
    for at in &pings {
        assert!(at.duration_since(last) < Duration::from_millis(900));
        last = *at;
    }
    // STATUS= with every heartbeat (every 0.5 s here).
    let statuses = notes
        .iter()
        .filter(|n| n.text.starts_with("STATUS="))
        .count();
    assert!(statuses >= 3, "{statuses} STATUS lines in 3 s");
    // The heartbeat lines too, with the figures named.
    let beat = lines
        .iter()
        .find(|l| l.contains("heartbeat"))
        .expect("a heartbeat line");
    for field in [
        "mode=",
        "partitions=",
        "free_partitions=",
        "distance_m=",
        "u_m=",
        "last_event=",
    ] {
        assert!(beat.contains(field), "{field} missing: {beat}");
    }
    assert!(
        tail.iter().any(|n| n.text == "STOPPING=1\n"),
        "no STOPPING=1 after SIGTERM: {:?}",
        tail.iter().map(|n| &n.text).collect::<Vec<_>>()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_stalled_actor_stops_the_watchdog_pings_within_one_period() {
    let dir = scratch_dir("service-stall");
    let state = dir.join("state");
    let service = Service::start(&dir, &state, &["--inject-stall", "motion@3"]);
    let ready = service.ready();
    let notes = service.notes_for(Duration::from_secs(7));
    let (code, _, lines) = service.terminate();
    // The stalled task is aborted on shutdown; the robot is still stopped.
    assert_eq!(code, Some(0), "{lines:#?}");
    let since_ready: Vec<Duration> = notes
        .iter()
        .filter(|n| n.text == "WATCHDOG=1\n")
        .map(|n| n.at.duration_since(ready.at))
        .collect();
    eprintln!("pings since READY: {since_ready:?}");
    let before = since_ready
        .iter()
        .filter(|t| **t < Duration::from_millis(2_500))
        .count();
    assert!(
        before >= 3,
        "only {before} pings before the stall: {since_ready:?}"
    );
    // Stalled at 3 s since the start (READY is a frame later): the last
    // ping is within one watchdog period (1 s) of the stall.
    let last = since_ready.last().copied().unwrap_or_default();
    assert!(
        last < Duration::from_millis(4_300),
        "pings went on after the stall: {since_ready:?}"
    );
    let stall = position(&lines, "injected stall");
    let withheld = position(&lines, "withholding the watchdog ping");
    assert!(stall < withheld);
    assert!(lines[withheld].contains("motion"), "{}", lines[withheld]);
    assert!(lines
        .iter()
        .any(|l| l.contains("robot stopped") && l.contains("reason=Shutdown")));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_shipped_unit_verifies_and_its_config_checks() {
    let unit = std::fs::read_to_string(repo_file("deploy/systemd/cogmap.service")).expect("unit");
    for key in [
        "Type=notify",
        "WatchdogSec=",
        "Restart=on-failure",
        "StateDirectory=cogmap",
        "ProtectSystem=strict",
        "ProtectHome=yes",
        "NoNewPrivileges=yes",
        "PrivateTmp=yes",
        "SupplementaryGroups=dialout",
        "ExecStart=/usr/local/bin/cogmap run --config /etc/cogmap/cogmap.toml",
    ] {
        assert!(unit.contains(key), "the unit lacks {key}");
    }
    let config = repo_file("deploy/systemd/cogmap.toml");
    let check = run_cogmap(&["check-config", config.to_str().expect("utf-8")]);
    assert!(
        check.status.success(),
        "{}",
        String::from_utf8_lossy(&check.stderr)
    );
    let toml = std::fs::read_to_string(&config).expect("config");
    assert!(
        toml.contains("dir = \"/var/lib/cogmap\""),
        "state.dir must be the StateDirectory"
    );

    let verify = Command::new("systemd-analyze").arg("--version").output();
    if !verify.is_ok_and(|o| o.status.success()) {
        eprintln!("note: no systemd-analyze here; the unit is not verified");
        return;
    }
    // verify checks that ExecStart's binary exists: point it at this build.
    let dir = scratch_dir("service-unit");
    let local = dir.join("cogmap.service");
    std::fs::write(
        &local,
        unit.replace("/usr/local/bin/cogmap", &cogmap().display().to_string()),
    )
    .expect("unit copied");
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg(&local)
        .output()
        .expect("systemd-analyze runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "systemd-analyze verify: {stderr}");
    assert!(
        !stderr.contains("cogmap.service"),
        "systemd-analyze verify complains: {stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
