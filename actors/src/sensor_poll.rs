//! The sensor-poll actor: polls the driver at the configured rate and broadcasts `SensorFrame`s.
