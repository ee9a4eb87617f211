//! `aod report`: one markdown file, `report/report.md`, that sets a run's results beside the
//! paper's (Tables II to VI), with PNG figures under `report/figures/`: the mAP per step of every
//! policy (Fig. 8), the mAP matrix M of a test scenario or two (Section III-D), a few
//! episodes as image strips (Fig. 9), the seed study's intervals and the RL stages' training
//! curves (ours; the paper has neither).
//!
//! Reads `eval/results.json` and `cache/map_matrix.json` (required), `eval/episodes.json`,
//! `ablate/<study>/table.json`, `seeds/summary.json` and `policy-{dqn,dccl}/train_log.csv` with
//! their `metrics.json` (optional: the report says which command makes a missing one).
//! Every file is written atomically; the same inputs give the same bytes.

pub mod curves;
pub mod detector;
pub mod heatmap;
pub mod markdown;
pub mod paper;
pub mod plot;
pub mod scalars;
pub mod scenes;
pub mod seed_study;
pub mod strips;
pub mod training;

use crate::artifacts::{MAKE_CACHE, MAKE_EVAL, RunDir, STUDIES};
use crate::eval::EvalResults;
use crate::matrix::MapMatrix;
use crate::record::EpisodeLog;
use crate::study::StudyTable;
use crate::study::seeds::MAKE_SEEDS;
use crate::study::summary::SeedSummary;
use anyhow::{Context, Result, bail};
use std::fmt::Write;
use std::path::{Path, PathBuf};

pub use crate::artifacts::{FIGURES_DIR, REPORT_FILE};
/// Scenarios whose matrix is drawn.
pub const MATRIX_SCENARIOS: usize = 2;

/// What [`write_report`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportSummary {
    /// The markdown file.
    pub markdown: PathBuf,
    /// The figures, in the order the report shows them.
    pub figures: Vec<PathBuf>,
}

impl ReportSummary {
    /// The one-line summary `aod report` prints.
    pub fn line(&self) -> String {
        format!("report: {} figures; {}", self.figures.len(), self.markdown.display())
    }
}

/// The seed study's figure.
pub const SEED_FIGURE: &str = "seed_intervals.png";
/// The RL stages' training curves.
pub const TRAINING_FIGURE: &str = "training_curves.png";
/// Every stage's logged losses, Q-values, epsilon and accuracy.
pub const SCALARS_FIGURE: &str = "training_scalars.png";
/// The detector's AP per class, distance and latitude.
pub const DETECTOR_FIGURE: &str = "detector_ap.png";
/// Test images with the detector's boxes beside the ground truth.
pub const PREDICTIONS_FIGURE: &str = "predictions.png";
/// The scenes study's figure.
pub const SCENES_FIGURE: &str = "scenes.png";

/// The optional inputs of our own sections (the paper has neither).
struct Extra<'a> {
    /// The run's detector head (`detector/config.json`; FCOS without one).
    head: crate::config::DetectorHead,
    /// `../table2/table2.md` beside the run folder (`aod study table2`), as written.
    table2: Option<&'a str>,
    /// `seeds/summary.json`.
    seeds: Option<&'a SeedSummary>,
    /// `scenes/summary.json`.
    scenes: Option<&'a crate::study::scenes::ScenesSummary>,
    /// The RL stages' training logs that exist.
    curves: &'a [training::TrainingCurve],
    /// Whether the scalars figure was drawn.
    scalars: bool,
    /// Whether the detector's figure was drawn.
    detector: bool,
    /// Whether the predictions mosaic was drawn.
    predictions: bool,
}

/// A figure of the report and its caption.
struct Figure {
    file: String,
    alt: String,
    caption: String,
}

/// A file name made of `stem` with anything but letters, digits, `-` and `_` replaced.
fn file_stem(stem: &str) -> String {
    stem.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' { c } else { '_' }).collect()
}

