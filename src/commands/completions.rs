//! `aod completions SHELL`: the shell's completion script for `aod`, from clap's definitions.

use crate::cli::{Cli, CompletionsArgs};
use anyhow::Result;
use clap::CommandFactory;

/// Writes the completion script of `args.shell` to stdout, or to `--out`.
pub fn run(args: &CompletionsArgs) -> Result<()> {
    let mut script = Vec::new();
    clap_complete::generate(args.shell, &mut Cli::command(), "aod", &mut script);
    match &args.out {
        Some(out) => {
            crate::outputs::claim_output_file(out, args.force)?;
            crate::fsutil::write_atomic(out, &script)?;
            eprintln!("completions: {} for aod; {}", args.shell, out.display());
        }
        None => {
            use std::io::Write as _;
            std::io::stdout().write_all(&script)?;
        }
    }
    Ok(())
}
