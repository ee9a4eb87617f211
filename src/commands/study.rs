//! `aod study seeds`: the verdict over seeds ([`crate::study::seeds`]); `aod study scenes`: the
//! policies against the number of training scenes ([`crate::study::scenes`]).

use crate::cli::{GlobalArgs, ScenesArgs, SeedsArgs, Table2Args};
use crate::pipeline::table2::{Table2Options, make_cell, run_table2};
use crate::study::scenes::{ScenesOptions, run_scenes_study};
use crate::study::seeds::{SeedOptions, make_seed, run_seed_study, study_dir};
use anyhow::Result;

/// Runs `aod study seeds`.
pub fn seeds(global: &GlobalArgs, args: &SeedsArgs) -> Result<()> {
    // The run's own config: the seeds share its folder, and `--seed` only moves the first seed.
    let cfg = super::load_file(global)?;
    let first = global.seed.unwrap_or(cfg.seed);
    let dir = study_dir(&cfg, args.out.as_deref());
    if let Some(seed) = args.one {
        // One seed, as the study's child process makes it (its config is the study's).
        make_seed(&cfg, &dir, seed, args.reseed_detector, args.force, global.quiet)?;
        return Ok(());
    }
    let opts = SeedOptions {
        seeds: (0..args.seeds as u64).map(|i| first + i).collect(),
        jobs: args.jobs.unwrap_or_else(rayon::current_num_threads).max(1),
        reseed_detector: args.reseed_detector,
        out: args.out.clone(),
        force: args.force,
    };
    let o = run_seed_study(&cfg, &opts, global.quiet)?;
    print!("{}", o.summary.markdown());
    println!(
        "study seeds: {} seeds ({} made, {} kept), {:.1} s; {}",
        o.summary.seeds.len(),
        o.made,
        o.kept,
        o.seconds,
        o.dir.join("table.md").display()
    );
    Ok(())
}

/// Runs `aod study scenes`.
pub fn scenes(global: &GlobalArgs, args: &ScenesArgs) -> Result<()> {
    let cfg = super::load_file(global)?;
    let first = global.seed.unwrap_or(cfg.seed);
    let opts = ScenesOptions {
        sizes: args.sizes.clone(),
        seeds: (0..args.seeds as u64).map(|i| first + i).collect(),
        jobs: args.jobs.unwrap_or_else(rayon::current_num_threads).max(1),
        out: args.out.clone(),
        force: args.force,
    };
    let o = run_scenes_study(&cfg, &opts, global.quiet)?;
    print!("{}", o.summary.markdown());
    println!(
        "study scenes: {} sizes x {} seeds ({} made, {} kept), {:.1} s; {}",
        o.summary.sizes.len(),
        o.summary.seeds.len(),
        o.made,
        o.kept,
        o.seconds,
        o.dir.join("table.md").display()
    );
    Ok(())
}

/// Runs `aod study table2`.
pub fn table2(global: &GlobalArgs, args: &Table2Args) -> Result<()> {
    if args.cell {
        // One cell, as the study's child process makes it: its config file is the cell's.
        let cfg = super::load_file(global)?;
        make_cell(&cfg, args.seeds, args.jobs.unwrap_or_else(rayon::current_num_threads).max(1), global.quiet)?;
        println!("cell {}: done", cfg.name);
        return Ok(());
    }
    let opts = Table2Options {
        configs: if args.configs.is_empty() { vec![global.config.clone()] } else { args.configs.clone() },
        heads: args.heads.clone(),
        seeds: args.seeds,
        jobs: args.jobs.unwrap_or_else(rayon::current_num_threads).max(1),
        out: args.out.clone(),
        overrides: global.set.clone(),
        seed: global.seed,
        table_only: args.table_only,
    };
    let o = run_table2(&opts, global.quiet)?;
    print!("{}", o.table.markdown());
    let missing =
        if o.table.missing.is_empty() { String::new() } else { format!(" ({} not made)", o.table.missing.len()) };
    println!(
        "study table2: {} cells{missing} x {} seeds in {:.1} s; {}",
        o.table.cells.len(),
        o.table.seeds,
        o.seconds,
        o.dir.join("table2.md").display()
    );
    Ok(())
}
