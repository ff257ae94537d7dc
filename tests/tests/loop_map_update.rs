//! The map-update actor: its pure core fed hand-made modelling outcomes and
//! frames (insertion, snapshot revisions, visit counting, failed crossings,
//! persistence round trip, incoherency detection), and its async shell over
//! real channels in paused time (outcome → mode cause + snapshot + store;
//! a restarted generation resumes the stored map; incoherency → cause; a
//! blocked crossing → incoherency).

use std::sync::atomic::AtomicU32;
use std::sync::Arc;
use std::time::Duration;

use cogmap_actors::map::{
    AxisLine, Label, MapState, Orientation, PartitionParams, Partitioning, RectilinearPolygon,
};
use cogmap_actors::map_update::{
    self, IncoherencyDetector, IncoherencyParams, MapStore, MapUpdateEndpoints, MapUpdateParams,
    MapUpdater, MemoryStore,
};
use cogmap_actors::msg::{
    mode_channel, MapFeedback, MapSnapshot, Mode, ModeCause, ModeSender, ModellingOutcome,
    ObstacleModelled, SensorFrame,
};
use cogmap_config::{Pose, Rect, RobotModel};
use cogmap_runtime::evaluation::ideal::{ideal_map, InsertionOrder};
use cogmap_sim::World;
use tokio::sync::{broadcast, mpsc, watch, Mutex};
use tokio_util::sync::CancellationToken;

fn khepera() -> RobotModel {
    RobotModel::resolve("khepera").expect("the khepera preset")
}

/// Min passage of the Khepera: diameter + the default door margin.
const MIN_PASSAGE: f64 = 0.065;

/// The Khepera's IR floor: nothing in range.
const FLOOR: f64 = 80.0;

fn frame(t_s: f64, pose: Pose, readings: [f64; 8]) -> SensorFrame {
    SensorFrame {
        t: Duration::from_secs_f64(t_s),
        odometry: pose,
        readings: readings.to_vec(),
        bumps: Vec::new(),
    }
}

/// Sensors 2 and 3 (the two facing forward) read `counts`; the rest see nothing.
fn front(counts: f64) -> [f64; 8] {
    let mut r = [FLOOR; 8];
    r[2] = counts;
    r[3] = counts;
    r
}

fn updater() -> MapUpdater {
    let model = khepera();
    let detector = IncoherencyDetector::new(&model, IncoherencyParams::for_model(&model));
    MapUpdater::new(PartitionParams::default(), MIN_PASSAGE, detector)
}

fn modelled(rect: [f64; 4]) -> ObstacleModelled {
    let r = Rect::from(rect);
    let lines = vec![
        AxisLine {
            orientation: Orientation::Horizontal,
            offset: r.y0,
            from: r.x0,
            to: r.x1,
        },
        AxisLine {
            orientation: Orientation::Vertical,
            offset: r.x0,
            from: r.y0,
            to: r.y1,
        },
    ];
    ObstacleModelled {
        polygon: RectilinearPolygon::from_rect(&r),
        lines,
        side: None,
    }
}

/// The lab's room and its free-standing table, as boundary-follow would report them.
const ROOM: [f64; 4] = [0.0, 0.0, 1.0, 0.6];
const TABLE: [f64; 4] = [0.40, 0.26, 0.56, 0.36];

#[test]
fn outcomes_are_classified_inserted_and_published_with_new_revisions() {
    let mut u = updater();
    let r0 = u.revision();
    assert!(u.map().is_empty());
    // The robot is inside the room: the outline around it is the enclosure.
    u.on_frame(&frame(0.0, Pose::new(0.1, 0.1, 0.0), [FLOOR; 8]), false);
    u.on_modelled(&modelled(ROOM)).expect("inserts");
    assert!(u.map().is_enclosed(), "the room's outline is an enclosure");
    assert_eq!(u.map().walls(), Some(Rect::from(ROOM)));
    // The universe takes in the walls' thickness (the universe margin), occupied.
    let margin = u.map().params().universe_margin;
    assert!(margin > 0.0);
    let u0 = u.map().universe().expect("a universe");
    assert!((u0.x0 + margin).abs() < 1e-12 && (u0.y1 - 0.6 - margin).abs() < 1e-12);
    assert_eq!(
        u.map().partition_at(-margin / 2.0, 0.3).map(|p| p.label),
        Some(Label::Occupied)
    );
    let free_area: f64 = u.map().free_partitions().map(|p| p.rect.area()).sum();
    assert!((free_area - 0.6).abs() < 1e-12, "the whole room is free");
    let r1 = u.revision();
    assert!(r1 > r0);
    // The table is outside the robot: an obstacle, occupied in P.
    u.on_modelled(&modelled(TABLE)).expect("inserts");
    let at_table = u.map().partition_at(0.48, 0.31).expect("covered");
    assert_eq!(at_table.label, Label::Occupied);
    assert_eq!(at_table.rect, Rect::from(TABLE));
    assert!(u.map().free_partitions().count() >= 4);
    assert_eq!(u.obstacles_modelled(), 2);
    assert_eq!(u.lines().len(), 4, "both outcomes' lines are kept");
    let s = u.snapshot();
    assert!(s.revision > r1);
    assert_eq!(s.revision, u.revision());
    assert_eq!(s.partitioning.len(), u.map().len());
    // The graph is rebuilt: one node per free partition, connected around the table.
    assert_eq!(s.graph.nodes().len(), u.map().free_partitions().count());
    let comps = s.graph.components();
    assert!(comps.iter().all(|&c| c == comps[0]), "{comps:?}");
    assert_eq!(s.lines.len(), 4);
}

