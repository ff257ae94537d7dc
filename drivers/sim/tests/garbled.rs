//! Garbled input never panics the loader: random edits of the shipped files
//! (fixed seed) give either a valid value or an error whose position lies
//! inside the text.

use cogmap_config::{builtin, Config, ConfigError, RobotModel};
use cogmap_sim::World;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// Characters that matter to TOML's grammar, plus a few ordinary ones.
const ALPHABET: &[char] = &[
    '[', ']', '=', '"', '\'', '.', ',', '{', '}', '#', '\n', ' ', '-', '0', '9', 'e', 'x', 'é',
];

/// `text` with 1–3 random deletions, insertions or replacements.
fn garble(text: &str, rng: &mut Pcg64) -> String {
    let mut chars: Vec<char> = text.chars().collect();
    for _ in 0..rng.random_range(1..=3) {
        let at = rng.random_range(0..chars.len().max(1));
        let c = ALPHABET[rng.random_range(0..ALPHABET.len())];
        match rng.random_range(0..3) {
            0 if !chars.is_empty() => {
                let end = (at + rng.random_range(1..8)).min(chars.len());
                chars.drain(at..end);
            }
            1 => chars.insert(at.min(chars.len()), c),
            _ if !chars.is_empty() => chars[at] = c,
            _ => chars.push(c),
        }
    }
    chars.into_iter().collect()
}

fn check_position(text: &str, result: Result<(), ConfigError>) {
    if let Err(ConfigError::Invalid {
        line, column, key, ..
    }) = result
    {
        let lines = text.split('\n').count();
        assert!((1..=lines).contains(&line), "line {line} of {lines}");
        let width = text
            .split('\n')
            .nth(line - 1)
            .map_or(0, |l| l.chars().count());
        assert!(
            (1..=width + 1).contains(&column),
            "column {column} of {width}"
        );
        assert!(!key.is_empty());
    }
}

#[test]
fn garbled_files_give_errors_not_panics() {
    let mut rng = Pcg64::seed_from_u64(11);
    let configs = [
        include_str!("../../../config/examples/khepera-sim.toml"),
        include_str!("../../../config/examples/nomad200-sim.toml"),
        include_str!("../../../config/examples/khepera-serial.toml"),
    ];
    let robot = builtin::robot_preset("khepera").expect("preset");
    let world = cogmap_sim::builtin::world("office").expect("world");
    let mut errors = 0;
    for round in 0..300 {
        let config = garble(configs[round % configs.len()], &mut rng);
        let result = Config::from_toml_str(&config, "c.toml").map(|_| ());
        errors += usize::from(result.is_err());
        check_position(&config, result);
        let robot = garble(robot, &mut rng);
        check_position(
            &robot,
            RobotModel::from_toml_str(&robot, "r.toml").map(|_| ()),
        );
        let world = garble(world, &mut rng);
        check_position(&world, World::from_toml_str(&world, "w.toml").map(|_| ()));
    }
    // Most edits of a config break it; some land in comments and do not.
    assert!((30..300).contains(&errors), "{errors} errors of 300");
}
