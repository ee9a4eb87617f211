//! `aod dataset preview`: draw one scenario's views with their ground-truth boxes on one
//! PNG contact sheet and print the class colour legend.

use crate::cli::{GlobalArgs, PreviewArgs};
use crate::config::ExperimentConfig;
use crate::dataset::Dataset;
use crate::dataset::preview::{class_colour, contact_sheet, encode_png};
use crate::dataset::stats::OCCLUDED_BELOW;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};

/// `<runs_dir>/<name>/preview/<scenario>.png`, refusing scenario names that are not plain file names.
fn default_out(cfg: &ExperimentConfig, scenario: &str) -> Result<PathBuf> {
    let file = format!("{scenario}.png");
    if Path::new(&file).file_name() != Some(file.as_ref()) || scenario.is_empty() {
        bail!("scenario name `{scenario}` cannot be used as a file name; pass --out");
    }
    Ok(cfg.run().preview(scenario))
}

/// Runs `aod dataset preview`.
pub fn run(global: &GlobalArgs, args: &PreviewArgs) -> Result<()> {
    // Read the config only for what the command line leaves open.
    let (dir, out) = match (&args.dir, &args.out) {
        (Some(dir), Some(out)) => (dir.clone(), out.clone()),
        (dir, out) => {
            let cfg = super::load_config(global)?;
            let out = match out {
                Some(out) => out.clone(),
                None => {
                    // The default lies in the run folder: made (or checked) as one.
                    crate::outputs::prepare_run_dir(&cfg.run(), "aod dataset preview", args.force)?;
                    default_out(&cfg, &args.scenario)?
                }
            };
            (dir.clone().unwrap_or(cfg.dataset.dir), out)
        }
    };
    crate::outputs::claim_output_file(&out, args.force)?;
    let ds = Dataset::load(&dir).with_context(|| format!("invalid dataset {}", dir.display()))?;
    let Some(scenario) = ds.scenario(&args.scenario) else {
        let names: Vec<&str> = ds.scenarios.iter().map(|s| s.name.as_str()).collect();
        bail!("no scenario `{}` in {}; available: {}", args.scenario, dir.display(), names.join(", "));
    };
    let sheet = contact_sheet(&ds, scenario)
        .with_context(|| format!("drawing scenario {} of {}", scenario.name, dir.display()))?;
    let png = encode_png(&sheet)?;
    crate::fsutil::write_atomic(&out, &png)?;
    println!(
        "{}: scenario {}, {} views, {}x{} px",
        out.display(),
        scenario.name,
        scenario.images.len(),
        sheet.width(),
        sheet.height()
    );
    if !global.quiet {
        println!("columns: longitude; rows: distance blocks (nearest on top), latitude inside a block (lowest first)");
        for (class, category) in ds.categories.iter().enumerate() {
            println!("  {}: {}", category.name, class_colour(class).0);
        }
        println!("  dashed: visibility < {OCCLUDED_BELOW}");
    }
    Ok(())
}