#[test]
fn a_bad_outline_leaves_the_map_unchanged() {
    let mut u = updater();
    u.on_modelled(&modelled(ROOM)).expect("inserts");
    let before = u.state();
    let rev = u.revision();
    // A degenerate rectangle encloses no area.
    let flat = ObstacleModelled {
        polygon: RectilinearPolygon::from_rect(&Rect::from([0.2, 0.2, 0.3, 0.2])),
        lines: Vec::new(),
        side: None,
    };
    assert!(u.on_modelled(&flat).is_err());
    assert_eq!(u.state(), before);
    assert_eq!(u.revision(), rev);
}

#[test]
fn a_visit_is_counted_on_entering_a_partition_not_while_staying() {
    let mut u = updater();
    // The robot stands at (0.8, 0.3) when the room is inserted.
    u.on_frame(&frame(0.0, Pose::new(0.8, 0.3, 0.0), [FLOOR; 8]), false);
    u.on_modelled(&modelled(ROOM)).expect("inserts");
    let visits = |u: &MapUpdater, id| u.map().get(id).expect("exists").visits;
    let room = u.map().partition_at(0.8, 0.3).expect("free").id;
    assert_eq!(
        visits(&u, room),
        1.0,
        "the new partition around the robot is entered"
    );
    u.on_modelled(&modelled(TABLE)).expect("inserts");
    let left = u.map().partition_at(0.2, 0.3).expect("free").id;
    let right = u.map().partition_at(0.8, 0.3).expect("free").id;
    assert_ne!(left, right);
    let v0 = visits(&u, left);
    let e = u.on_frame(&frame(1.0, Pose::new(0.2, 0.3, 0.0), [FLOOR; 8]), false);
    assert_eq!(e.visited, Some(left));
    assert_eq!(visits(&u, left), v0 + 1.0);
    for k in 0..5 {
        u.on_frame(
            &frame(2.0 + k as f64, Pose::new(0.21, 0.3, 0.0), [FLOOR; 8]),
            false,
        );
    }
    assert_eq!(visits(&u, left), v0 + 1.0, "staying is one visit");
    let v_right = visits(&u, right);
    let e = u.on_frame(&frame(9.0, Pose::new(0.8, 0.3, 0.0), [FLOOR; 8]), false);
    assert_eq!(e.visited, Some(right));
    assert_eq!(visits(&u, right), v_right + 1.0);
    // Decay from explore's selection.
    u.on_feedback(MapFeedback::TargetSelected { lambda: 0.5 }, true)
        .expect("applies");
    assert_eq!(visits(&u, right), 0.5 * (v_right + 1.0));
}

#[test]
fn a_failed_crossing_goes_into_d_and_drops_the_arc() {
    let mut u = updater();
    // The robot inside the room: its walls are the enclosure.
    u.on_frame(&frame(0.0, Pose::new(0.1, 0.1, 0.0), [FLOOR; 8]), false);
    u.on_modelled(&modelled(ROOM)).expect("inserts");
    u.on_modelled(&modelled(TABLE)).expect("inserts");
    let s = u.snapshot();
    let arc = s.graph.arcs()[0];
    let (a, b) = (s.graph.nodes()[arc.a], s.graph.nodes()[arc.b]);
    // Nothing seen: no episode could model what held the robot.
    let blocking = u
        .on_feedback(MapFeedback::FailedCrossing { from: a, to: b }, true)
        .expect("adjacent");
    assert_eq!(blocking, None);
    assert!(u.map().negative().contains(a, b));
    let after = u.snapshot();
    assert!(!after.graph.has_arc(a, b), "a forbidden crossing is no arc");
    assert!(after.revision > s.revision);
    // A stale id is an error, not a panic.
    let gone = cogmap_actors::map::PartitionId(9_999);
    assert!(u
        .on_feedback(MapFeedback::FailedCrossing { from: a, to: gone }, true)
        .is_err());
}

