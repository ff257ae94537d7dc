//! The mode machine (docs/architecture.md §4): `Exploring --incoherency--> ModellingObstacle
//! --ObstacleModelled | ModellingAborted--> Exploring`.
//!
//! [`ModeMachine`] is the pure transition function; the supervisor owns one,
//! publishes the mode on a `watch` channel and logs every transition at info
//! with its cause. map-update sends the [`ModeCause`]s: `Incoherency` when
//! readings show an obstacle the map does not explain, and
//! `ObstacleModelled` / `ModellingAborted` when boundary-follow's outcome
//! arrives (or when an episode overruns its budget).

use cogmap_actors::msg::{Mode, ModeCause};

/// A change of mode and why.
#[derive(Debug, Clone, PartialEq)]
pub struct Transition {
    /// The mode left.
    pub from: Mode,
    /// The mode entered.
    pub to: Mode,
    /// What caused it.
    pub cause: ModeCause,
}

/// The current mode and its transition rule.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModeMachine {
    mode: Mode,
}

impl Default for ModeMachine {
    fn default() -> Self {
        ModeMachine {
            mode: Mode::Exploring,
        }
    }
}

impl ModeMachine {
    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Applies a cause; returns the transition, or `None` when the cause does
    /// not apply in the current mode (an incoherency while already modelling,
    /// a modelling result while exploring), which leaves the mode unchanged.
    pub fn apply(&mut self, cause: ModeCause) -> Option<Transition> {
        let to = match (self.mode, &cause) {
            (Mode::Exploring, ModeCause::Incoherency { .. }) => Mode::ModellingObstacle,
            (
                Mode::ModellingObstacle,
                ModeCause::ObstacleModelled | ModeCause::ModellingAborted { .. },
            ) => Mode::Exploring,
            _ => return None,
        };
        let from = std::mem::replace(&mut self.mode, to);
        Some(Transition { from, to, cause })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follows_the_design_cycle_and_ignores_inapplicable_causes() {
        let mut m = ModeMachine::default();
        assert_eq!(m.mode(), Mode::Exploring);
        assert_eq!(m.apply(ModeCause::ObstacleModelled), None);
        let t = m
            .apply(ModeCause::Incoherency { at: (0.0, 0.0) })
            .expect("a transition");
        assert_eq!((t.from, t.to), (Mode::Exploring, Mode::ModellingObstacle));
        assert_eq!(m.apply(ModeCause::Incoherency { at: (0.0, 0.0) }), None);
        let t = m
            .apply(ModeCause::ModellingAborted {
                reason: "lost the wall".into(),
            })
            .expect("a transition");
        assert_eq!(t.to, Mode::Exploring);
        m.apply(ModeCause::Incoherency { at: (0.0, 0.0) });
        assert_eq!(
            m.apply(ModeCause::ObstacleModelled).map(|t| t.to),
            Some(Mode::Exploring)
        );
    }
}
