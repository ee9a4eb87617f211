//! Speed of the decision loop as deployed (the paper's Table III): per step, the detector on
//! the live image (batch 1), F_t and D_t from its output, the policy, the masked choice. The
//! images are decoded before timing (a camera hands over pixels, not PNG files). Run inside a
//! rayon pool of a chosen size, for one thread and two.

use crate::cache::boxes_vector;
use crate::dataset::Dataset;
use crate::detector::trained::TrainedDetector;
use crate::detector::{decode_config, detect};
use crate::grid::{Action, CameraState, ViewGrid};
use crate::policy::Agent;
use crate::policy::input::{masked_argmax, push_history};
use crate::policy::net::HISTORY;
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

/// The speed figures of one thread count.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SpeedReport {
    /// Threads of the rayon pool the loop ran in.
    pub threads: usize,
    /// Decisions timed.
    pub steps: usize,
    /// Decisions per second of the whole loop (detector + policy).
    pub steps_per_s: f64,
    /// Milliseconds per step in the detector (forward and box decoding).
    pub detector_ms_per_step: f64,
    /// Milliseconds per step in the policy (inputs, forward of the maps it reads, choice).
    pub policy_ms_per_step: f64,
}

/// `count` start states for timing the deployed loop, spread over `scenarios` (positions in the
/// dataset) and the grid; the evaluation and the layers ablation time the same ones.
pub fn speed_starts(scenarios: &[usize], grid: &ViewGrid, count: usize) -> Vec<(usize, CameraState)> {
    let n = grid.len();
    (0..count)
        .map(|i| (scenarios[i % scenarios.len()], grid.state_at((i * 37 + 11) % n).expect("on the grid")))
        .collect()
}

/// Runs the deployed loop from each of `starts` (scenario position in `ds`, start state) for up
/// to `max_steps` moves, in a rayon pool of `threads` threads, after one warm-up episode.
pub fn deployed_speed(
    ds: &Dataset,
    det: &TrainedDetector,
    agent: &dyn Agent,
    starts: &[(usize, CameraState)],
    max_steps: usize,
    threads: usize,
) -> Result<SpeedReport> {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().context("building a thread pool")?;
    let grid = &ds.grid;
    let levels = agent.levels();
    let plan = det.plan();
    let dc = decode_config(&det.config.detector);
    let device = &det.device;
    // Decode every image an episode may see (its scenario's) before timing.
    let mut images: std::collections::HashMap<usize, Vec<image::RgbImage>> = std::collections::HashMap::new();
    for &(k, _) in starts {
        if let std::collections::hash_map::Entry::Vacant(v) = images.entry(k) {
            let sc = &ds.scenarios[k];
            let imgs = grid
                .states()
                .map(|s| {
                    ds.read_image(sc, s)
                        .expect("states lie on the grid")
                        .with_context(|| format!("reading {}", sc.name))
                })
                .collect::<Result<Vec<_>>>()?;
            v.insert(imgs);
        }
    }
    pool.install(|| {
        let (mut det_t, mut pol_t, mut steps) = (Duration::ZERO, Duration::ZERO, 0usize);
        for (e, &(k, start)) in std::iter::once(&starts[0]).chain(starts).enumerate() {
            let warm_up = e == 0;
            let (mut s, mut history) = (start, [None; HISTORY]);
            let (t_det, t_pol, n) = (det_t, pol_t, steps);
            for _ in 0..max_steps {
                let t0 = Instant::now();
                let img = &images[&k][grid.index_of(s).expect("on the grid")];
                let found = detect(&det.model, &[img], &plan, &dc, device);
                let maps: Vec<Vec<f32>> = found.features[..levels]
                    .iter()
                    .map(|t| t.clone().into_data().try_to_vec::<f32>().expect("float features"))
                    .collect();
                let t1 = Instant::now();
                let boxes = boxes_vector(&found.boxes[0], ds.width as f32, ds.height as f32);
                let v = agent.q_live(&maps, &boxes, grid, s, &history, device);
                let a = masked_argmax(&v, &grid.valid_actions(s));
                let t2 = Instant::now();
                det_t += t1 - t0;
                pol_t += t2 - t1;
                steps += 1;
                if a == Action::Stop {
                    break;
                }
                s = grid.step(s, a).expect("masked choices are valid");
                history = push_history(&history, a);
            }
            if warm_up {
                (det_t, pol_t, steps) = (t_det, t_pol, n);
            }
        }
        let total = det_t + pol_t;
        let n = steps.max(1) as f64;
        Ok(SpeedReport {
            threads,
            steps,
            steps_per_s: steps as f64 / total.as_secs_f64().max(1e-9),
            detector_ms_per_step: det_t.as_secs_f64() * 1e3 / n,
            policy_ms_per_step: pol_t.as_secs_f64() * 1e3 / n,
        })
    })
}