#[test]
fn a_crossing_blocked_by_what_the_robot_sees_is_an_incoherency_then_d_if_it_fails_again() {
    let mut u = updater();
    u.on_frame(&frame(0.0, Pose::new(0.1, 0.1, 0.0), [FLOOR; 8]), false);
    u.on_modelled(&modelled(ROOM)).expect("inserts");
    u.on_modelled(&modelled(TABLE)).expect("inserts");
    // The free partitions left of and right of x = 0.40 below the table:
    // the robot, at (0.30, 0.1) facing +x, sees something 2 cm ahead of
    // its front sensors, 10 cm from the table (the map holds it free).
    let a = u.map().partition_at(0.30, 0.1).expect("free").id;
    let b = u.map().partition_at(0.45, 0.1).expect("free").id;
    assert_ne!(a, b);
    let near = khepera().ir.response_at(0.02);
    u.on_frame(&frame(10.0, Pose::new(0.30, 0.1, 0.0), front(near)), false);
    let inc = u
        .on_feedback(MapFeedback::FailedCrossing { from: a, to: b }, true)
        .expect("adjacent")
        .expect("what held the robot is an incoherency");
    assert!(
        (inc.at.0 - 0.35).abs() < 0.02 && (inc.at.1 - 0.1).abs() < 0.03,
        "{inc:?}"
    );
    assert!(
        !u.map().negative().contains(a, b),
        "not in D: the episode models it"
    );
    assert_eq!(
        u.snapshot().incoherency,
        Some(inc.at),
        "boundary-follow reads it there"
    );
    // The same boundary fails again: now it goes into D.
    u.on_frame(&frame(40.0, Pose::new(0.30, 0.1, 0.0), front(near)), false);
    let again = u
        .on_feedback(MapFeedback::FailedCrossing { from: a, to: b }, true)
        .expect("adjacent");
    assert_eq!(again, None);
    assert!(u.map().negative().contains(a, b));
    // No episode possible (not exploring): D at once.
    let mut u = updater();
    u.on_frame(&frame(0.0, Pose::new(0.1, 0.1, 0.0), [FLOOR; 8]), false);
    u.on_modelled(&modelled(ROOM)).expect("inserts");
    u.on_modelled(&modelled(TABLE)).expect("inserts");
    u.on_frame(&frame(10.0, Pose::new(0.30, 0.1, 0.0), front(near)), false);
    let none = u
        .on_feedback(MapFeedback::FailedCrossing { from: a, to: b }, false)
        .expect("adjacent");
    assert_eq!(none, None);
    assert!(u.map().negative().contains(a, b));
}

#[test]
fn the_persisted_state_round_trips_and_resumes_the_same_map() {
    let mut u = updater();
    u.on_frame(&frame(0.0, Pose::new(0.1, 0.1, 0.0), [FLOOR; 8]), false);
    u.on_modelled(&modelled(ROOM)).expect("inserts");
    u.on_modelled(&modelled(TABLE)).expect("inserts");
    u.on_frame(&frame(1.0, Pose::new(0.8, 0.3, 0.0), [FLOOR; 8]), false);
    let state = u.state();
    let json = state.to_json();
    let back = MapState::from_json(&json, "test").expect("parses");
    assert_eq!(back, state);
    let model = khepera();
    let detector = IncoherencyDetector::new(&model, IncoherencyParams::for_model(&model));
    let resumed = MapUpdater::resume(&back, MIN_PASSAGE, detector).expect("resumes");
    let parts = |p: &Partitioning| {
        p.partitions()
            .map(|q| (q.id, q.rect, q.label, q.visits))
            .collect::<Vec<_>>()
    };
    assert_eq!(parts(resumed.map()), parts(u.map()));
    assert_eq!(resumed.lines(), u.lines());
    assert_eq!(resumed.map().is_enclosed(), u.map().is_enclosed());
}

fn lab_map() -> Partitioning {
    let world = World::resolve("lab").expect("built-in");
    ideal_map(&world, PartitionParams::default(), InsertionOrder::Given, 0)
        .expect("ideal map")
        .0
}

#[test]
fn an_obstacle_in_free_space_is_an_incoherency_after_n_frames() {
    let model = khepera();
    let params = IncoherencyParams::for_model(&model);
    let n = params.frames;
    assert!(n >= 2, "debounced");
    let mut d = IncoherencyDetector::new(&model, params);
    let map = lab_map();
    // At (0.25, 0.25) facing +x, something 1 cm ahead: the lab has nothing there.
    let pose = Pose::new(0.25, 0.25, 0.0);
    for k in 0..n - 1 {
        assert_eq!(
            d.on_frame(&map, &[], &frame(k as f64 * 0.1, pose, front(1000.0))),
            None,
            "frame {k} is not yet enough"
        );
    }
    let inc = d
        .on_frame(&map, &[], &frame(n as f64 * 0.1, pose, front(1000.0)))
        .expect("confirmed on frame N");
    // The obstacle point: sensor 2 at (24.5, 5.5) mm, 1 cm ahead of it.
    assert!((inc.at.0 - 0.2845).abs() < 1e-3, "{:?}", inc.at);
    assert!((inc.at.1 - 0.2555).abs() < 1e-3, "{:?}", inc.at);
    let holder = map.partition_at(inc.at.0, inc.at.1).expect("in P");
    assert_eq!(inc.partition, Some(holder.id));
    assert_eq!(holder.label, Label::Free);
}

#[test]
fn a_gap_in_the_readings_restarts_the_count() {
    let model = khepera();
    let params = IncoherencyParams::for_model(&model);
    let n = params.frames;
    let mut d = IncoherencyDetector::new(&model, params);
    let map = lab_map();
    let pose = Pose::new(0.25, 0.25, 0.0);
    let mut t = 0.0;
    let mut feed = |d: &mut IncoherencyDetector, counts: f64| {
        t += 0.1;
        d.on_frame(&map, &[], &frame(t, pose, front(counts)))
    };
    for _ in 0..n - 1 {
        assert_eq!(feed(&mut d, 1000.0), None);
    }
    assert_eq!(feed(&mut d, FLOOR), None, "a clear frame breaks the streak");
    for _ in 0..n - 1 {
        assert_eq!(feed(&mut d, 1000.0), None);
    }
    assert!(feed(&mut d, 1000.0).is_some());
}

