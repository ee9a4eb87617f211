//! `episodes.json`'s entries from evaluated episodes: step by step, self-contained (image file,
//! pose, boxes, Q-values, per-image mAP). The file's schema lives in [`crate::record`], which
//! turns it into MCAP.

use super::{Episode, EvalWorld};
use crate::dataset::Dataset;
use crate::metrics::{Detection, GtBox};
pub use crate::record::{
    EpisodeLog, LOGGED_SCORE, LoggedBox, LoggedEpisode, LoggedScene, LoggedStep, LoggedVehicle, LoggedView,
};

/// What the recording draws of scenario `k` of `ds` (records `k * n .. (k + 1) * n` of
/// `world`): every view with its mAP, and the vehicles `world.json` gives for it.
pub fn log_scene(ds: &Dataset, world: &EvalWorld, k: usize) -> LoggedScene {
    let grid = world.grid;
    let n = grid.len();
    let views = (0..n)
        .map(|i| {
            let (lon, lat, dist) = grid.pose(grid.state_at(i).expect("on the grid")).expect("on the grid");
            LoggedView { pose: [lon, lat, dist], map: world.matrix[k * n + i] }
        })
        .collect();
    let label = |id: u64| ds.categories.iter().find(|c| c.id == id).map_or_else(|| id.to_string(), |c| c.name.clone());
    let vehicles = ds.world.scenarios.get(&ds.scenarios[k].name).map_or_else(Vec::new, |w| {
        w.vehicles
            .iter()
            .map(|v| LoggedVehicle {
                label: label(v.category_id),
                center_m: v.center_m,
                size_m: v.size_m,
                yaw_deg: v.yaw_deg,
            })
            .collect()
    });
    LoggedScene { views, vehicles }
}

/// The log of `episode` (a rollout over `world`, whose records are `ds`'s scenarios in order).
/// `q_values[t]`, when given, are the Q-values at step t.
pub fn log_episode(
    ds: &Dataset,
    world: &EvalWorld,
    policy: &str,
    episode: &Episode,
    q_values: Option<&[Vec<f32>]>,
) -> LoggedEpisode {
    let grid = world.grid;
    let n = grid.len();
    let sc = &ds.scenarios[episode.start_record / n];
    let label = |c: usize| ds.categories[c].name.clone();
    let steps = episode
        .records
        .iter()
        .enumerate()
        .map(|(t, &r)| {
            let state = grid.state_at(r % n).expect("records lie on the grid");
            let (lon, lat, dist) = grid.pose(state).expect("on the grid");
            let entry = sc.image_at(grid, state).expect("the loader checks every state is present");
            let dets = world.dets[r].iter().filter(|d| d.score >= LOGGED_SCORE);
            LoggedStep {
                step: t,
                state,
                pose: [lon, lat, dist],
                image: entry.file_name.clone(),
                map: world.matrix[r],
                action: episode.actions.get(t).copied(),
                q_values: q_values.and_then(|q| q.get(t).cloned()),
                detections: dets
                    .map(|d: &Detection| LoggedBox { label: label(d.class), bbox: d.bbox, score: Some(d.score) })
                    .collect(),
                ground_truth: world.gts[r]
                    .iter()
                    .map(|g: &GtBox| LoggedBox { label: label(g.class), bbox: g.bbox, score: None })
                    .collect(),
            }
        })
        .collect();
    LoggedEpisode { policy: policy.to_string(), scenario: sc.name.clone(), steps }
}
