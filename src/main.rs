//! The `aod` binary: parse the command line, run the command, map errors to exit codes.

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = aod::cli::Cli::parse();
    aod::logging::init(cli.global.verbose, cli.global.quiet);
    match aod::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err:#}");
            ExitCode::FAILURE
        }
    }
}