#[test]
fn a_known_obstacle_is_no_incoherency() {
    let model = khepera();
    let mut d = IncoherencyDetector::new(&model, IncoherencyParams::for_model(&model));
    let map = lab_map();
    // Facing the table's left side (x = 0.40) from 1.5 cm: the obstacle point
    // lies on the occupied partition.
    let pose = Pose::new(0.36, 0.31, 0.0);
    for k in 0..20 {
        assert_eq!(
            d.on_frame(&map, &[], &frame(k as f64 * 0.1, pose, front(600.0))),
            None
        );
    }
    // Facing the room's bottom wall from inside: the enclosure is known too.
    let pose = Pose::new(0.2, 0.04, -std::f64::consts::FRAC_PI_2);
    for k in 0..20 {
        assert_eq!(
            d.on_frame(&map, &[], &frame(k as f64 * 0.1, pose, front(600.0))),
            None
        );
    }
    // Nothing in range: nothing to report anywhere, even with P = ∅.
    let empty = Partitioning::new(PartitionParams::default());
    for k in 0..20 {
        assert_eq!(
            d.on_frame(&empty, &[], &frame(k as f64 * 0.1, pose, [FLOOR; 8])),
            None
        );
    }
}

#[test]
fn any_obstacle_while_p_is_empty_is_an_incoherency_then_a_cooldown() {
    let model = khepera();
    let params = IncoherencyParams::for_model(&model);
    let (n, cooldown) = (params.frames, params.cooldown.as_secs_f64());
    let mut d = IncoherencyDetector::new(&model, params);
    let empty = Partitioning::new(PartitionParams::default());
    let pose = Pose::new(0.1, 0.1, 0.0);
    let mut found = None;
    for k in 0..n {
        found = d.on_frame(&empty, &[], &frame(k as f64 * 0.1, pose, front(500.0)));
    }
    let inc = found.expect("reported on frame N");
    assert_eq!(inc.partition, None);
    // Within the cooldown the same readings are ignored; after it they count again.
    for k in 0..20 {
        let t = 1.0 + k as f64 * 0.1;
        assert!(t < cooldown);
        assert_eq!(d.on_frame(&empty, &[], &frame(t, pose, front(500.0))), None);
    }
    let mut again = None;
    for k in 0..n {
        again = d.on_frame(
            &empty,
            &[],
            &frame(cooldown + 1.0 + k as f64 * 0.1, pose, front(500.0)),
        );
    }
    assert!(again.is_some());
}

/// The channel ends of one map-update generation, and what the test keeps.
struct Harness {
    frames: broadcast::Sender<SensorFrame>,
    outcomes: mpsc::Sender<ModellingOutcome>,
    feedback: mpsc::Sender<MapFeedback>,
    causes: mpsc::Receiver<ModeCause>,
    snapshots: watch::Receiver<Option<MapSnapshot>>,
    mode: ModeSender,
    task: tokio::task::JoinHandle<Result<(), map_update::MapUpdateError>>,
    cancel: CancellationToken,
}

fn params(model: &RobotModel) -> MapUpdateParams {
    MapUpdateParams {
        partition: PartitionParams::default(),
        min_passage: MIN_PASSAGE,
        incoherency: IncoherencyParams::for_model(model),
        model: model.clone(),
        modelling_budget: Duration::from_secs(60),
        report_incoherency: true,
        localization: None,
        face_resolution: 0.0,
    }
}

fn start(store: Arc<dyn MapStore>, snapshots_tx: watch::Sender<Option<MapSnapshot>>) -> Harness {
    let model = khepera();
    let (frames, frames_rx) = broadcast::channel(16);
    let (outcomes, outcomes_rx) = mpsc::channel(4);
    let (feedback, feedback_rx) = mpsc::channel(4);
    let (causes_tx, causes) = mpsc::channel(4);
    let (mode, mode_rx) = mode_channel(Mode::Exploring);
    let snapshots = snapshots_tx.subscribe();
    let cancel = CancellationToken::new();
    let endpoints = MapUpdateEndpoints {
        frames: frames_rx,
        outcomes: Arc::new(Mutex::new(outcomes_rx)),
        feedback: Arc::new(Mutex::new(feedback_rx)),
        snapshots: snapshots_tx,
        causes: causes_tx,
        mode: mode_rx,
        store,
        obstacles_modelled: Arc::new(AtomicU32::new(0)),
        correction: Arc::new(watch::channel(cogmap_actors::msg::PoseCorrection::default()).0),
    };
    let task = tokio::spawn(map_update::run(params(&model), endpoints, cancel.clone()));
    Harness {
        frames,
        outcomes,
        feedback,
        causes,
        snapshots,
        mode,
        task,
        cancel,
    }
}

