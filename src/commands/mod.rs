//! One file per subcommand: load the config and inputs, call a stage, write its outputs.

pub mod ablate;
pub mod astar;
pub mod cache;
pub mod detect;
pub mod eval;
pub mod generate;
pub mod inspect;
pub mod map;
pub mod preview;
pub mod report;
pub mod run;
pub mod train;
