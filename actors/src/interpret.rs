//! The interpretation core used while an obstacle is modelled (paper
//! §III-A): the neural network run over the whole local grid for every
//! [`SensorFrame`], integrated over time in log-odds and registered by
//! odometry ([`LocalGridBuilder`]).
//!
//! **Why there is no separate interpret actor.** The paper's loop has
//! interpretation as a step of its own, but its only consumer is boundary-follow, which needs
//! the grid integrated with *exactly* the frame it is deciding on. A
//! separate task would add a channel, a copy of a grid per frame and a race
//! between "grid of frame k" and "frame k+1"; so [`Interpreter`] is a pure
//! core owned by the boundary-follow actor
//! ([`crate::boundary_follow::run`]), fed the same frames in the same task.

use cogmap_config::RobotModel;

use crate::msg::SensorFrame;
use crate::neural::encoding::{GridError, GridLayout};
use crate::neural::file::{NetworkFileError, TrainedNetwork};
use crate::neural::grid::{LocalGridBuilder, OccupancyGrid};

/// Why an interpreter could not be built or fed.
#[derive(Debug, thiserror::Error)]
pub enum InterpretError {
    /// The robot model has no usable local grid, or a frame does not fit it.
    #[error("local grid: {0}")]
    Grid(#[from] GridError),
    /// No network was shipped for this robot model.
    #[error("no shipped network for robot `{0}`")]
    NoShippedNetwork(String),
    /// The network file is unusable (corrupt, other version, other robot).
    #[error("network: {0}")]
    Network(#[from] NetworkFileError),
}

/// The pure interpretation core: one network, one integrated grid.
#[derive(Debug, Clone)]
pub struct Interpreter {
    /// The network precomputed for the layout plus the registered grid.
    builder: LocalGridBuilder,
}

impl Interpreter {
    /// An interpreter for `model` with the given trained network, clamping
    /// log-odds at ±`l_max` (the `[neural]` section's `l_max`).
    pub fn new(
        model: &RobotModel,
        network: &TrainedNetwork,
        l_max: f64,
    ) -> Result<Interpreter, InterpretError> {
        let layout = GridLayout::new(model)?;
        Ok(Interpreter {
            builder: LocalGridBuilder::new(network, &layout, l_max),
        })
    }

    /// An interpreter with the network shipped for `model` (tests, the
    /// default configuration).
    pub fn shipped(model: &RobotModel, l_max: f64) -> Result<Interpreter, InterpretError> {
        let text = cogmap_config::networks::shipped(&model.name)
            .ok_or_else(|| InterpretError::NoShippedNetwork(model.name.clone()))?;
        let network = TrainedNetwork::from_json(text, &model.name)?;
        Interpreter::new(model, &network, l_max)
    }

    /// Interprets one frame's raw range readings at its odometry pose and
    /// integrates them; returns the integrated grid.
    pub fn on_frame(&mut self, frame: &SensorFrame) -> Result<&OccupancyGrid, InterpretError> {
        self.builder.observe(frame.odometry, &frame.readings)?;
        Ok(self.builder.grid())
    }

    /// The integrated grid so far.
    pub fn grid(&self) -> &OccupancyGrid {
        self.builder.grid()
    }

    /// Forgets the integrated grid: a new boundary starts.
    pub fn reset(&mut self) {
        self.builder.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cogmap_config::Pose;
    use std::time::Duration;

    fn khepera() -> RobotModel {
        RobotModel::resolve("khepera").expect("preset")
    }

    /// A Khepera frame at `(x, 0.2)` heading +x with `readings`.
    fn frame(x: f64, readings: Vec<f64>) -> SensorFrame {
        SensorFrame {
            t: Duration::ZERO,
            odometry: Pose {
                x,
                y: 0.2,
                theta: 0.0,
            },
            readings,
            bumps: vec![false; 2],
        }
    }

    /// The two forward IR sensors (2, 3: heading 0°) and the right-front one
    /// (4: −45°) read contact (IR counts: high = near), the others nothing.
    fn front_contact(model: &RobotModel) -> Vec<f64> {
        let max = model.ir.max_value;
        vec![0.0, 0.0, max, max, max, 0.0, 0.0, 0.0]
    }

    #[test]
    fn integrates_frames_at_their_odometry_pose_and_resets() {
        let model = khepera();
        let mut interpreter = Interpreter::shipped(&model, 4.6).expect("shipped network");
        assert_eq!(interpreter.grid().pose(), None);
        let readings = front_contact(&model);
        let once = interpreter
            .on_frame(&frame(0.3, readings.clone()))
            .expect("frame fits")
            .probability_at(0.34, 0.2);
        let twice = interpreter
            .on_frame(&frame(0.3, readings))
            .expect("frame fits")
            .probability_at(0.34, 0.2);
        assert_eq!(interpreter.grid().pose().map(|p| p.x), Some(0.3));
        // Right in front of a front sensor that reads contact: evidence of
        // occupancy, which a second identical frame strengthens (Bayes).
        assert!(once > 0.5, "P = {once}");
        assert!(twice > once, "P = {twice} after {once}");
        interpreter.reset();
        assert_eq!(interpreter.grid().pose(), None);
        assert_eq!(interpreter.grid().probability_at(0.34, 0.2), 0.5);
    }

    #[test]
    fn refuses_frames_that_do_not_fit_and_robots_without_a_network() {
        let model = khepera();
        let mut interpreter = Interpreter::shipped(&model, 4.6).expect("shipped network");
        let err = interpreter
            .on_frame(&frame(0.3, vec![0.0; 7]))
            .expect_err("7 readings for 8 sensors");
        assert!(matches!(
            err,
            InterpretError::Grid(GridError::ReadingCount {
                expected: 8,
                found: 7
            })
        ));
        let mut nameless = model.clone();
        nameless.name = "no-such-robot".into();
        assert!(matches!(
            Interpreter::shipped(&nameless, 4.6),
            Err(InterpretError::NoShippedNetwork(name)) if name == "no-such-robot"
        ));
    }
}
