//! Ray casting, collisions and corners of the simulator's scene, against
//! hand-computed geometry and against brute force in a 1,000-obstacle world.

use cogmap_config::{Pose, Rect};
use cogmap_sim::Scene;
use cogmap_sim::World;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

fn world(bounds: [f64; 4], obstacles: &[[f64; 4]]) -> World {
    let rects = obstacles.iter().map(|&r| Rect::from(r));
    World::from_rects("test", Rect::from(bounds), Pose::new(0.1, 0.1, 0.0), rects)
}

/// A random world of `n` obstacles in 14.5 × 10.5 m, as the benchmark uses.
fn random_world(n: usize, seed: u64) -> World {
    let mut rng = Pcg64::seed_from_u64(seed);
    let obstacles: Vec<[f64; 4]> = (0..n)
        .map(|_| {
            let x = rng.random_range(0.0..14.0);
            let y = rng.random_range(0.0..10.0);
            let w = rng.random_range(0.05..0.5);
            let h = rng.random_range(0.05..0.5);
            [x, y, x + w, y + h]
        })
        .collect();
    world([0.0, 0.0, 14.5, 10.5], &obstacles)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

#[test]
fn ray_hits_obstacle_face_and_walls_where_computed_by_hand() {
    let s = Scene::new(&world([0.0, 0.0, 1.0, 0.6], &[[0.30, 0.20, 0.45, 0.35]]));
    // Straight at the obstacle's left face from (0.1, 0.3).
    let hit = s.cast((0.1, 0.3), 0.0, 10.0).expect("hit");
    assert!(close(hit.distance, 0.2), "{hit:?}");
    assert_eq!(hit.normal, (-1.0, 0.0));
    assert!(close(hit.point.0, 0.30) && close(hit.point.1, 0.3));
    // Upwards misses the obstacle and meets the top wall.
    let hit = s.cast((0.1, 0.3), FRAC_PI_2, 10.0).expect("hit");
    assert!((hit.distance - 0.3).abs() < 1e-12);
    assert!(hit.normal.1 == -1.0 && hit.normal.0.abs() < 1e-12);
    // 45° from (0.1, 0.05): at y = 0.20 it is at x = 0.25, left of the
    // obstacle, so it enters by the left face at (0.30, 0.25).
    let hit = s.cast((0.1, 0.05), FRAC_PI_4, 10.0).expect("hit");
    assert!((hit.distance - 0.2 * 2f64.sqrt()).abs() < 1e-12, "{hit:?}");
    assert_eq!(hit.normal, (-1.0, 0.0));
    // Out of range: nothing.
    assert!(s.cast((0.1, 0.3), 0.0, 0.19).is_none());
    // Left wall.
    let hit = s.cast((0.1, 0.3), PI, 10.0).expect("hit");
    assert!(close(hit.distance, 0.1));
    assert_eq!(hit.normal.0, 1.0);
    // Incidence: a 60° ray to the bottom wall meets it 30° off normal.
    let angle = -PI / 3.0;
    let hit = s.cast((0.1, 0.5), angle, 10.0).expect("hit");
    assert!((hit.incidence(angle) - PI / 6.0).abs() < 1e-9);
}

#[test]
fn index_agrees_with_brute_force_in_a_thousand_obstacle_world() {
    let w = random_world(1000, 7);
    let s = Scene::new(&w);
    let mut rng = Pcg64::seed_from_u64(11);
    let mut hits = 0;
    for _ in 0..5000 {
        let o = (rng.random_range(0.0..14.5), rng.random_range(0.0..10.5));
        let a = rng.random_range(-PI..PI);
        let range = rng.random_range(0.1..8.0);
        let fast = s.cast(o, a, range);
        let slow = s.cast_brute_force(o, a, range);
        match (fast, slow) {
            (Some(f), Some(b)) => {
                hits += 1;
                assert!(
                    (f.distance - b.distance).abs() < 1e-12,
                    "{o:?} {a}: {f:?} vs {b:?}"
                );
            }
            (None, None) => {}
            other => panic!("index and brute force disagree at {o:?} {a}: {other:?}"),
        }
    }
    assert!(hits > 1000, "too few hits to be a test: {hits}");
}

#[test]
fn circle_penetration_and_contacts() {
    let s = Scene::new(&world([0.0, 0.0, 1.0, 0.6], &[[0.30, 0.20, 0.45, 0.35]]));
    assert!(!s.circle_collides(0.1, 0.1, 0.05));
    assert!((s.circle_penetration(0.03, 0.1, 0.05) - 0.02).abs() < 1e-12);
    assert!((s.circle_penetration(0.27, 0.3, 0.05) - 0.02).abs() < 1e-12);
    // Touching is not penetrating (the radius is the exact gap).
    let gap = 0.30 - 0.25;
    assert!(!s.circle_collides(0.25, 0.3, gap));
    assert!(s.circle_collides(0.25, 0.3, gap + 1e-9));
    let contacts = s.contact_points(0.25, 0.3, 0.051);
    assert_eq!(contacts, vec![(0.30, 0.3)]);
}

#[test]
fn corners_are_the_outline_vertices() {
    // An obstacle against the bottom wall: its two top vertices are convex,
    // the two where it meets the wall are concave, plus the room's four.
    let s = Scene::new(&world([0.0, 0.0, 1.0, 0.6], &[[0.30, 0.0, 0.45, 0.35]]));
    let mut convex: Vec<(f64, f64)> = s
        .corners()
        .iter()
        .filter(|c| c.convex)
        .map(|c| (c.x, c.y))
        .collect();
    let mut concave: Vec<(f64, f64)> = s
        .corners()
        .iter()
        .filter(|c| !c.convex)
        .map(|c| (c.x, c.y))
        .collect();
    convex.sort_by(|a, b| a.partial_cmp(b).unwrap());
    concave.sort_by(|a, b| a.partial_cmp(b).unwrap());
    assert_eq!(convex, vec![(0.30, 0.35), (0.45, 0.35)]);
    assert_eq!(
        concave,
        vec![
            (0.0, 0.0),
            (0.0, 0.6),
            (0.30, 0.0),
            (0.45, 0.0),
            (1.0, 0.0),
            (1.0, 0.6)
        ]
    );
    // Two overlapping obstacles: the crossing of their outlines is a concave corner.
    let s = Scene::new(&world(
        [0.0, 0.0, 2.0, 2.0],
        &[[0.5, 0.5, 1.0, 1.0], [0.8, 0.8, 1.5, 1.2]],
    ));
    assert!(s
        .corners()
        .iter()
        .any(|c| !c.convex && c.x == 1.0 && c.y == 0.8));
    assert!(s
        .corners()
        .iter()
        .any(|c| !c.convex && c.x == 0.8 && c.y == 1.0));
    // Near (1.0, 0.85): the crossing (1.0, 0.8) first, then (0.8, 1.0) is too far.
    let near = s.corners_within(1.0, 0.85, 0.1);
    assert_eq!(near.len(), 1);
    assert_eq!((near[0].x, near[0].y), (1.0, 0.8));
    // The buried vertices are not corners.
    assert!(!s.corners().iter().any(|c| c.x == 1.0 && c.y == 1.0));
    assert!(!s.corners().iter().any(|c| c.x == 0.8 && c.y == 0.8));
}

#[test]
fn visible_corner_in_a_cone() {
    let s = Scene::new(&world([0.0, 0.0, 2.0, 2.0], &[[1.0, 1.0, 1.5, 1.5]]));
    // From (0.5, 0.5) looking at 45°: the obstacle's corner (1.0, 1.0) is on the axis.
    let d = s
        .nearest_visible_corner((0.5, 0.5), FRAC_PI_4, 0.2, 5.0)
        .expect("corner");
    assert!((d - 0.5 * 2f64.sqrt()).abs() < 1e-12);
    // Out of reach: nothing.
    assert!(s
        .nearest_visible_corner((0.5, 0.5), FRAC_PI_4, 0.05, 0.6)
        .is_none());
    // From (1.25, 0.5) looking up, the obstacle hides the far corners (1.0, 1.5),
    // (1.5, 1.5) and the room corners; the near ones (1.0, 1.0), (1.5, 1.0) are
    // outside a narrow cone, so nothing is visible.
    assert!(s
        .nearest_visible_corner((1.25, 0.5), FRAC_PI_2, 0.3, 5.0)
        .is_none());
    // A wider cone sees the near corners at √(0.25² + 0.5²).
    let d = s
        .nearest_visible_corner((1.25, 0.5), FRAC_PI_2, 0.5, 5.0)
        .expect("corner");
    assert!((d - 0.25f64.hypot(0.5)).abs() < 1e-12);
    // Looking away there is none within 0.3 m.
    assert!(s
        .nearest_visible_corner((0.5, 0.5), -3.0 * FRAC_PI_4, 0.2, 0.3)
        .is_none());
}

#[test]
fn a_ray_along_a_direction_turned_by_the_pose_hits_as_the_ray_at_its_angle() {
    // The sensors turn each ray's body-frame direction by the pose rather
    // than taking the sine and cosine of the sum of angles: the two differ
    // by rounding only, and the incidence's cosine is the cosine of the
    // incidence.
    let s = Scene::new(&random_world(200, 7));
    let mut rng = Pcg64::seed_from_u64(11);
    for _ in 0..2_000 {
        let origin = (rng.random_range(0.0..14.5), rng.random_range(0.0..10.5));
        let (theta, body): (f64, f64) = (rng.random_range(-PI..PI), rng.random_range(-PI..PI));
        let (st, ct) = theta.sin_cos();
        let (sb, cb) = body.sin_cos();
        let turned = (ct * cb - st * sb, st * cb + ct * sb);
        let by_angle = s.cast(origin, theta + body, 5.0);
        let along = s.cast_along(origin, turned, 5.0);
        match (by_angle, along) {
            (Some(a), Some(b)) => {
                assert!((a.distance - b.distance).abs() < 1e-9, "{a:?} vs {b:?}");
                let cos = b.incidence_cos(turned);
                assert!((cos - a.incidence(theta + body).cos()).abs() < 1e-9);
            }
            (None, None) => {}
            (a, b) => panic!("from {origin:?}: {a:?} vs {b:?}"),
        }
    }
}
