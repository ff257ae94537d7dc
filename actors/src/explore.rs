//! The explore actor: counter-based target selection, planning and exhaustive exploration of the target (paper §III-D, §III-E).
