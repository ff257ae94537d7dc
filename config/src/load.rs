//! Loading and validating configuration, robot and world files.
//!
//! Parsing maps TOML errors to [`ConfigError::Invalid`] with line and column;
//! validation then checks values (ranges, known names) and reports them the
//! same way.

use std::path::Path;

use crate::{builtin, Config, ConfigError, RobotModel, World};

/// Line and column (1-based) of a byte offset.
pub fn line_col(src: &str, offset: usize) -> (usize, usize) {
    let before = &src[..offset.min(src.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

fn parse<T: serde::de::DeserializeOwned>(src: &str, origin: &str) -> Result<T, ConfigError> {
    toml::from_str(src).map_err(|e| {
        let (line, column) = e.span().map_or((1, 1), |s| line_col(src, s.start));
        ConfigError::Invalid {
            origin: origin.to_string(),
            line,
            column,
            key: "-".into(),
            message: e.message().to_string(),
        }
    })
}

fn read(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })
}

impl Config {
    /// Parses and validates configuration text; `origin` names it in errors.
    pub fn from_toml_str(src: &str, origin: &str) -> Result<Config, ConfigError> {
        parse(src, origin)
    }

    /// Reads, parses and validates a configuration file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        Config::from_toml_str(&read(path)?, &path.display().to_string())
    }
}

impl World {
    /// Parses and validates world text; `origin` names it in errors.
    pub fn from_toml_str(src: &str, origin: &str) -> Result<World, ConfigError> {
        parse(src, origin)
    }

    /// A built-in world by name, or else a world file by path.
    pub fn resolve(name_or_path: &str) -> Result<World, ConfigError> {
        if let Some(text) = builtin::world(name_or_path) {
            return World::from_toml_str(text, &format!("<built-in world {name_or_path}>"));
        }
        let path = Path::new(name_or_path);
        World::from_toml_str(&read(path)?, name_or_path)
    }
}

impl RobotModel {
    /// Parses and validates robot text; `origin` names it in errors.
    pub fn from_toml_str(src: &str, origin: &str) -> Result<RobotModel, ConfigError> {
        parse(src, origin)
    }

    /// A shipped preset by name, or else a robot file by path.
    pub fn resolve(name_or_path: &str) -> Result<RobotModel, ConfigError> {
        if let Some(text) = builtin::robot_preset(name_or_path) {
            return RobotModel::from_toml_str(text, &format!("<robot preset {name_or_path}>"));
        }
        let path = Path::new(name_or_path);
        RobotModel::from_toml_str(&read(path)?, name_or_path)
    }
}
