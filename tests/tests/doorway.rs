//! The Nomad 200 follows a wall into a 1.0 m doorway (the paper's office
//! has them): the reactive controller closed round the simulator, no map.
//!
//! At the sonar's stand-off (0.61 m from the centre, the body 0.53 m wide)
//! the activation law curved too wide, met the far jamb and turned away:
//! the robot followed the corridor past every door and the office was never
//! learnt. The convex-corner manoeuvre circles the jamb's end at the
//! stand-off instead. Checked on both sides, on eight noise seeds each.

use std::time::Duration;

use cogmap_actors::motion::ReactiveController;
use cogmap_actors::msg::{MotionGoal, WallSide};
use cogmap_config::schema::{MotionSection, SimSection};
use cogmap_config::RobotFile;
use cogmap_sim::{Simulator, World};

/// A wall across the room at y 4.35–4.5 with a 1.0 m doorway (x 3.0–4.0).
fn world(start: [f64; 3]) -> String {
    format!(
        r#"
name = "doorway"
bounds = [0.0, 0.0, 8.0, 6.15]
start = [{}, {}, {}]
[[obstacle]]
rect = [0.0, 4.35, 3.0, 4.5]
[[obstacle]]
rect = [4.0, 4.35, 8.0, 4.5]
"#,
        start[0], start[1], start[2]
    )
}

/// Follows the wall on `side` for up to `limit` simulated seconds; the
/// time the robot's centre is through the doorway (below the wall), and
/// the contacts counted.
fn through_the_doorway(
    side: WallSide,
    start: [f64; 3],
    seed: u64,
    limit: f64,
) -> (Option<f64>, u64) {
    let file = RobotFile::resolve("nomad200").expect("the nomad200 preset loads");
    let model = file.model.clone();
    let world = World::from_toml_str(&world(start), "doorway").expect("the world parses");
    let mut sim = Simulator::new(
        file,
        world,
        &SimSection {
            seed,
            ..SimSection::default()
        },
    )
    .expect("the simulator starts");
    let period = Duration::from_millis(100);
    let mut controller = ReactiveController::new(&model, &MotionSection::default(), period);
    controller.on_goal(Duration::ZERO, MotionGoal::FollowWall { side });
    let mut t = Duration::ZERO;
    while t.as_secs_f64() < limit {
        sim.advance_to(t);
        let frame = sim.sense(t);
        controller.on_frame(t, frame);
        sim.set_command(controller.decide(t).cmd);
        let pose = sim.true_pose();
        if pose.y < 4.35 && (3.0..4.0).contains(&pose.x) {
            return (Some(t.as_secs_f64()), sim.collisions());
        }
        t += period;
    }
    (None, sim.collisions())
}

#[test]
fn a_nomad_following_a_wall_turns_into_a_one_metre_doorway() {
    // 2.5 m along the wall from the doorway at the follower's ~0.05 m/s:
    // about 60 s; 150 s allows for the turn. Measured: 16 of 16. Before
    // the rounding was ended only by what lies on its circle, 12 of 16:
    // the right side 4 of 8 (the rounding started late, and the far jamb,
    // then dead ahead, ended it); the activation law alone, 0 of 16.
    let cases = [
        (WallSide::Left, [7.0, 5.0, std::f64::consts::PI]),
        (WallSide::Right, [1.0, 5.0, 0.0]),
    ];
    let mut passed = Vec::new();
    for (side, start) in cases {
        for seed in 1..=8 {
            let (through, contacts) = through_the_doorway(side, start, seed, 150.0);
            assert_eq!(contacts, 0, "{side:?} wall, seed {seed}: touched the jambs");
            if through.is_some() {
                passed.push((side, seed));
            }
        }
    }
    assert!(passed.len() >= 15, "through the doorway only in {passed:?}");
    assert!(
        [WallSide::Left, WallSide::Right].iter().all(|side| passed
            .iter()
            .filter(|(s, _)| s == side)
            .count()
            >= 7),
        "each side at least 7 of 8: {passed:?}"
    );
}