#[tokio::test(start_paused = true)]
async fn the_actor_inserts_reports_persists_and_a_restart_resumes() {
    let store = Arc::new(MemoryStore::default());
    let (snapshots_tx, _) = watch::channel(None);
    let mut h = start(store.clone(), snapshots_tx.clone());
    tokio::time::sleep(Duration::from_millis(10)).await;
    assert_eq!(
        h.snapshots.borrow().as_ref().map(|s| s.partitioning.len()),
        Some(0),
        "an empty map is published at start"
    );
    h.frames
        .send(frame(0.0, Pose::new(0.1, 0.1, 0.0), [FLOOR; 8]))
        .expect("a subscriber");
    tokio::time::sleep(Duration::from_millis(10)).await;
    // Boundary-follow reports the room, then the table.
    h.mode.send(Mode::ModellingObstacle);
    h.outcomes
        .send(ModellingOutcome::Modelled(modelled(ROOM)))
        .await
        .expect("sent");
    assert_eq!(h.causes.recv().await, Some(ModeCause::ObstacleModelled));
    h.outcomes
        .send(ModellingOutcome::Modelled(modelled(TABLE)))
        .await
        .expect("sent");
    assert_eq!(h.causes.recv().await, Some(ModeCause::ObstacleModelled));
    h.outcomes
        .send(ModellingOutcome::Aborted(
            cogmap_actors::msg::AbortReason::LostContact,
        ))
        .await
        .expect("sent");
    assert!(matches!(
        h.causes.recv().await,
        Some(ModeCause::ModellingAborted { .. })
    ));
    let published = h.snapshots.borrow().clone().expect("a snapshot");
    let stored = store
        .load()
        .expect("loads")
        .expect("saved after the update");
    assert_eq!(stored.partitions.len(), published.partitioning.len());
    assert!(published
        .partitioning
        .partition_at(0.48, 0.31)
        .is_some_and(|p| p.label == Label::Occupied));
    let revision = published.revision;

    // A restart: the generation ends, a new one starts on the same store.
    h.cancel.cancel();
    h.task.await.expect("joins").expect("clean exit");
    let h2 = start(store.clone(), snapshots_tx);
    tokio::time::sleep(Duration::from_millis(10)).await;
    let resumed = h2.snapshots.borrow().clone().expect("a snapshot");
    assert_eq!(resumed.partitioning.len(), published.partitioning.len());
    assert!(resumed
        .partitioning
        .partition_at(0.48, 0.31)
        .is_some_and(|p| p.label == Label::Occupied));
    assert!(
        resumed.revision > revision,
        "readers see the resumed map as new"
    );
    h2.cancel.cancel();
    h2.task.await.expect("joins").expect("clean exit");
}

