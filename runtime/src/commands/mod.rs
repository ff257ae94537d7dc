//! One module per `cogmap` subcommand: its clap arguments and its body.

pub mod check_config;
pub mod eval_network;
pub mod ideal;
pub mod render;
pub mod run;
pub mod sim;
pub mod train;
pub mod worlds;
