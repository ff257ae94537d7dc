//! The learning loop end to end (paper Fig. 5) over the real simulator, in
//! paused time: sensor-poll, motion, map-update, explore and boundary-follow
//! learn SOME map of `lab` from raw readings and odometry alone; the report
//! is that map evaluated against the true world; the same seed gives the
//! same run. And the daemon's map persistence: `map.json` written on
//! shutdown, resumed by the next daemon, a corrupt one refused with its name.

use std::time::Duration;

use cogmap_actors::map::{MapState, PartitionParams, Partitioning};
use cogmap_config::Config;
use cogmap_runtime::commands::sim::{run_batch, BatchOptions, BatchRun, ExploreStrategy};
use cogmap_runtime::daemon;
use cogmap_runtime::evaluation::ideal::{ideal_map, InsertionOrder};
use cogmap_runtime::persist::read_map_file;
use cogmap_sim::World;
use cogmap_tests::scratch_dir;

fn paused_config(tag: &str, seed: u64) -> Config {
    let mut config = Config::default();
    config.sim.real_time = false;
    config.sim.seed = seed;
    config.state.dir = scratch_dir(tag).join("state");
    config
}

/// Writes the ideal `lab` map as `config`'s persisted map (a map from an
/// earlier life of the daemon) and returns it, with the persisted state.
fn persist_ideal_lab(config: &Config) -> (Partitioning, MapState) {
    std::fs::create_dir_all(&config.state.dir).expect("state dir");
    let world = World::resolve("lab").expect("built-in");
    let (lab, _) =
        ideal_map(&world, PartitionParams::default(), InsertionOrder::Given, 0).expect("ideal map");
    let state = MapState::capture(&lab, &[]);
    std::fs::write(config.state.dir.join("map.json"), state.to_json()).expect("written");
    (lab, state)
}

async fn learn(config: &Config, seconds: u64, explorer: ExploreStrategy) -> BatchRun {
    let options = BatchOptions {
        duration: Duration::from_secs(seconds),
        explorer,
        learning: true,
        ..BatchOptions::default()
    };
    run_batch(config, &options).await.expect("the run starts")
}

#[tokio::test(start_paused = true)]
async fn the_loop_learns_a_map_of_the_lab_and_a_seed_repeats_it() {
    let config = paused_config("loop-learn", 1);
    let run = learn(&config, 1800, ExploreStrategy::Active).await;
    let r = &run.report;
    assert!(!r.escalated);
    assert_eq!(r.actor_restarts, 0);
    // Something was modelled and inserted: the map is no longer empty.
    assert!(r.obstacles_modelled >= 1, "{r:?}");
    assert!(r.partitions > 0 && r.free_partitions > 0, "{r:?}");
    assert!(
        r.free_partitions < r.partitions,
        "some partition is occupied"
    );
    assert_eq!(r.partitions as usize, run.map.len());
    // e's parts in the report are the map's, each in its own field, and
    // add up to e.
    let lab = World::resolve("lab").expect("built-in");
    let figures = cogmap_runtime::evaluation::evaluate(&run.map, &lab);
    assert_eq!(
        (
            r.false_free_area_m2,
            r.false_occupied_area_m2,
            r.uncovered_area_m2
        ),
        (
            figures.false_free_area,
            figures.false_occupied_area,
            figures.uncovered_area
        )
    );
    let parts = r.false_free_area_m2 + r.false_occupied_area_m2 + r.uncovered_area_m2;
    assert!(
        (parts / lab.bounds.area() - r.error).abs() < 1e-9,
        "{parts} m², e {}",
        r.error
    );
    assert!(
        r.false_occupied_area_m2 > 0.0 && r.false_free_area_m2 > 0.0,
        "{r:?}"
    );
    // The goals for the lab in 1,800 s: coverage ≥ 0.95 and e ≤
    // 0.10 (the paper's real Khepera: 0.1275). Seed 1 today: 1.000, 0.019;
    // tests/learning_matrix.rs and `cogmap bench` hold the other seeds.
    assert!(r.coverage >= 0.95, "coverage {}", r.coverage);
    assert!(r.error <= 0.10, "error {}", r.error);
    // Once partitions exist the explorer selects targets and U_m is recorded.
    let curve = &r.utility_curve;
    assert!(curve.len() >= 3, "{curve:?}");
    assert!(curve.windows(2).all(|w| w[1][0] >= w[0][0]), "{curve:?}");
    assert!(curve.iter().all(|p| p[1] > 0.0 && p[1] <= 2.0), "{curve:?}");
    assert!(
        curve.last().map(|p| p[1]) < curve.first().map(|p| p[1]),
        "U_m falls while the map is explored: {curve:?}"
    );
    // The map was persisted where the config says.
    let (state, identity) = read_map_file(&config.state.dir.join("map.json")).expect("a map state");
    let identity = identity.expect("the map records what it maps");
    assert_eq!(
        (identity.robot.as_str(), identity.frame.as_str()),
        ("khepera", "lab")
    );
    assert_eq!(state.partitions.len(), run.map.len());

    // The same seed: the same map, the same report (wall time apart).
    let again = learn(
        &paused_config("loop-learn-again", 1),
        1800,
        ExploreStrategy::Active,
    )
    .await;
    let mut a = run.report.clone();
    let mut b = again.report.clone();
    a.wall_time_s = 0.0;
    b.wall_time_s = 0.0;
    (a.speedup, b.speedup) = (0.0, 0.0);
    assert_eq!(a, b);
}

