//! What a recording holds: its topics, the JSON messages on each and their
//! JSON Schemas (MCAP schema encoding `jsonschema`, message encoding
//! `json`, which Foxglove and the `mcap` tools read).
//!
//! Times are `t_ns`, nanoseconds since the driver started (simulated time in
//! a paused-time run), exact integers so that a replayed frame is the
//! recorded one bit for bit; floats are written in serde_json's shortest
//! round-trip form and read back exactly. A non-finite reading is written
//! as `null` and read back as NaN.

use std::time::Duration;

use cogmap_robot::{Pose, SensorFrame, VelocityCmd};
use serde::{Deserialize, Serialize};

/// One topic of a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Topic {
    /// The run's description (config, command, version): the first message of every file.
    Session,
    /// Every sensor frame the driver handed out, raw (odometry as the encoders gave it).
    Frame,
    /// Every velocity command and stop that reached the driver.
    Command,
    /// Every mode the supervisor published.
    Mode,
    /// Every cause of a mode change (incoherency, modelled, aborted).
    Cause,
    /// Every modelling episode's outcome.
    Outcome,
    /// Every change of the learned partitioning.
    Map,
    /// The end of the run (its length, how it ended, what was dropped).
    End,
}

impl Topic {
    /// Every topic, in channel order.
    pub const ALL: [Topic; 8] = [
        Topic::Session,
        Topic::Frame,
        Topic::Command,
        Topic::Mode,
        Topic::Cause,
        Topic::Outcome,
        Topic::Map,
        Topic::End,
    ];

    /// The MCAP topic name.
    pub fn name(self) -> &'static str {
        match self {
            Topic::Session => "/cogmap/session",
            Topic::Frame => "/robot/frame",
            Topic::Command => "/robot/command",
            Topic::Mode => "/cogmap/mode",
            Topic::Cause => "/cogmap/mode_cause",
            Topic::Outcome => "/cogmap/modelling_outcome",
            Topic::Map => "/cogmap/map",
            Topic::End => "/cogmap/end",
        }
    }

    /// The topic of an MCAP topic name.
    pub fn of_name(name: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| t.name() == name)
    }

    /// The schema's name.
    pub fn schema_name(self) -> &'static str {
        match self {
            Topic::Session => "cogmap.Session",
            Topic::Frame => "cogmap.SensorFrame",
            Topic::Command => "cogmap.VelocityCommand",
            Topic::Mode => "cogmap.Mode",
            Topic::Cause => "cogmap.ModeCause",
            Topic::Outcome => "cogmap.ModellingOutcome",
            Topic::Map => "cogmap.Map",
            Topic::End => "cogmap.End",
        }
    }

    /// The JSON Schema of the topic's messages.
    pub fn json_schema(self) -> &'static str {
        match self {
            Topic::Session => {
                r#"{"type":"object","title":"cogmap.Session","properties":{"version":{"type":"string"},"command":{"type":"string"},"part":{"type":"integer"},"config_toml":{"type":"string"},"base_dir":{"type":["string","null"]},"explorer":{"type":"string"},"resumed":{"type":"boolean"},"started_unix_ns":{"type":"integer"}},"required":["version","command","part","config_toml"]}"#
            }
            Topic::Frame => {
                r#"{"type":"object","title":"cogmap.SensorFrame","properties":{"t_ns":{"type":"integer","description":"ns since the driver started"},"odometry":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"theta":{"type":"number"}}},"readings":{"type":"array","items":{"type":["number","null"]}},"bumps":{"type":"array","items":{"type":"boolean"}}},"required":["t_ns","odometry","readings","bumps"]}"#
            }
            Topic::Command => {
                r#"{"type":"object","title":"cogmap.VelocityCommand","properties":{"t_ns":{"type":"integer"},"v":{"type":"number","description":"m/s"},"omega":{"type":"number","description":"rad/s"},"stop":{"type":"boolean"}},"required":["t_ns","v","omega","stop"]}"#
            }
            Topic::Mode => {
                r#"{"type":"object","title":"cogmap.Mode","properties":{"t_ns":{"type":"integer"},"mode":{"type":"string","enum":["exploring","modelling-obstacle"]}},"required":["t_ns","mode"]}"#
            }
            Topic::Cause => {
                r#"{"type":"object","title":"cogmap.ModeCause","properties":{"t_ns":{"type":"integer"},"cause":{"type":"string","enum":["incoherency","obstacle-modelled","modelling-aborted"]},"at":{"type":["array","null"],"items":{"type":"number"}},"reason":{"type":["string","null"]}},"required":["t_ns","cause"]}"#
            }
            Topic::Outcome => {
                r#"{"type":"object","title":"cogmap.ModellingOutcome","properties":{"t_ns":{"type":"integer"},"outcome":{"type":"string"},"reason":{"type":["string","null"]}},"required":["t_ns","outcome"]}"#
            }
            Topic::Map => {
                r#"{"type":"object","title":"cogmap.Map","properties":{"t_ns":{"type":"integer"},"revision":{"type":"integer"},"partitions":{"type":"array","items":{"type":"object","properties":{"id":{"type":"integer"},"rect":{"type":"object","properties":{"x0":{"type":"number"},"y0":{"type":"number"},"x1":{"type":"number"},"y1":{"type":"number"}}},"label":{"type":"string","enum":["free","occupied"]},"visits":{"type":"number"}}}},"arcs":{"type":"array","items":{"type":"array","items":{"type":"integer"}}}},"required":["t_ns","revision","partitions"]}"#
            }
            Topic::End => {
                r#"{"type":"object","title":"cogmap.End","properties":{"t_ns":{"type":"integer"},"run_time_ns":{"type":"integer"},"end":{"type":"string"},"dropped":{"type":"integer"}},"required":["t_ns","run_time_ns","end"]}"#
            }
        }
    }
}

