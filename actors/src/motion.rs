//! The reactive motion module: executes goals, avoids what the map does not model, wanders.