#[tokio::test(start_paused = true)]
async fn the_random_explorer_is_reported_and_runs_the_same_loop() {
    let config = paused_config("loop-random", 1);
    let run = learn(&config, 1800, ExploreStrategy::Random).await;
    let r = &run.report;
    assert_eq!(serde_json::to_value(r).expect("json")["explorer"], "random");
    assert!(r.partitions > 0, "{r:?}");
    assert!(!r.utility_curve.is_empty());
}

#[tokio::test(start_paused = true)]
async fn the_daemon_resumes_its_persisted_map_and_refuses_a_corrupt_one() {
    let config = paused_config("loop-resume", 1);
    // A map from an earlier life of the daemon: the ideal lab.
    let (lab, before) = persist_ideal_lab(&config);

    let summary = daemon::run(config.clone(), tokio::time::sleep(Duration::from_secs(20)))
        .await
        .expect("a clean run");
    let after = summary.learning.map.expect("map-update ran");
    let rects = |s: &MapState| {
        s.partitions
            .iter()
            .map(|p| (p.id, p.rect, p.label))
            .collect::<Vec<_>>()
    };
    // Nothing new was modelled in 20 s: the same partitions, and the robot
    // was counted in the one it started in (the map was really in use).
    assert_eq!(summary.learning.obstacles_modelled, 0);
    assert_eq!(rects(&after), rects(&before));
    let start = lab.partition_at(0.1, 0.1).expect("free").id;
    let visits = after
        .partitions
        .iter()
        .find(|p| p.id == start)
        .map(|p| p.visits);
    assert!(visits.is_some_and(|v| v > 0.0), "{visits:?}");
    // …and written back on shutdown.
    assert_eq!(
        read_map_file(&config.state.dir.join("map.json"))
            .expect("parses")
            .0,
        after
    );
    // Explore used the resumed graph: it selected targets at once.
    assert!(!summary.learning.utility_curve.is_empty());

    // A corrupt map file stops the daemon at start, naming the file (exit 2).
    std::fs::write(config.state.dir.join("map.json"), "{ not json").expect("written");
    let err = daemon::run(config.clone(), std::future::pending())
        .await
        .expect_err("refused");
    assert_eq!(err.exit_code(), 2, "{err}");
    assert!(err.to_string().contains("map.json"), "{err}");
}

#[tokio::test(start_paused = true)]
async fn a_restarted_map_update_continues_the_map_and_an_escalation_persists_it() {
    use cogmap_actors::explore::Strategy;
    use cogmap_runtime::daemon::LoopOptions;
    use cogmap_runtime::fault::FaultPlan;
    use cogmap_runtime::supervisor::End;

    let mut config = paused_config("loop-escalate", 1);
    config.supervisor.intensity_restarts = 2;
    let (lab, before) = persist_ideal_lab(&config);

    let model = config.robot_model().expect("model");
    let (driver, _probe) = daemon::open_simulator(&config, &model).expect("simulator");
    let faults = FaultPlan::new(
        ["map-update@2.0", "map-update@4.0", "map-update@6.0"]
            .iter()
            .map(|s| s.parse().expect("an injection")),
    );
    let options = LoopOptions {
        learning: true,
        strategy: Strategy::Active,
        resume: true,
    };
    let summary = daemon::supervise(
        &config,
        &model,
        Box::new(driver),
        faults,
        options,
        std::future::pending(),
    )
    .await
    .expect("starts");
    assert!(
        matches!(&summary.end, End::Escalated { actor, .. } if actor == "map-update"),
        "{:?}",
        summary.end
    );
    // Two restarts, the third failure escalated.
    assert_eq!(summary.restarts["map-update"], 2);
    // Every generation resumed the same partitions; the last one's map,
    // visit counters included, was persisted on escalation.
    let after = summary.learning.map.expect("a map");
    let shape = |s: &MapState| {
        s.partitions
            .iter()
            .map(|p| (p.id, p.rect, p.label))
            .collect::<Vec<_>>()
    };
    assert_eq!(shape(&after), shape(&before));
    assert_eq!(
        read_map_file(&config.state.dir.join("map.json"))
            .expect("parses")
            .0,
        after
    );
    let start = lab.partition_at(0.1, 0.1).expect("free").id;
    assert!(after
        .partitions
        .iter()
        .any(|p| p.id == start && p.visits > 0.0));
}
