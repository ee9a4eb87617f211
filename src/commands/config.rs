//! `aod config show`: the effective config (the file, `--set`, `--seed`) as JSON.

use crate::cli::{ConfigShowArgs, GlobalArgs};
use anyhow::{Context, Result};

/// Runs `aod config show`.
pub fn show(global: &GlobalArgs, args: &ConfigShowArgs) -> Result<()> {
    let cfg = super::load_config(global)?;
    let text = serde_json::to_string_pretty(&cfg).context("the config as JSON")? + "\n";
    if let Some(out) = &args.out {
        crate::outputs::claim_output_file(out, args.force)?;
        crate::fsutil::write_atomic(out, text.as_bytes())?;
    }
    print!("{text}");
    if let Some(out) = &args.out {
        eprintln!("config show: {} ({} --set); {}", global.config.display(), global.set.len(), out.display());
    }
    Ok(())
}