/// A duration as whole nanoseconds (saturating).
pub fn nanos(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

/// The odometry pose of a frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseMsg {
    /// Metres.
    pub x: f64,
    /// Metres.
    pub y: f64,
    /// Radians.
    pub theta: f64,
}

/// `/robot/frame`: a [`SensorFrame`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameMsg {
    /// The frame's time, ns since the driver started.
    pub t_ns: u64,
    /// Encoder odometry.
    pub odometry: PoseMsg,
    /// Raw readings (`null`: not finite).
    pub readings: Vec<Option<f64>>,
    /// Bump flags.
    pub bumps: Vec<bool>,
}

impl From<&SensorFrame> for FrameMsg {
    fn from(f: &SensorFrame) -> Self {
        FrameMsg {
            t_ns: nanos(f.t),
            odometry: PoseMsg {
                x: f.odometry.x,
                y: f.odometry.y,
                theta: f.odometry.theta,
            },
            readings: f
                .readings
                .iter()
                .map(|r| r.is_finite().then_some(*r))
                .collect(),
            bumps: f.bumps.clone(),
        }
    }
}

impl From<FrameMsg> for SensorFrame {
    fn from(m: FrameMsg) -> Self {
        SensorFrame {
            t: Duration::from_nanos(m.t_ns),
            odometry: Pose {
                x: m.odometry.x,
                y: m.odometry.y,
                theta: m.odometry.theta,
            },
            readings: m
                .readings
                .into_iter()
                .map(|r| r.unwrap_or(f64::NAN))
                .collect(),
            bumps: m.bumps,
        }
    }
}

/// `/robot/command`: a velocity command or a stop that reached the driver.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommandMsg {
    /// When it reached the driver, ns since the driver started.
    pub t_ns: u64,
    /// Forward speed, m/s.
    pub v: f64,
    /// Turn rate, rad/s.
    pub omega: f64,
    /// A stop (`RobotDriver::stop`) rather than a command.
    pub stop: bool,
}

impl CommandMsg {
    /// A command (or a stop) at `t`.
    pub fn new(t: Duration, cmd: VelocityCmd, stop: bool) -> Self {
        CommandMsg {
            t_ns: nanos(t),
            v: cmd.v,
            omega: cmd.omega,
            stop,
        }
    }
}

/// `/cogmap/mode`: the mode the supervisor published.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModeMsg {
    /// ns since the start.
    pub t_ns: u64,
    /// `exploring` or `modelling-obstacle`.
    pub mode: String,
}

/// `/cogmap/mode_cause`: why the mode changes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CauseMsg {
    /// ns since the start.
    pub t_ns: u64,
    /// `incoherency`, `obstacle-modelled` or `modelling-aborted`.
    pub cause: String,
    /// Where the incoherency was seen (odometry frame, metres).
    pub at: Option<[f64; 2]>,
    /// Why modelling was aborted.
    pub reason: Option<String>,
}

/// `/cogmap/modelling_outcome`: how a modelling episode ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutcomeMsg {
    /// ns since the start.
    pub t_ns: u64,
    /// The outcome's stable name (`modelled`, `lost-contact`, …).
    pub outcome: String,
    /// Boundary-follow's explanation of an abort.
    pub reason: Option<String>,
}

/// `/cogmap/session`: what the run was; the first message of every file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionMsg {
    /// cogmap's version.
    pub version: String,
    /// `sim` or `run`.
    pub command: String,
    /// Which file of a rotated recording (0 = `FILE.mcap`, k = `FILE.k.mcap`).
    pub part: u32,
    /// The effective configuration (command-line overrides applied), TOML.
    pub config_toml: String,
    /// The directory its relative robot and world paths resolve against.
    pub base_dir: Option<String>,
    /// The exploration strategy, by its `--explorer` name (`active`, `random`, …).
    pub explorer: String,
    /// Whether the run resumed a persisted map (a replay always starts empty).
    pub resumed: bool,
    /// Wall-clock start, ns since the Unix epoch.
    pub started_unix_ns: u64,
}

/// `/cogmap/end`: the run ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EndMsg {
    /// ns since the start.
    pub t_ns: u64,
    /// The run's length (the supervisor's run time), ns.
    pub run_time_ns: u64,
    /// How it ended (`shutdown`, `escalated`, …).
    pub end: String,
    /// Messages dropped so far because the recorder's queue was full.
    pub dropped: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_round_trip_exactly_through_json() {
        let frame = SensorFrame {
            t: Duration::from_nanos(123_456_789_012),
            odometry: Pose {
                x: 0.1 + 0.2,
                y: -1.0 / 3.0,
                theta: std::f64::consts::PI * 0.999_999_999_7,
            },
            readings: vec![1023.0, 0.000_123_456_789_123_45, 17.3, f64::INFINITY],
            bumps: vec![true, false],
        };
        let json = serde_json::to_vec(&FrameMsg::from(&frame)).expect("encodes");
        let back: SensorFrame = serde_json::from_slice::<FrameMsg>(&json)
            .expect("decodes")
            .into();
        assert_eq!(back.t, frame.t);
        assert_eq!(back.odometry, frame.odometry);
        assert_eq!(back.readings[..3], frame.readings[..3]);
        assert!(back.readings[3].is_nan());
        assert_eq!(back.bumps, frame.bumps);
    }

    #[test]
    fn every_schema_is_json_and_topics_are_unique() {
        for t in Topic::ALL {
            let v: serde_json::Value = serde_json::from_str(t.json_schema()).expect("schema");
            assert_eq!(v["title"], t.schema_name());
            assert_eq!(Topic::of_name(t.name()), Some(t));
        }
    }
}
