//! Trained sensor-interpretation networks shipped with cogmap, compiled in.
