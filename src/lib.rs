//! `aod`: active object detection from a UAV, after "Active Object Detection for UAV Remote
//! Sensing via Behavior Cloning and Enhanced Q-Network with Shallow Features".
//!
//! The library holds every stage; the `aod` binary is a thin shell over [`run`].

pub mod backend;
pub mod cache;
pub mod cli;
pub mod commands;
pub mod config;
pub mod dataset;
pub mod detector;
pub mod eval;
pub mod fsutil;
pub mod grid;
pub mod logging;
pub mod metrics;
pub mod planning;
pub mod policy;
pub mod progress;
pub mod record;
pub mod render;
pub mod report;
pub mod train;
pub mod training;
pub mod world;

use cli::{Cli, Command, DatasetCommand};

/// Runs one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    let global = &cli.global;
    match &cli.command {
        Command::Dataset(d) => match &d.command {
            DatasetCommand::Generate(args) => commands::generate::run(global, args),
            DatasetCommand::Inspect(args) => commands::inspect::run(global, args),
            DatasetCommand::Preview(args) => commands::preview::run(global, args),
        },
        Command::Map(args) => commands::map::run(global, args),
        Command::Train(args) => commands::train::run(global, args),
        Command::Detect(args) => commands::detect::run(global, args),
        Command::Cache(args) => commands::cache::run(global, args),
        Command::AstarExperts(args) => commands::astar::run(global, args),
        Command::Eval(args) => commands::eval::run(global, args),
        Command::Ablate(args) => commands::ablate::run(global, args),
        Command::Report(args) => commands::report::run(global, args),
        Command::Run(args) => commands::run::run(global, args),
    }
}
