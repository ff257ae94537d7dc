//! The map-update actor: owns the partitioning P, inserts modelled obstacles, detects incoherency, persists the map (paper §III-C).
