//! The ideal map in any insertion order (issue: "partitions in any
//! insertion order"): over every built-in world and ten generated worlds of
//! each robot, obstacles inserted in random orders give P ≤ 1.1 × p_min
//! with the default (`local`) partitioning. The README's figure (worst
//! ratio over 20 orders each) comes from `cogmap ideal --order random
//! --seed N`; this test checks the same 20 orders per world (under a second).

use cogmap_actors::map::PartitionParams;
use cogmap_config::schema::MapSection;
use cogmap_runtime::evaluation::evaluate;
use cogmap_runtime::evaluation::ideal::{ideal_map, InsertionOrder};
use cogmap_sim::World;

/// Random insertion orders per world (the README's survey uses as many).
const ORDERS: u64 = 20;

#[test]
fn every_world_in_random_orders_stays_within_a_tenth_of_p_min() {
    let mut names: Vec<String> = cogmap_sim::builtin::world_names()
        .iter()
        .map(|s| s.to_string())
        .collect();
    for k in 1..=10 {
        names.push(format!("generated:khepera:{k}"));
        names.push(format!("generated:nomad200:{k}"));
    }
    let params = PartitionParams::from_config(&MapSection::default());
    let mut worst = (0.0_f64, String::new());
    for name in &names {
        let world = World::resolve(name).expect("a known world");
        for seed in 1..=ORDERS {
            let (map, _) =
                ideal_map(&world, params, InsertionOrder::Random, seed).expect("ideal map");
            let e = evaluate(&map, &world);
            assert!(e.p_min > 0, "{name}: p_min {}", e.p_min);
            if e.p_over_p_min > worst.0 {
                worst = (
                    e.p_over_p_min,
                    format!(
                        "{name} order {seed}: {} for p_min {}",
                        e.partitions, e.p_min
                    ),
                );
            }
        }
    }
    assert!(worst.0 <= 1.1, "worst P/p_min {:.3}: {}", worst.0, worst.1);
}
