//! Loading and validating configuration, robot and world files.
//!
//! Parsing maps TOML errors to [`ConfigError::Invalid`] with line and column;
//! validation then checks values (ranges, known names) and reports them the
//! same way.

use std::path::Path;

use crate::span::SpanIndex;
use crate::validate::FieldError;
use crate::{builtin, Config, ConfigError, RobotModel, World};

pub use crate::span::line_col;

/// Deserializes `src` into `T`, turning a TOML or serde error into
/// [`ConfigError::Invalid`] with its line, column and dotted key.
fn parse<T: serde::de::DeserializeOwned>(src: &str, origin: &str) -> Result<T, ConfigError> {
    toml::from_str(src).map_err(|e| de_error(src, origin, &e))
}

/// The field named by serde's "missing field `x`" message.
fn missing_field(message: &str) -> Option<&str> {
    let rest = message.strip_prefix("missing field `")?;
    rest.split('`').next()
}

fn de_error(src: &str, origin: &str, e: &toml::de::Error) -> ConfigError {
    let offset = e.span().map(|s| s.start);
    let (line, column) = offset.map_or((1, 1), |o| line_col(src, o));
    let message = e.message().trim_end().to_string();
    let index = SpanIndex::new(src);
    let mut key = offset.and_then(|o| index.key_at(o)).unwrap_or_default();
    if let Some(field) = missing_field(&message) {
        // A missing field is reported at its table's header: the key names
        // the table and the field. A top-level field gets an empty span.
        let at_table = e.span().is_some_and(|s| !s.is_empty());
        key = if key.is_empty() || !at_table {
            field.to_string()
        } else {
            format!("{key}.{field}")
        };
    }
    ConfigError::Invalid {
        origin: origin.to_string(),
        line,
        column,
        key: if key.is_empty() { "-".into() } else { key },
        message,
    }
}

/// A validation error of `src` at the value of `prefix.key`.
pub(crate) fn field_error(src: &str, origin: &str, prefix: &str, err: FieldError) -> ConfigError {
    let key = if prefix.is_empty() {
        err.key
    } else {
        format!("{prefix}.{}", err.key)
    };
    let span = SpanIndex::new(src).value_span(&key);
    let (line, column) = span.map_or((1, 1), |s| line_col(src, s.start));
    ConfigError::Invalid {
        origin: origin.to_string(),
        line,
        column,
        key,
        message: err.message,
    }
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
        let world: World = parse(src, origin)?;
        world
            .validate()
            .map_err(|e| field_error(src, origin, "", e))?;
        Ok(world)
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
