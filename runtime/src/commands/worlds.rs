//! `cogmap worlds`: lists the worlds compiled into the binary, with their
//! sizes and obstacle counts: first the paper's three environments (usable
//! as `sim.world` or `--world`), then the training and test worlds of the
//! neural sensor interpretation.
//!
//! `cogmap worlds generate --robot R --seed N [--out FILE]` writes a random
//! rectilinear world at the robot's scale ([`cogmap_sim::generate`]);
//! the same world is available anywhere a world is named as
//! `generated:R:N`.

use std::path::PathBuf;

use cogmap_config::RobotModel;
use cogmap_sim::builtin::{self, FileSet};
use cogmap_sim::generate;

use crate::error::CommandError;

/// Arguments of `cogmap worlds`.
#[derive(Debug, clap::Args)]
pub struct WorldsArgs {
    /// Without one, the listing of the built-in worlds.
    #[command(subcommand)]
    pub action: Option<WorldsAction>,
}

/// What `cogmap worlds` can do besides listing.
#[derive(Debug, clap::Subcommand)]
pub enum WorldsAction {
    /// Writes a random rectilinear world at a robot's scale.
    Generate(GenerateArgs),
}

/// Arguments of `cogmap worlds generate`.
#[derive(Debug, clap::Args)]
pub struct GenerateArgs {
    /// The robot whose scale the world is built at: a preset (khepera, nomad200) or a robot file.
    #[arg(long, value_name = "NAME|FILE")]
    pub robot: String,
    /// The seed: the same robot and seed give the same world.
    #[arg(long, value_name = "N")]
    pub seed: u64,
    /// Write the world file here (default: standard output).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

/// Runs `cogmap worlds`.
pub fn execute(args: &WorldsArgs) -> Result<(), CommandError> {
    match &args.action {
        // Not `print!`: a closed pipe (`| head`) or a full disk is an error, not a panic.
        None => crate::output::stdout(&listing()?),
        Some(WorldsAction::Generate(g)) => {
            if let Some(path) = &g.out {
                crate::output::check_writable(path, "--out")?;
            }
            let model =
                RobotModel::resolve(&g.robot).map_err(|e| super::from_flag(e, "--robot"))?;
            let world = generate::generate(&model, g.seed);
            let text = generate::to_toml(&world, &model, g.seed);
            match &g.out {
                None => crate::output::stdout(&text),
                Some(path) => crate::output::write_file(path, text),
            }
        }
    }
}

/// The sections of the listing: a heading and the worlds under it.
const SECTIONS: &[(&str, FileSet)] = &[
    (
        "Built-in worlds (the paper's environments)",
        builtin::WORLDS,
    ),
    (
        "Training worlds of the neural interpretation, Khepera scale",
        builtin::TRAINING_WORLDS_KHEPERA,
    ),
    (
        "Training worlds of the neural interpretation, Nomad 200 scale",
        builtin::TRAINING_WORLDS_NOMAD,
    ),
    (
        "Test worlds of the neural interpretation, Khepera scale",
        builtin::TEST_WORLDS_KHEPERA,
    ),
    (
        "Test worlds of the neural interpretation, Nomad 200 scale",
        builtin::TEST_WORLDS_NOMAD,
    ),
];

/// The text `cogmap worlds` prints: one line per world, `name  w × h m  n obstacles`.
pub fn listing() -> Result<String, CommandError> {
    let mut out = String::new();
    for (i, (heading, set)) in SECTIONS.iter().enumerate() {
        if i > 0 {
            out.push('\n');
        }
        out.push_str(heading);
        out.push_str(":\n");
        for world in builtin::load_set(set)? {
            let size = format!(
                "{} × {} m",
                metres(world.bounds.width()),
                metres(world.bounds.height())
            );
            out.push_str(&format!(
                "  {:<16} {:>13}  {:>3} obstacles\n",
                world.name,
                size,
                world.obstacles.len()
            ));
        }
    }
    Ok(out)
}

/// A length with at least one decimal (`1.0`, `14.5`, `0.65`).
pub fn metres(value: f64) -> String {
    let tenths = value * 10.0;
    if (tenths - tenths.round()).abs() < 1e-9 {
        format!("{value:.1}")
    } else {
        format!("{value}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_listing_names_every_world_with_its_size() {
        let text = listing().expect("built-in worlds are valid");
        let lab = text
            .lines()
            .find(|l| l.trim_start().starts_with("lab "))
            .expect("lab listed");
        assert!(lab.contains("1.0 × 0.6 m"), "{lab}");
        assert!(lab.contains("6 obstacles"), "{lab}");
        assert!(text.contains("14.5 × 10.5 m") && text.contains("20.0 × 2.5 m"));
        for name in builtin::world_names() {
            assert!(
                text.lines()
                    .any(|l| l.split_whitespace().next() == Some(name)),
                "{name} missing"
            );
        }
        // The paper's worlds come first, before any training world.
        let first_section: Vec<&str> = text
            .split("\n\n")
            .next()
            .expect("sections")
            .lines()
            .collect();
        assert_eq!(first_section.len(), 4, "{first_section:?}");
    }

    #[test]
    fn lengths_keep_one_decimal_at_least() {
        assert_eq!(metres(1.0), "1.0");
        assert_eq!(metres(14.5), "14.5");
        assert_eq!(metres(0.65), "0.65");
    }
}