/// The scenarios whose matrix the report draws: the split's first test scenarios present in
/// the matrix, else the matrix's first scenarios.
pub fn matrix_scenarios(matrix: &MapMatrix) -> Vec<String> {
    let test: Vec<String> = matrix
        .split
        .iter()
        .flat_map(|s| s.test.iter())
        .filter(|n| matrix.scenarios.contains_key(*n))
        .take(MATRIX_SCENARIOS)
        .cloned()
        .collect();
    if !test.is_empty() {
        return test;
    }
    matrix.scenarios.keys().take(MATRIX_SCENARIOS).cloned().collect()
}

/// `aod study table2`'s markdown, relative to the folder of the run folders.
pub const TABLE2_FILE: &str = "table2/table2.md";

/// The head of the run's detector, from `detector/config.json` (the config it was trained
/// with); FCOS when the run has no detector folder (a report of copied eval results).
fn detector_head(layout: &RunDir) -> Result<crate::config::DetectorHead> {
    let path = layout.detector().config();
    if !path.exists() {
        return Ok(crate::config::DetectorHead::Fcos);
    }
    Ok(crate::config::ExperimentConfig::load(&path)?.detector.head)
}

/// Writes the report of `run` into `out` (normally `run/report`). Errors name the missing or
/// invalid input file and the command that makes it (`results.json`: `aod eval`;
/// `map_matrix.json`: `aod cache`).
pub fn write_report(run: &Path, out: &Path, force: bool, quiet: bool) -> Result<ReportSummary> {
    plot::register_fonts()?;
    // Inputs: all read and checked before anything is written.
    let layout = RunDir::new(run);
    let results = EvalResults::load(&layout.eval().results())?;
    let matrix_path = layout.cache().matrix();
    if !matrix_path.exists() {
        bail!("{} is missing: run `{MAKE_CACHE}` to make it", matrix_path.display());
    }
    // The cache's matrix as the cache recorded it (an edited value is refused).
    let cache_dir = layout.cache().dir;
    crate::cache::CacheHeader::read(&cache_dir)?.verify_file(&cache_dir, crate::artifacts::MAP_MATRIX_FILE)?;
    let matrix = MapMatrix::load(&matrix_path)
        .with_context(|| format!("{} is invalid: make it again with `{MAKE_CACHE}`", matrix_path.display()))?;
    let episodes_path = layout.eval().episodes();
    let log: Option<EpisodeLog> = if episodes_path.exists() {
        Some(
            crate::fsutil::read_json_file(&episodes_path)
                .with_context(|| format!("{} is invalid: make it again with `{MAKE_EVAL}`", episodes_path.display()))?,
        )
    } else {
        None
    };
    let mut ablations = Vec::new();
    for study in STUDIES {
        let rel = format!("ablate/{study}/table.json");
        let table = StudyTable::load(&layout.study(study).table(), study)?;
        ablations.push((study, rel, table));
    }
    let seeds = seed_study::load_summary(&layout)?;
    let scenes = scenes::load_summary(&layout)?;
    let curves = training::load_curves(&layout)?;
    let scalar_panels = scalars::load_panels(&layout)?;
    let detector_bars = detector::load_bars(&layout)?;
    let head = detector_head(&layout)?;
    let table2_path = run.parent().unwrap_or(Path::new(".")).join(TABLE2_FILE);
    let table2 = match std::fs::read_to_string(&table2_path) {
        Ok(t) => Some(t),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => bail!("reading {}: {e}", table2_path.display()),
    };

    // What is at `out` is checked (`force` replaces what is not a report aod made).
    let _lock = crate::outputs::begin_output_dir(out, crate::outputs::Kind::Report, "aod report", &layout, force)?;
    let fig_dir = out.join(FIGURES_DIR);
    let scenarios = matrix_scenarios(&matrix);
    let policy = log.as_ref().and_then(strips::pick_policy).map(str::to_string);
    let n_figures = 1
        + scenarios.len()
        + usize::from(policy.is_some())
        + usize::from(seeds.is_some())
        + usize::from(scenes.is_some())
        + usize::from(!curves.is_empty())
        + usize::from(!scalar_panels.is_empty())
        + usize::from(detector_bars.is_some())
        + usize::from(log.as_ref().is_some_and(|l| !l.episodes.is_empty()));
    let pb = crate::progress::bar(n_figures as u64, "report", quiet);
    // In the order the report shows them.
    let mut figures: Vec<Figure> = Vec::new();

    // The seed study: intervals over seeds and the probabilities of improvement.
    if let Some(s) = &seeds {
        pb.set_message("seeds");
        let file = SEED_FIGURE.to_string();
        seed_study::draw_seed_intervals(s, &fig_dir.join(&file))?;
        figures.push(Figure {
            file,
            alt: "test mAP@0.5 over seeds with 95% intervals, and P(X > Y) of the compared pairs".into(),
            caption: format!(
                "Top: each policy's test mAP@0.5 over the {} seeds of `{}`: the dot is the mean, the bar its \
                 95% stratified-bootstrap interval ({} resamples), the crosses under it the seeds one by one. \
                 Bottom (where pairs were compared): the probability of improvement P(X > Y) of each pair and \
                 its 95% interval, the dashed line at 1/2; a bar wholly on one side is an ordering and takes \
                 the winner's colour, a grey one is not resolved.",
                s.seeds.len(),
                seed_study::SUMMARY_FILE,
                s.resamples
            ),
        });
        pb.inc(1);
    }

    // The scenes study: perception gain and BC's accuracy against the number of training scenes.
    if let Some(s) = &scenes {
        pb.set_message("scenes");
        let file = SCENES_FIGURE.to_string();
        scenes::draw_scenes(s, &fig_dir.join(&file))?;
        figures.push(Figure {
            file,
            alt: "perception gain and behaviour cloning's expert accuracy against the number of training scenes".into(),
            caption: format!(
                "Left: each learned policy's perception gain (its test mAP@0.5 less the strongest blind \
                 control's) against the number of training scenes, the mean over the {} seeds of `{}` with its \
                 95% bootstrap interval, the dashed line at 0. Right: behaviour cloning's expert-action accuracy \
                 on the training and the test scenarios' experts, likewise. Budget: {}.",
                s.seeds.len(),
                scenes::SUMMARY_FILE,
                s.budget
            ),
        });
        pb.inc(1);
    }

    // Fig. 8: mAP per step.
    pb.set_message("curves");
    let file = "map_per_step.png".to_string();
    curves::draw_map_per_step(&results, &fig_dir.join(&file))?;
    figures.push(Figure {
        file,
        alt: "mAP@0.5 per step of every policy".into(),
        caption: format!(
            "mAP@0.5 of the {} set's current images after t = 0..{} steps, one line per policy \
             (legend: the policy and its final mAP). At t = 0 every policy sees the start images, so the \
             lines meet; a policy that stopped keeps its last image. The paper's Fig. 8.",
            results.split, results.max_steps
        ),
    });
    pb.inc(1);

    // The RL stages' validation and test curves, with the chosen checkpoints.
    if !curves.is_empty() {
        pb.set_message("training curves");
        let file = TRAINING_FIGURE.to_string();
        training::draw_training_curves(&curves, &fig_dir.join(&file))?;
        let names: Vec<&str> = curves.iter().map(|c| c.policy).collect();
        figures.push(Figure {
            file,
            alt: format!("validation and test mAP@0.5 per checkpoint of {}", names.join(" and ")),
            caption: format!(
                "mAP@0.5 of the set of final images at every evaluation of {}, one panel per policy, against \
                 its update (dqn) or step (dccl): on the val scenarios (solid, dots; the start at 0 included) \
                 and on the test scenarios (dashed, triangles). The ring and the dashed vertical line mark the \
                 checkpoint the stage kept (`metrics.json`).",
                names.iter().map(|n| format!("`{n}`")).collect::<Vec<_>>().join(" and ")
            ),
        });
        pb.inc(1);
    }

    // Every stage's logged scalars besides the checkpoints' mAP.
    if !scalar_panels.is_empty() {
        pb.set_message("training scalars");
        let file = SCALARS_FIGURE.to_string();
        scalars::draw_scalars(&scalar_panels, &fig_dir.join(&file))?;
        let logs: Vec<String> = {
            let mut l: Vec<String> = scalar_panels.iter().map(|p| format!("`{}`", p.log_file)).collect();
            l.dedup();
            l
        };
        figures.push(Figure {
            file,
            alt: "losses, mean max-Q, epsilon and accuracy of every training stage".into(),
            caption: format!(
                "What the training stages logged besides the checkpoints' mAP ({}), one panel per quantity                  against the stage's step (update for dqn): the losses (for BC and DQN L_BC or the TD loss and                  L_P beside their sum), BC's accuracy on its training batches, DQN's and DCCL's mean max-Q                  over a batch and their epsilon. Lines of a panel differ by dash and marker too. The same                  rows are TensorBoard scalars in each stage folder's `events.out.tfevents.aod`.",
                logs.join(", ")
            ),
        });
        pb.inc(1);
    }

    // The detector's test figures by class, distance and latitude.
    if let Some(bars) = &detector_bars {
        pb.set_message("detector");
        let file = DETECTOR_FIGURE.to_string();
        detector::draw_bars(bars, &fig_dir.join(&file))?;
        figures.push(Figure {
            file,
            alt: "the detector's test AP@0.5 per class, per distance and per latitude".into(),
            caption: format!(
                "The frozen detector on the test images (`detector/metrics.json`): AP@0.5 per class, and \
                 mAP@0.5 of the images at each camera distance and each latitude; the dashed line is the \
                 overall mAP@0.5, {:.3}. Where the detector is weak (far, low) is where moving can help.{}",
                bars.map50,
                if bars.pr.is_empty() {
                    " (No precision-recall curves: this detector's metrics.json predates them.)"
                } else {
                    " Right: each class's precision-recall curve at IoU 0.5 over the test images' detections by \
                     descending score, its marker at the curve's end (the recall at the score threshold)."
                }
            ),
        });
        pb.inc(1);
    }

    // A mosaic of the logged test images, the detector's boxes beside the ground truth.
    let mut predictions = false;
    if let Some(log) = log.as_ref().filter(|l| !l.episodes.is_empty()) {
        pb.set_message("predictions");
        let file = PREDICTIONS_FIGURE.to_string();
        let n = strips::draw_predictions(log, &fig_dir.join(&file))?;
        figures.push(Figure {
            file,
            alt: "test images with the detector's boxes beside the ground truth".into(),
            caption: format!(
                "{n} of the images the evaluated episodes saw (`eval/episodes.json`, every policy's, spread \
                 evenly over them), each twice: the detector's boxes with class and score (score >= 0.3, green) \
                 on the left, the ground truth (yellow; amodal, so a hidden vehicle keeps its box) on the right."
            ),
        });
        predictions = true;
        pb.inc(1);
    }

    // Section III-D: the mAP matrix of a test scenario or two.
    let mut matrix_notes = Vec::new();
    for name in &scenarios {
        pb.set_message(name.clone());
        let file = format!("matrix_{}.png", file_stem(name));
        heatmap::draw_matrix(&matrix, name, &fig_dir.join(&file))?;
        let m = matrix.flat(name)?;
        let mean = m.iter().sum::<f64>() / m.len() as f64;
        let best = m.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let n_best = m.iter().filter(|&&v| v == best).count();
        let n_zero = m.iter().filter(|&&v| v == 0.0).count();
        matrix_notes.push(format!(
            "`{name}` ({}): mean {mean:.3} over {} views, best {best:.3} ({n_best} view{}), {n_zero} view{} at 0.",
            matrix.split_of(name),
            m.len(),
            if n_best == 1 { "" } else { "s" },
            if n_zero == 1 { "" } else { "s" }
        ));
        figures.push(Figure {
            file,
            alt: format!("mAP matrix of {name}"),
            caption: format!(
                "The mAP matrix M of `{name}`: the detector's mAP@0.5 on each single image, one panel per \
                 distance λ, longitude δ across and latitude θ up, colour from 0 (dark purple) to 1 (yellow) \
                 with the value in each cell. The table the A-star experts, the reward and the oracle read."
            ),
        });
        pb.inc(1);
    }

    // Fig. 9: a few episodes as image strips.
    let mut strip_note = None;
    if let (Some(log), Some(policy)) = (&log, &policy) {
        pb.set_message("episodes");
        let file = format!("trajectories_{}.png", file_stem(policy));
        let s = strips::draw_trajectories(log, policy, &fig_dir.join(&file))?;
        figures.push(Figure {
            file,
            alt: format!("episodes of {policy}"),
            caption: format!(
                "{} episode{} of `{policy}` (the longest of the {} in `eval/episodes.json`), one row each: \
                 the images the camera saw from the start image (left) on, with the detector's boxes \
                 (green, score ≥ 0.3) and the ground truth (yellow); under each image the step t, its \
                 per-image mAP@0.5 and the action taken there. The paper's Fig. 9.",
                s.shown,
                if s.shown == 1 { "" } else { "s" },
                s.logged
            ),
        });
        if !s.missing_images.is_empty() {
            strip_note = Some(format!(
                "{} image{} could not be read and {} drawn grey (the first: `{}`); is the dataset `{}` where \
                 the log says?",
                s.missing_images.len(),
                if s.missing_images.len() == 1 { "" } else { "s" },
                if s.missing_images.len() == 1 { "is" } else { "are" },
                s.missing_images[0].display(),
                log.dataset.display()
            ));
        }
        pb.inc(1);
    }
    pb.finish_and_clear();
    remove_stale_figures(&fig_dir, &figures)?;

    let extra = Extra {
        head,
        table2: table2.as_deref(),
        seeds: seeds.as_ref(),
        scenes: scenes.as_ref(),
        curves: &curves,
        scalars: !scalar_panels.is_empty(),
        detector: detector_bars.is_some(),
        predictions,
    };
    let md = render(
        run,
        &results,
        &matrix,
        &figures,
        &matrix_notes,
        log.as_ref(),
        strip_note.as_deref(),
        &ablations,
        &extra,
    );
    let markdown = out.join(REPORT_FILE);
    crate::fsutil::write_atomic(&markdown, md.as_bytes())?;
    Ok(ReportSummary { markdown, figures: figures.iter().map(|f| fig_dir.join(&f.file)).collect() })
}