#[tokio::test(start_paused = true)]
async fn the_actor_reports_an_incoherency_only_while_exploring_and_aborts_a_silent_episode() {
    let store = Arc::new(MemoryStore::default());
    let (snapshots_tx, _) = watch::channel(None);
    let mut h = start(store, snapshots_tx);
    tokio::time::sleep(Duration::from_millis(10)).await;
    let pose = Pose::new(0.1, 0.1, 0.0);
    // While modelling, obstacles are boundary-follow's business.
    h.mode.send(Mode::ModellingObstacle);
    for k in 0..10 {
        h.frames
            .send(frame(k as f64 * 0.1, pose, front(800.0)))
            .expect("a subscriber");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    // Nobody models anything: the budget ends the episode.
    tokio::time::sleep(Duration::from_secs(61)).await;
    assert!(matches!(
        h.causes.try_recv(),
        Ok(ModeCause::ModellingAborted { .. })
    ));
    assert!(
        h.causes.try_recv().is_err(),
        "no incoherency while modelling"
    );
    h.mode.send(Mode::Exploring);
    tokio::time::sleep(Duration::from_millis(10)).await;
    // After the cooldown, exploring, an obstacle with P = ∅ is reported.
    for k in 0..5 {
        h.frames
            .send(frame(100.0 + k as f64 * 0.1, pose, front(800.0)))
            .expect("a subscriber");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    match h.causes.try_recv() {
        Ok(ModeCause::Incoherency { at }) => {
            // Where the obstacle was seen: ahead of the robot, as the
            // snapshot says.
            let seen = h.snapshots.borrow().as_ref().and_then(|s| s.incoherency);
            assert_eq!(seen, Some(at));
        }
        other => panic!("expected an incoherency, got {other:?}"),
    }
    h.cancel.cancel();
    h.task.await.expect("joins").expect("clean exit");
}

/// The shell: a failed crossing with something seen beyond the detector's
/// "near" (4.5 cm ahead of the front sensors: no incoherency of its own)
/// is reported to the supervisor as an incoherency there, and D is not told.
#[tokio::test(start_paused = true)]
async fn the_actor_reports_a_blocked_crossing_as_an_incoherency() {
    let store = Arc::new(MemoryStore::default());
    let (snapshots_tx, _) = watch::channel(None);
    let mut h = start(store, snapshots_tx);
    tokio::time::sleep(Duration::from_millis(10)).await;
    h.frames
        .send(frame(0.0, Pose::new(0.1, 0.1, 0.0), [FLOOR; 8]))
        .expect("a subscriber");
    tokio::time::sleep(Duration::from_millis(10)).await;
    for rect in [ROOM, TABLE] {
        h.outcomes
            .send(ModellingOutcome::Modelled(modelled(rect)))
            .await
            .expect("sends");
        tokio::time::sleep(Duration::from_millis(10)).await;
        assert!(matches!(
            h.causes.try_recv(),
            Ok(ModeCause::ObstacleModelled)
        ));
    }
    let (a, b) = {
        let snap = h.snapshots.borrow();
        let p = &snap.as_ref().expect("a snapshot").partitioning;
        let a = p.partition_at(0.30, 0.1).expect("free").id;
        let b = p.partition_at(0.45, 0.1).expect("free").id;
        (a, b)
    };
    assert_ne!(a, b);
    let beyond_near = khepera().ir.response_at(0.045);
    // Past the detector's cooldown after the episodes.
    for k in 0..5 {
        h.frames
            .send(frame(
                20.0 + k as f64 * 0.1,
                Pose::new(0.30, 0.1, 0.0),
                front(beyond_near),
            ))
            .expect("a subscriber");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(
        h.causes.try_recv().is_err(),
        "the detector alone says nothing"
    );
    h.feedback
        .send(MapFeedback::FailedCrossing { from: a, to: b })
        .await
        .expect("sends");
    tokio::time::sleep(Duration::from_millis(10)).await;
    match h.causes.try_recv() {
        Ok(ModeCause::Incoherency { at }) => {
            assert!(
                (at.0 - 0.375).abs() < 0.02 && (at.1 - 0.1).abs() < 0.03,
                "{at:?}"
            );
            let snap = h.snapshots.borrow();
            let s = snap.as_ref().expect("a snapshot");
            assert_eq!(s.incoherency, Some(at));
            assert!(!s.partitioning.negative().contains(a, b), "D is not told");
        }
        other => panic!("expected an incoherency, got {other:?}"),
    }
    h.cancel.cancel();
    h.task.await.expect("joins").expect("clean exit");
}

/// Once the room is enclosed, the walls traced again within half the
/// narrowest passage are taken; a trace with a side further inside (drift,
/// or a region traced from within) or further beyond (drift the other way:
/// it would make a strip of wall free) is refused and the map kept.
#[test]
fn a_retraced_enclosure_must_keep_to_the_walls_either_way() {
    use cogmap_actors::map::MapError;
    let mut u = updater();
    u.on_frame(&frame(0.0, Pose::new(0.1, 0.1, 0.0), [FLOOR; 8]), false);
    u.on_modelled(&modelled(ROOM)).expect("inserts");
    let half = MIN_PASSAGE / 2.0;
    u.on_modelled(&modelled([-0.01, 0.01, 1.02, 0.59]))
        .expect("the walls again, a centimetre or two off");
    let universe = u.map().universe();
    let inside = u.on_modelled(&modelled([0.0, 0.0, 1.0 - 2.0 * half, 0.6]));
    assert!(
        matches!(inside, Err(MapError::EnclosureOffWalls { off_m, inward: true }) if off_m > half),
        "{inside:?}"
    );
    let beyond = u.on_modelled(&modelled([-2.0 * half, 0.0, 1.0, 0.6]));
    assert!(
        matches!(beyond, Err(MapError::EnclosureOffWalls { off_m, inward: false }) if off_m > half),
        "{beyond:?}"
    );
    assert_eq!(
        u.map().universe(),
        universe,
        "the refused traces left the map as it was"
    );
}

/// A re-trace of the walls refused as off them (drift) still tells where
/// the robot meets those walls: a reading there raises no incoherency (it
/// would start the same refused re-trace again), while the same reading
/// in the open before the refusal does.
#[test]
fn the_walls_of_a_refused_retrace_explain_readings_near_them() {
    let mut u = updater();
    let pose0 = Pose::new(0.1, 0.1, 0.0);
    u.on_frame(&frame(0.0, pose0, [FLOOR; 8]), false);
    u.on_modelled(&modelled(ROOM)).expect("inserts");
    // Facing +x at (0.80, 0.10): something 1 cm ahead, 17 cm inside the
    // room's right wall — free space in the map.
    let pose = Pose::new(0.80, 0.10, 0.0);
    let mut t = 1.0;
    let mut feed = |u: &mut MapUpdater, counts: f64| {
        t += 0.1;
        u.on_frame(&frame(t, pose, front(counts)), true).incoherency
    };
    let raised = (0..5).find_map(|_| feed(&mut u, 1000.0));
    assert!(raised.is_some(), "a reading in the open is an incoherency");
    // The walls traced again with the right wall at x 0.83 (drift): the
    // trace is refused, but its wall explains the reading now.
    u.detector_mut().quiet_until(Duration::ZERO);
    let retraced = modelled([0.0, 0.0, 0.83, 0.6]);
    let refused = u.on_modelled(&ObstacleModelled {
        lines: vec![AxisLine {
            orientation: Orientation::Vertical,
            offset: 0.83,
            from: 0.0,
            to: 0.6,
        }],
        ..retraced
    });
    assert!(refused.is_err(), "{refused:?}");
    assert_eq!(u.map().walls(), Some(Rect::from(ROOM)));
    assert_eq!(u.lines().len(), 2, "the map's lines are the room's");
    assert_eq!((0..20).find_map(|_| feed(&mut u, 1000.0)), None);
}

/// Once the room is enclosed, an outline the robot's belief lies outside of
/// (so an obstacle) that reaches beyond the walls by more than half the
/// narrowest passage is the walls traced again from a drifted belief: it
/// is refused and the map kept; an obstacle against a wall is taken.
#[test]
fn an_obstacle_beyond_the_walls_is_a_drifted_retrace_and_refused() {
    use cogmap_actors::map::MapError;
    let mut u = updater();
    u.on_frame(&frame(0.0, Pose::new(0.1, 0.1, 0.0), [FLOOR; 8]), false);
    u.on_modelled(&modelled(ROOM)).expect("inserts");
    let partitions = u.map().partitions().count();
    // The belief drifted above the trace's top side.
    u.on_frame(&frame(1.0, Pose::new(0.5, 0.55, 0.0), [FLOOR; 8]), false);
    let drifted = u.on_modelled(&modelled([0.04, -0.10, 1.03, 0.476]));
    assert!(
        matches!(drifted, Err(MapError::ObstacleBeyondWalls { beyond_m }) if (beyond_m - 0.10).abs() < 1e-9),
        "{drifted:?}"
    );
    assert_eq!(u.map().partitions().count(), partitions, "the map was kept");
    assert!(u
        .map()
        .partition_at(0.5, 0.3)
        .is_some_and(|p| p.label == Label::Free));
    // A bench against the bottom wall, its line a centimetre beyond it.
    u.on_modelled(&modelled([0.30, -0.01, 0.50, 0.12]))
        .expect("an obstacle against a wall");
}

/// A known obstacle traced again from a drifted belief — its outline 4 cm
/// right of and 2 cm above the table, so mostly inside what the map holds
/// as occupied — is no new obstacle: refused, the map kept, and the offset
/// between its sides and the table's known lines handed out once as the
/// belief's drift (a loop closure). An obstacle that overlaps nothing
/// known is inserted as before, with no shift.
#[test]
fn a_known_obstacle_traced_again_is_refused_and_registers_the_belief() {
    use cogmap_actors::map::MapError;
    let mut u = updater();
    u.on_frame(&frame(0.0, Pose::new(0.1, 0.1, 0.0), [FLOOR; 8]), false);
    u.on_modelled(&modelled(ROOM)).expect("the walls");
    // The table traced all round: a line on each of its four sides.
    let all_sides = |rect: [f64; 4]| {
        let r = Rect::from(rect);
        let side = |orientation, offset, from, to| AxisLine {
            orientation,
            offset,
            from,
            to,
        };
        ObstacleModelled {
            polygon: RectilinearPolygon::from_rect(&r),
            lines: vec![
                side(Orientation::Horizontal, r.y0, r.x0, r.x1),
                side(Orientation::Vertical, r.x1, r.y0, r.y1),
                side(Orientation::Horizontal, r.y1, r.x0, r.x1),
                side(Orientation::Vertical, r.x0, r.y0, r.y1),
            ],
            side: None,
        }
    };
    u.on_modelled(&all_sides(TABLE)).expect("the table");
    assert_eq!(u.take_pose_shift(), None);
    let partitions = u.map().partitions().count();
    let again = u.on_modelled(&all_sides([0.44, 0.28, 0.60, 0.38]));
    assert!(
        matches!(again, Err(MapError::ObstacleKnown { held_percent }) if held_percent > 50.0),
        "{again:?}"
    );
    assert_eq!(u.map().partitions().count(), partitions, "the map was kept");
    let (dx, dy) = u.take_pose_shift().expect("a loop closure");
    assert!(
        (dx + 0.04).abs() < 1e-9 && (dy + 0.02).abs() < 1e-9,
        "{dx} {dy}"
    );
    assert_eq!(u.take_pose_shift(), None, "handed out once");
    u.on_modelled(&modelled([0.70, 0.10, 0.76, 0.20]))
        .expect("a new obstacle");
    assert_eq!(u.take_pose_shift(), None);
}

/// The walls traced again, the whole outline 2 cm right of and 1 cm below
/// them (drift within the tolerance of a re-trace) and with a bench
/// against the bottom wall the first lap bridged: a loop closure. The
/// belief's drift is handed out once (−2 cm, +1 cm); the outline goes in
/// with its outer sides on the known walls, so no strip beside a wall
/// turns solid, while the bench does.
#[test]
fn the_walls_traced_again_register_the_belief_and_keep_to_the_known_walls() {
    let mut u = updater();
    u.on_frame(&frame(0.0, Pose::new(0.1, 0.3, 0.0), [FLOOR; 8]), false);
    u.on_modelled(&modelled(ROOM)).expect("the walls");
    assert_eq!(u.take_pose_shift(), None, "the first lap measures nothing");
    let notched = vec![
        (0.02, -0.01),
        (0.32, -0.01),
        (0.32, 0.11),
        (0.52, 0.11),
        (0.52, -0.01),
        (1.02, -0.01),
        (1.02, 0.59),
        (0.02, 0.59),
    ];
    let again = ObstacleModelled {
        polygon: RectilinearPolygon::new(notched).expect("a valid outline"),
        lines: modelled([0.02, -0.01, 1.02, 0.59]).lines,
        side: None,
    };
    u.on_modelled(&again).expect("the walls again, drifted");
    let (dx, dy) = u.take_pose_shift().expect("a loop closure");
    assert!(
        (dx + 0.02).abs() < 1e-9 && (dy - 0.01).abs() < 1e-9,
        "{dx} {dy}"
    );
    assert_eq!(u.take_pose_shift(), None, "handed out once");
    assert_eq!(u.map().walls(), Some(Rect::from(ROOM)));
    let label = |x, y| u.map().partition_at(x, y).map(|p| p.label);
    for (x, y) in [(0.01, 0.3), (0.5, 0.595), (0.99, 0.3), (0.7, 0.005)] {
        assert_eq!(label(x, y), Some(Label::Free), "no strip at ({x}, {y})");
    }
    assert_eq!(label(0.42, 0.05), Some(Label::Occupied), "the bench");
}

/// A trace of the walls that ends with the belief a hair outside its own
/// outline (the robot stopped on the line it closed on) is still the
/// walls: an outline holding all the free space the robot has driven in
/// is no obstacle, and taken for one it would turn the whole room solid.
#[test]
fn the_walls_traced_again_from_just_outside_the_outline_are_the_walls() {
    let mut u = updater();
    u.on_frame(&frame(0.0, Pose::new(0.1, 0.3, 0.0), [FLOOR; 8]), false);
    u.on_modelled(&modelled(ROOM)).expect("the walls");
    u.on_modelled(&modelled(TABLE)).expect("the table");
    // The walls again, 3 mm inside the first lap's bottom wall; the belief
    // ends 1 mm below that line, outside the outline.
    u.on_frame(&frame(1.0, Pose::new(0.5, 0.002, 0.0), [FLOOR; 8]), false);
    u.on_modelled(&modelled([0.0, 0.003, 1.0, 0.6]))
        .expect("the walls again");
    let label = |x, y| u.map().partition_at(x, y).map(|p| p.label);
    assert_eq!(label(0.2, 0.3), Some(Label::Free), "the room stays free");
    assert_eq!(label(0.8, 0.5), Some(Label::Free));
    assert_eq!(label(0.48, 0.31), Some(Label::Occupied), "the table");
}

/// While P stays empty the detector, after twenty local-grid widths of
/// travel without an incoherency, sees as far as the reactive module
/// reacts: a wall 5 cm ahead (beyond the 3 cm of "near") is then an
/// incoherency, so a robot whose first episode aborted finds the next
/// obstacle. Before that travel, and once P holds partitions, it is not.
#[test]
fn a_robot_long_without_a_map_sees_obstacles_as_far_as_it_reacts() {
    let model = khepera();
    let params = IncoherencyParams::for_model(&model);
    let counts = model.ir.response_at(0.05);
    assert!(counts < params.ir_near_counts && counts > params.ir_seen_counts);
    let (n, patience) = (params.frames, params.empty_map_patience_m);
    let empty = Partitioning::new(PartitionParams::default());
    // Standing: 5 cm is not near.
    let mut d = IncoherencyDetector::new(&model, params.clone());
    let pose = Pose::new(0.1, 0.1, 0.0);
    for k in 0..2 * n {
        assert_eq!(
            d.on_frame(&empty, &[], &frame(k as f64 * 0.1, pose, front(counts))),
            None,
            "frame {k}: not yet travelled"
        );
    }
    // Driving 1 cm a frame: once past the patience, 5 cm is an obstacle.
    let frames_to_patience = (patience / 0.01).ceil() as u32;
    let mut found = None;
    for k in 0..frames_to_patience + n + 1 {
        let pose = Pose::new(0.1 + 0.01 * k as f64, 0.1, 0.0);
        let seen = d.on_frame(
            &empty,
            &[],
            &frame(10.0 + k as f64 * 0.1, pose, front(counts)),
        );
        found = found.or(seen);
        if k + 1 < frames_to_patience {
            assert_eq!(found, None, "frame {k}: {:.2} m travelled", 0.01 * k as f64);
        }
    }
    assert!(
        found.is_some(),
        "seen at 5 cm after {patience} m without a map"
    );
    // With partitions in P, the same travel and reading are not near.
    let mut d = IncoherencyDetector::new(&model, params);
    let map = lab_map();
    for k in 0..frames_to_patience + 2 * n {
        // Back and forth by 1 cm: the same travel, in the lab's free space.
        let pose = Pose::new(0.25 + 0.01 * (k % 2) as f64, 0.25, 0.0);
        assert_eq!(
            d.on_frame(&map, &[], &frame(k as f64 * 0.1, pose, front(counts))),
            None,
            "frame {k}: 5 cm is not near once P holds partitions"
        );
    }
}
