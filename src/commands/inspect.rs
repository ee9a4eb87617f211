//! `aod dataset inspect`: load a dataset with full validation and print its statistics
//! (tables, or JSON with `--json`), optionally also writing the JSON to a file.

use crate::cli::{GlobalArgs, InspectArgs};
use crate::dataset::Dataset;
use crate::dataset::split::{SplitList, require_scenarios};
use crate::dataset::stats::{DatasetStats, dataset_stats};
use anyhow::{Context, Result};
use serde::Serialize;

/// The JSON report: the dataset folder plus its statistics.
#[derive(Serialize)]
struct Report<'a> {
    dataset: String,
    #[serde(flatten)]
    stats: &'a DatasetStats,
}

/// Runs `aod dataset inspect`.
pub fn run(global: &GlobalArgs, args: &InspectArgs) -> Result<()> {
    // The config is only needed for its `dataset.dir`: with a DIR, no config file is read.
    let dir = match &args.dir {
        Some(dir) => dir.clone(),
        None => super::load_config(global)?.dataset.dir,
    };
    if let Some(out) = &args.out {
        crate::outputs::claim_output_file(out, args.force)?;
    }
    let pb = crate::progress::bar(0, "decoding", global.quiet);
    let ds = Dataset::load_with_progress(&dir, &pb).with_context(|| format!("invalid dataset {}", dir.display()))?;
    let mut stats = dataset_stats(&ds);
    stats.measure_luma(&ds)?;
    // Valid, but the stages that need a split will refuse it: say so now.
    for (list, needed_by) in [
        (SplitList::Train, "the detector, the experts and the policies learn"),
        (SplitList::Test, "the evaluation and every test figure are measured"),
    ] {
        if let Err(e) = require_scenarios(&ds.split, &dir, &[list], needed_by) {
            eprintln!("warning: {e}");
        }
    }
    let report = Report { dataset: dir.display().to_string(), stats: &stats };
    let summary = format!(
        "{}: {} scenarios, {} images, {} instances; valid",
        dir.display(),
        stats.n_scenarios,
        stats.n_images,
        stats.n_instances
    );
    if args.json {
        let text = serde_json::to_string_pretty(&report).context("serialising statistics")?;
        println!("{text}");
    } else if !global.quiet {
        println!("dataset    {}", dir.display());
        println!("{}", stats.tables());
    }
    if let Some(out) = &args.out {
        crate::fsutil::write_json_atomic(out, &report)
            .with_context(|| format!("writing statistics to {}", out.display()))?;
        if !global.quiet {
            // Keep stdout pure JSON under --json.
            if args.json {
                eprintln!("statistics written to {}", out.display());
            } else {
                println!("statistics written to {}", out.display());
            }
        }
    }
    if args.json {
        eprintln!("{summary}");
    } else {
        println!("{summary}");
    }
    Ok(())
}