/// Removes figures an earlier report wrote that this one did not (another policy or scenario),
/// so the folder holds exactly what the report shows. Only the report's own file patterns.
fn remove_stale_figures(dir: &Path, keep: &[Figure]) -> Result<()> {
    let entries = std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))?;
    for e in entries {
        let e = e.with_context(|| format!("listing {}", dir.display()))?;
        let name = e.file_name().to_string_lossy().to_string();
        let ours = name == "map_per_step.png"
            || name == SEED_FIGURE
            || name == TRAINING_FIGURE
            || name == SCALARS_FIGURE
            || name == DETECTOR_FIGURE
            || name == PREDICTIONS_FIGURE
            || (name.ends_with(".png") && (name.starts_with("matrix_") || name.starts_with("trajectories_")));
        if ours && !keep.iter().any(|f| f.file == name) {
            std::fs::remove_file(e.path()).with_context(|| format!("removing {}", e.path().display()))?;
        }
    }
    Ok(())
}

/// Embeds `f` as figure number `n`.
fn embed(out: &mut String, n: usize, f: &Figure) {
    let _ = writeln!(out, "![{}]({FIGURES_DIR}/{})\n", f.alt, f.file);
    let _ = writeln!(out, "_Figure {n}. {}_\n", f.caption);
}

