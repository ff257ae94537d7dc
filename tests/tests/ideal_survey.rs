//! Survey (ignored by default): worst P/p_min of the ideal map over the
//! built-in and 20 generated worlds and random insertion orders.

use cogmap_actors::map::PartitionParams;
use cogmap_config::schema::MapSection;
use cogmap_config::sections::map::PartitionStrategy;
use cogmap_runtime::evaluation::evaluate;
use cogmap_runtime::evaluation::ideal::{ideal_map, InsertionOrder};
use cogmap_sim::World;

#[test]
#[ignore]
fn survey() {
    let strategy = match std::env::var("STRATEGY").as_deref() {
        Ok("paper") => PartitionStrategy::Paper,
        Ok("minimal") => PartitionStrategy::Minimal,
        _ => PartitionStrategy::Local,
    };
    let seeds: u64 = std::env::var("SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let mut names: Vec<String> = cogmap_sim::builtin::world_names()
        .iter()
        .map(|s| s.to_string())
        .collect();
    for k in 1..=10 {
        names.push(format!("generated:khepera:{k}"));
        names.push(format!("generated:nomad200:{k}"));
    }
    let params = PartitionParams::from_config(&MapSection {
        strategy,
        ..MapSection::default()
    });
    let mut worst = (0.0, String::new());
    for name in &names {
        let world = World::resolve(name).unwrap();
        let mut wr: f64 = 0.0;
        let t = std::time::Instant::now();
        for seed in 1..=seeds {
            let (map, _) = ideal_map(&world, params, InsertionOrder::Random, seed).unwrap();
            let e = evaluate(&map, &world);
            if e.p_over_p_min > wr {
                wr = e.p_over_p_min;
            }
            if e.p_over_p_min > worst.0 {
                worst = (
                    e.p_over_p_min,
                    format!("{name} seed {seed}: {} / {}", e.partitions, e.p_min),
                );
            }
        }
        println!("{name}: worst {wr:.3} ({:?})", t.elapsed());
    }
    println!("WORST {:.3} {}", worst.0, worst.1);
}
