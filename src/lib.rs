//! `aod`: active object detection from a UAV, after "Active Object Detection for UAV Remote
//! Sensing via Behavior Cloning and Enhanced Q-Network with Shallow Features".
//!
//! The library holds every stage; the `aod` binary is a thin shell over [`run`].

// Layered bottom to top: a module uses only the modules listed before it (the
// `layering` test checks it). The CLI comes last: nothing below `commands` knows it.

// Plumbing: run-folder layout, files, what may be overwritten and locks, seeds, progress, logging, tables, the training-run helpers.
pub mod artifacts;
pub mod fsutil;
pub mod logging;
pub mod outputs;
pub mod progress;
pub mod seeds;
pub mod table;
pub mod training;

// What a trained artifact was made from (weights digests use the training helpers).
pub mod provenance;

// The view space and the compute device.
pub mod backend;
pub mod grid;

// Worlds (a preset names one) and metrics (the environment's is one), below the config.
pub mod world;

pub mod metrics;
pub mod stats;

pub mod config;

// Images, datasets, the mAP matrix.
pub mod render;

pub mod dataset;

pub mod matrix;

// The detector, planning, the cache and its environments, the policy.
pub mod detector;

pub mod planning;

pub mod cache;

pub mod policy;

// Recording, the protocol, training, studies, the report, `aod run`.
pub mod record;

pub mod eval;

pub mod train;

pub mod study;

pub mod report;

pub mod pipeline;

// The command line.
pub mod cli;

pub mod commands;

use cli::{Cli, Command, ConfigCommand, DatasetCommand, StudyCommand};

/// Runs one parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    let global = &cli.global;
    match &cli.command {
        Command::Dataset(d) => match &d.command {
            DatasetCommand::Generate(args) => commands::generate::run(global, args),
            DatasetCommand::Import(args) => commands::import::run(global, args),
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
        Command::Study(s) => match &s.command {
            StudyCommand::Seeds(args) => commands::study::seeds(global, args),
            StudyCommand::Scenes(args) => commands::study::scenes(global, args),
            StudyCommand::Table2(args) => commands::study::table2(global, args),
        },
        Command::Config(c) => match &c.command {
            ConfigCommand::Show(args) => commands::config::show(global, args),
        },
        Command::Run(args) => commands::run::run(global, args),
        Command::Completions(args) => commands::completions::run(args),
    }
}