/// The markdown of the report.
#[allow(clippy::too_many_arguments)]
fn render(
    run: &Path,
    results: &EvalResults,
    matrix: &MapMatrix,
    figures: &[Figure],
    matrix_notes: &[String],
    log: Option<&EpisodeLog>,
    strip_note: Option<&str>,
    ablations: &[(&str, String, Option<StudyTable>)],
    extra: &Extra,
) -> String {
    let mut md = String::new();
    let run_name = run.file_name().map_or_else(|| run.display().to_string(), |n| n.to_string_lossy().to_string());
    let g = &matrix.grid;
    let paper_dataset = paper::PaperDataset::of_grid(g);
    let paper_row = paper::PaperRow { dataset: paper_dataset, head: extra.head };
    let names: Vec<&str> = results.ordered().into_iter().map(|(n, _)| n).collect();
    let _ = writeln!(md, "# Active object detection: report of run `{run_name}`\n");
    let _ = writeln!(
        md,
        "Made by `aod report` from `eval/results.json`: {} policies ({}), {} episodes each on the `{}` split \
         of `{}`, at most {} steps an episode; the view space has {}; the detector's head is {}. The paper's \
         numbers beside ours are those of its {} detector on {} (the dataset whose view space this one \
         has).\n",
        names.len(),
        names.join(", "),
        results.episodes,
        results.split,
        results.dataset.display(),
        results.max_steps,
        g.describe(),
        extra.head.display_name(),
        extra.head.display_name(),
        paper_dataset.name()
    );
    let mut fig_no = 0;
    let mut next_figure = |md: &mut String, prefix: &str| {
        if let Some((i, f)) = figures.iter().enumerate().skip(fig_no).find(|(_, f)| f.file.starts_with(prefix)) {
            fig_no = i + 1;
            embed(md, i + 1, f);
        }
    };

    let _ = writeln!(md, "## Policies (Table II)\n");
    if let Some(s) = extra.seeds {
        let _ = writeln!(
            md,
            "Over the {} seeds of the seed study (`{}`, `{MAKE_SEEDS}`; the seed study below has its \
             details). An order between two policies is claimed only where the interval of P(X > Y) \
             excludes 1/2.\n",
            s.seeds.len(),
            seed_study::SUMMARY_FILE
        );
        md.push_str(&markdown::seed_policies_table(s, paper_row));
        let _ = writeln!(
            md,
            "\n### This run (seed {})\n",
            results.made_by.as_ref().map_or("?".to_string(), |m| m.seed.to_string())
        );
    }
    md.push_str(&markdown::policies_table(results, paper_row));
    md.push_str(
        "\nmAP@0.5 is that of the set of final images, one per start image; _vs original_ is the gain over \
         stopping at once; _gap closed_ is (policy − original) / (oracle − original); _better / same / worse_ \
         are the shares of episodes whose final image has a higher, equal or lower per-image mAP than the \
         start image. `random` (uniform valid moves), the controls `best-fixed-view` (a walk that sees \
         nothing, to the one view best on average over the training scenes), `best-fixed-sequence` (the \
         one sequence of moves best on average over the training scenes; it sees nothing either) and \
         `greedy` (one-step \
         look-ahead on M, DCCL's `step_greedy`), and `oracle` (a shortest walk to the per-image best \
         view within the step cap, by M) are our baselines; the paper has none of them. _perception gain_ is a \
         trained policy's mAP@0.5 minus that of the stronger blind control on this split: what it gains by \
         reading its inputs. The oracle \
         maximises each image's mAP, not the set's, so gap closed can exceed 1.\n",
    );
    let _ = writeln!(md, "\n**What differs from the paper.**\n");
    let n_test = matrix.split.as_ref().map_or(0, |s| s.test.len());
    let n_train = matrix.split.as_ref().map_or(0, |s| s.train.len());
    let original = results.policies.get("original").map(|p| p.map);
    let images = log.map_or("smaller images".to_string(), |l| {
        format!("{}x{} pixel images where the paper's FCOS resizes to 1333x800", l.image_size[0], l.image_size[1])
    });
    let _ = writeln!(md, "- {}, and {images}.", paper_dataset.data_difference(n_train, n_test));
    let _ = writeln!(
        md,
        "- Our detector is a small {}-style network trained from scratch on the training scenarios, weaker \
         than the paper's MMDetection {}: it starts at {} where the paper's starts at {:.3} ({}), and leaves \
         more (and other) room to improve. Compare gains and the gap closed, not absolute mAP.",
        extra.head.display_name(),
        extra.head.display_name(),
        original.map_or("(no `original` row)".to_string(), |o| format!("{o:.3}")),
        paper_row.original(),
        paper_row.describe()
    );
    let _ = writeln!(
        md,
        "- Policies are trained with the run's own budgets (its config; the paper's: 150,000 RL steps, 6 h \
         of imitation and 5 h of RL on a GPU); `dccl`, where present, is DCCL rebuilt \
         from its authors' code (its benefit, reward, state, network and settings) at the run's `dccl` budget.\n"
    );

    let _ = writeln!(md, "## Seed study\n");
    match extra.seeds {
        Some(s) => {
            let _ = writeln!(
                md,
                "From `{}` (`{MAKE_SEEDS}`): each seed is a run of its own, bc, dqn and dccl trained with that \
                 master seed and evaluated on the test split; the table above is one run, this one is over seeds.\n",
                seed_study::SUMMARY_FILE
            );
            md.push_str(&s.markdown());
            md.push('\n');
            next_figure(&mut md, SEED_FIGURE);
        }
        None => {
            let _ = writeln!(md, "_Not run: `{}` is missing; `{MAKE_SEEDS}` makes it._\n", seed_study::SUMMARY_FILE);
        }
    }

    let _ = writeln!(md, "## More worlds\n");
    match extra.scenes {
        Some(s) => {
            let _ = writeln!(
                md,
                "From `{}` (`{}`): bc, dqn and dccl trained on the first n training scenarios, per seed, on the \
                 run's frozen detector, and evaluated on the same test split.\n",
                scenes::SUMMARY_FILE,
                crate::study::scenes::MAKE_SCENES
            );
            md.push_str(&s.markdown());
            md.push('\n');
            next_figure(&mut md, SCENES_FIGURE);
        }
        None => {
            let _ = writeln!(
                md,
                "_Not run: `{}` is missing; `{}` makes it._\n",
                scenes::SUMMARY_FILE,
                crate::study::scenes::MAKE_SCENES
            );
        }
    }

    let _ = writeln!(md, "## mAP per step (Fig. 8)\n");
    next_figure(&mut md, "map_per_step");

    let _ = writeln!(md, "## Training curves\n");
    if extra.curves.is_empty() {
        let logs: Vec<String> = training::log_files().iter().map(|(f, make)| format!("`{f}` (`{make}`)")).collect();
        let _ = writeln!(md, "_Not drawn: no RL training log; {} make them._\n", logs.join(" and "));
    } else {
        md.push_str(&training::notes(extra.curves));
        md.push('\n');
        next_figure(&mut md, TRAINING_FIGURE);
        let _ = writeln!(
            md,
            "Checkpoints are chosen on the val scenarios (the best validation figure); the test curve is shown \
             to be read, never used to choose.\n"
        );
    }
    if extra.scalars {
        next_figure(&mut md, SCALARS_FIGURE);
    }

    let _ = writeln!(md, "## The detector\n");
    if extra.detector {
        next_figure(&mut md, DETECTOR_FIGURE);
    } else {
        let _ = writeln!(md, "_Not drawn: no `detector/metrics.json` (`aod train --stage detector`)._\n");
    }
    if extra.predictions {
        next_figure(&mut md, PREDICTIONS_FIGURE);
    }

    let _ = writeln!(md, "## Speed (Table III)\n");
    md.push_str(&markdown::speed_section(results, extra.head));
    md.push('\n');

    if let Some(t) = extra.table2 {
        let _ = writeln!(md, "## Table II over datasets and detectors (`{TABLE2_FILE}`, `aod study table2`)\n");
        md.push_str(t);
        md.push('\n');
    }

    let _ = writeln!(md, "## The mAP matrix (Section III-D)\n");
    for note in matrix_notes {
        let _ = writeln!(md, "- {note}");
    }
    md.push('\n');
    for _ in matrix_notes {
        next_figure(&mut md, "matrix_");
    }

    let _ = writeln!(md, "## Episodes (Fig. 9)\n");
    if log.is_some() {
        next_figure(&mut md, "trajectories_");
        if let Some(note) = strip_note {
            let _ = writeln!(md, "_{note}_\n");
        }
    } else {
        let _ = writeln!(md, "_Not drawn: `eval/episodes.json` is missing; `aod eval` makes it._\n");
    }

    let _ = writeln!(md, "## Ablations (Tables IV to VI)\n");
    for (study, rel, table) in ablations {
        let _ = writeln!(md, "### {}\n", markdown::study_title(study));
        md.push_str(&markdown::ablation_section(study, table.as_ref(), rel, paper_dataset));
        md.push('\n');
    }
    // One blank line at the end, not two.
    while md.ends_with("\n\n") {
        md.pop();
    }
    md
}

#[cfg(test)]
mod tests;
