//! Sections of the configuration owned by one subsystem each.

pub mod explore;
pub mod map;
pub mod motion;
pub mod neural;
pub mod view;
