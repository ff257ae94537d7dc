//! Loading and validating configuration, robot and suite files.
//!
//! Parsing maps TOML errors to [`ConfigError::Invalid`] with line and column;
//! validation then checks values (ranges, known names) and reports them the
//! same way. The helpers are public so that the crates owning other files
//! (the simulator's world files) report their errors the same way.

use std::path::{Path, PathBuf};

use crate::robot::{RawRobotFile, RobotFile};
use crate::span::SpanIndex;
use crate::validate::FieldError;
use crate::{builtin, Config, ConfigError, RobotModel, Suite};

pub use crate::span::line_col;

/// Deserializes `src` into `T`, turning a TOML or serde error into
/// [`ConfigError::Invalid`] with its line, column and dotted key.
pub fn parse<T: serde::de::DeserializeOwned>(src: &str, origin: &str) -> Result<T, ConfigError> {
    toml::from_str(src).map_err(|e| de_error(src, origin, &e))
}

/// The field named by serde's "missing field `x`" message.
fn missing_field(message: &str) -> Option<&str> {
    let rest = message.strip_prefix("missing field `")?;
    rest.split('`').next()
}

/// A TOML or serde error as [`ConfigError::Invalid`], its key found from its span.
fn de_error(src: &str, origin: &str, e: &toml::de::Error) -> ConfigError {
    let offset = e.span().map(|s| s.start);
    let (line, column) = offset.map_or((1, 1), |o| line_col(src, o));
    let mut message = e.message().trim_end().to_string();
    // toml says only "duplicate key"; the span holds the key's own text.
    if message == "duplicate key" {
        if let Some(token) = e.span().and_then(|s| src.get(s)).map(str::trim) {
            if !token.is_empty() {
                message = format!("duplicate key `{token}`");
            }
        }
    }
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

/// An error about the value of the dotted `key` of the TOML text `src`
/// (from `origin`), placed at that value's line and column (1:1 when the
/// text does not write the key). For checks made outside this crate, such as
/// a tracing filter or a network file that the config names.
pub fn invalid_at(src: &str, origin: &str, key: &str, message: impl Into<String>) -> ConfigError {
    field_error(src, origin, FieldError::new(key, message))
}

/// A validation error of `src`, placed at the value of its (dotted) key.
pub fn field_error(src: &str, origin: &str, err: FieldError) -> ConfigError {
    let span = SpanIndex::new(src).value_span(&err.key);
    let (line, column) = span.map_or((1, 1), |s| line_col(src, s.start));
    ConfigError::Invalid {
        origin: origin.to_string(),
        line,
        column,
        key: err.key,
        message: err.message,
    }
}

/// The text of the file at `path`, or [`ConfigError::Io`] naming it.
pub fn read(path: &Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Whether a robot or world reference is meant as a file path rather than a
/// built-in name: it has a directory part or a `.toml` ending.
fn looks_like_path(reference: &str) -> bool {
    reference.contains('/') || reference.contains('\\') || reference.ends_with(".toml")
}

/// `reference` as a path, relative ones taken from `base_dir`.
fn resolve_path(reference: &str, base_dir: Option<&Path>) -> PathBuf {
    let path = Path::new(reference);
    match base_dir {
        Some(dir) if path.is_relative() => dir.join(path),
        _ => path.to_path_buf(),
    }
}

/// What a robot, world or suite reference names.
pub enum Target {
    /// A compiled-in file: its TOML text.
    Builtin(&'static str),
    /// A file to read.
    File(PathBuf),
}

/// Resolves a reference: a built-in name first (`builtin`, its text when
/// `reference` names one), then an existing file, then anything path-like
/// (so that a missing file reports as such); a bare word that is neither is
/// an unknown `what`, the message listing the `known` names.
pub fn locate(
    reference: &str,
    base_dir: Option<&Path>,
    builtin: Option<&'static str>,
    what: &str,
    known: &[&str],
) -> Result<Target, ConfigError> {
    if let Some(text) = builtin {
        return Ok(Target::Builtin(text));
    }
    let path = resolve_path(reference, base_dir);
    if path.is_file() || looks_like_path(reference) {
        return Ok(Target::File(path));
    }
    Err(ConfigError::Unknown {
        origin: "config".into(),
        key: String::new(),
        message: format!(
            "unknown {what} `{reference}`; built-in: {} (or give the path of a {what} file ending in .toml)",
            known.join(", ")
        ),
    })
}

impl RobotFile {
    /// A shipped preset by name, or else a robot file by path, relative
    /// paths taken from `base_dir` (the current directory when `None`).
    pub fn resolve_in(
        name_or_path: &str,
        base_dir: Option<&Path>,
    ) -> Result<RobotFile, ConfigError> {
        match locate(
            name_or_path,
            base_dir,
            builtin::robot_preset(name_or_path),
            "robot",
            &builtin::robot_preset_names(),
        )
        .map_err(|e| with_key(e, "robot.model"))?
        {
            Target::Builtin(text) => {
                RobotFile::from_toml_str(text, &format!("<robot preset {name_or_path}>"))
            }
            Target::File(path) => {
                RobotFile::from_toml_str(&read(&path)?, &path.display().to_string())
            }
        }
    }

    /// Parses and validates robot text; `origin` names it in errors.
    pub fn from_toml_str(src: &str, origin: &str) -> Result<RobotFile, ConfigError> {
        let raw: RawRobotFile = parse(src, origin)?;
        let file = RobotFile::from(raw);
        file.validate().map_err(|e| field_error(src, origin, e))?;
        Ok(file)
    }

    /// A shipped preset by name, or else a robot file by path (relative to
    /// the current directory).
    pub fn resolve(name_or_path: &str) -> Result<RobotFile, ConfigError> {
        RobotFile::resolve_in(name_or_path, None)
    }
}

impl RobotModel {
    /// The learner's part of [`RobotFile::resolve_in`].
    pub fn resolve_in(
        name_or_path: &str,
        base_dir: Option<&Path>,
    ) -> Result<RobotModel, ConfigError> {
        RobotFile::resolve_in(name_or_path, base_dir).map(|f| f.model)
    }
}

/// Fills in the config key of an [`ConfigError::Unknown`] made without one.
pub fn with_key(e: ConfigError, key: &str) -> ConfigError {
    match e {
        ConfigError::Unknown {
            origin,
            key: k,
            message,
        } if k.is_empty() => ConfigError::Unknown {
            origin,
            key: key.into(),
            message,
        },
        other => other,
    }
}

/// Re-reports a failure to resolve the reference at `key` of the config
/// text at that key's value. Errors inside a referenced file (which name
/// their own file, line and column) pass through unchanged.
fn at_reference(src: &str, origin: &str, key: &str, e: ConfigError) -> ConfigError {
    let message = match e {
        ConfigError::Unknown { message, .. } => message,
        ConfigError::Io { path, source } => {
            format!("cannot read `{}`: {source}", path.display())
        }
        ConfigError::Mismatch { message, .. } => message,
        invalid @ ConfigError::Invalid { .. } => return invalid,
    };
    field_error(src, origin, FieldError::new(key, message))
}

/// A check of a parsed config that this crate cannot make, because the
/// world files belong to the simulator (`cogmap_sim::check_world`): that
/// `sim.world` resolves to a valid world and, in simulation, that the robot
/// fits at its start pose.
pub type WorldCheck = fn(&Config, &RobotModel) -> Result<(), WorldFault>;

/// What a [`WorldCheck`] found wrong.
#[derive(Debug)]
pub enum WorldFault {
    /// `sim.world` does not resolve: an unknown name, an unreadable or an
    /// invalid world file.
    World(ConfigError),
    /// The world resolves, but the robot does not fit at its start pose.
    Start(ConfigError),
}

impl Config {
    /// Parses and validates configuration text; `origin` names it in
    /// errors. Relative robot paths are taken from the current directory.
    /// Besides every value, checks that `robot.model` resolves to a valid
    /// robot; `sim.world` is only checked not to be empty (see
    /// [`Config::from_toml_str_with`]).
    pub fn from_toml_str(src: &str, origin: &str) -> Result<Config, ConfigError> {
        Config::parse_checked(src, origin, None, None)
    }

    /// [`Config::from_toml_str`], and `check` on `sim.world`, its failure
    /// reported at the key's value.
    pub fn from_toml_str_with(
        src: &str,
        origin: &str,
        check: WorldCheck,
    ) -> Result<Config, ConfigError> {
        Config::parse_checked(src, origin, None, Some(check))
    }

    /// Reads, parses and validates a configuration file; relative robot and
    /// world paths in it are taken from the file's directory. `sim.world`
    /// is only checked not to be empty (see [`Config::load_with`]).
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        Config::load_checked(path, None)
    }

    /// [`Config::load`], and `check` on `sim.world`, its failure reported at
    /// the key's value in the file.
    pub fn load_with(path: &Path, check: WorldCheck) -> Result<Config, ConfigError> {
        Config::load_checked(path, Some(check))
    }

    fn load_checked(path: &Path, check: Option<WorldCheck>) -> Result<Config, ConfigError> {
        let base_dir = match path.parent() {
            Some(dir) if !dir.as_os_str().is_empty() => dir.to_path_buf(),
            _ => PathBuf::from("."),
        };
        Config::parse_checked(
            &read(path)?,
            &path.display().to_string(),
            Some(base_dir),
            check,
        )
    }

    fn parse_checked(
        src: &str,
        origin: &str,
        base_dir: Option<PathBuf>,
        check: Option<WorldCheck>,
    ) -> Result<Config, ConfigError> {
        let mut config: Config = parse(src, origin)?;
        config.base_dir = base_dir;
        config.validate().map_err(|e| field_error(src, origin, e))?;
        let robot = config
            .robot_model()
            .map_err(|e| at_reference(src, origin, "robot.model", e))?;
        let Some(check) = check else {
            return Ok(config);
        };
        match check(&config, &robot) {
            Ok(()) => {}
            Err(WorldFault::World(e)) => return Err(at_reference(src, origin, "sim.world", e)),
            Err(WorldFault::Start(e)) => {
                // Blame whichever of the two the file names, the world first.
                let index = SpanIndex::new(src);
                let key = if index.value_span("sim.world").is_none()
                    && index.value_span("robot.model").is_some()
                {
                    "robot.model"
                } else {
                    "sim.world"
                };
                return Err(at_reference(src, origin, key, e));
            }
        }
        Ok(config)
    }

    /// The robot model `robot.model` names: a shipped preset, else a robot
    /// file (relative to the config file's directory).
    pub fn robot_model(&self) -> Result<RobotModel, ConfigError> {
        RobotModel::resolve_in(&self.robot.model, self.base_dir.as_deref())
    }

    /// The whole robot file `robot.model` names, the simulator's
    /// [`crate::robot::SensorPhysics`] included: for the simulator only.
    pub fn robot_file(&self) -> Result<RobotFile, ConfigError> {
        RobotFile::resolve_in(&self.robot.model, self.base_dir.as_deref())
    }
}

impl RobotModel {
    /// The learner's part of [`RobotFile::from_toml_str`].
    pub fn from_toml_str(src: &str, origin: &str) -> Result<RobotModel, ConfigError> {
        RobotFile::from_toml_str(src, origin).map(|f| f.model)
    }

    /// A shipped preset by name, or else a robot file by path (relative to
    /// the current directory).
    pub fn resolve(name_or_path: &str) -> Result<RobotModel, ConfigError> {
        RobotModel::resolve_in(name_or_path, None)
    }
}

impl Suite {
    /// Parses and validates suite text; `origin` names it in errors.
    pub fn from_toml_str(src: &str, origin: &str) -> Result<Suite, ConfigError> {
        let suite: Suite = parse(src, origin)?;
        suite.validate().map_err(|e| field_error(src, origin, e))?;
        Ok(suite)
    }

    /// A shipped suite by name, or else a suite file by path; with the
    /// directory its relative world and robot paths are taken from (the
    /// file's; `None` for a shipped suite: the current directory).
    pub fn resolve(name_or_path: &str) -> Result<(Suite, Option<PathBuf>), ConfigError> {
        let names: Vec<&str> = builtin::SUITES.iter().map(|(n, _)| *n).collect();
        match locate(
            name_or_path,
            None,
            builtin::suite(name_or_path),
            "suite",
            &names,
        )
        .map_err(|e| with_key(e, "--suite"))?
        {
            Target::Builtin(text) => Ok((
                Suite::from_toml_str(text, &format!("<shipped suite {name_or_path}>"))?,
                None,
            )),
            Target::File(path) => {
                let suite = Suite::from_toml_str(&read(&path)?, &path.display().to_string())?;
                let dir = path.parent().map(Path::to_path_buf);
                Ok((suite, dir))
            }
        }
    }
}
