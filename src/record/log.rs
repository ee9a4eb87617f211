//! `episodes.json`: a few evaluated episodes step by step, self-contained (image file, pose,
//! boxes, Q-values, per-image mAP), for the MCAP recording and the report's trajectory strips.
//! `aod eval` writes it (`eval::episodes` builds the entries); the recorder and the report read it.

use crate::grid::{Action, CameraState};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Detections below this score are left out of the log (they would only clutter a picture).
pub const LOGGED_SCORE: f64 = 0.3;

/// The file (field names are a stable interface).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeLog {
    /// The step cap of the evaluation.
    pub max_steps: usize,
    /// The dataset root the image paths are relative to.
    pub dataset: PathBuf,
    /// Image width and height in pixels.
    pub image_size: [u32; 2],
    /// Class names, in category order.
    pub classes: Vec<String>,
    /// The episodes, grouped by policy in evaluation order.
    pub episodes: Vec<LoggedEpisode>,
}

/// One episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoggedEpisode {
    /// The policy's name (`dqn`, `bc`, `oracle`, ...).
    pub policy: String,
    /// The scenario's name.
    pub scenario: String,
    /// One entry per image seen, from the start image.
    pub steps: Vec<LoggedStep>,
}

/// One image of an episode and what the policy did there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoggedStep {
    /// 0 for the start image.
    pub step: usize,
    /// The camera state.
    pub state: CameraState,
    /// (longitude deg, latitude deg, distance m) of the state.
    pub pose: [f64; 3],
    /// The image file, relative to the dataset root.
    pub image: String,
    /// The per-image mAP@0.5 (the mAP matrix entry).
    pub map: f64,
    /// The action taken here; `None` on the last image when the step cap ended the episode.
    pub action: Option<Action>,
    /// The policy's Q-values here (in `Action::ALL` order), for trained policies.
    pub q_values: Option<Vec<f32>>,
    /// The detector's boxes with score >= [`LOGGED_SCORE`].
    pub detections: Vec<LoggedBox>,
    /// The ground truth.
    pub ground_truth: Vec<LoggedBox>,
}

/// A labelled box, `[x, y, w, h]` in pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoggedBox {
    /// The class name.
    pub label: String,
    /// `[x, y, w, h]`.
    pub bbox: [f64; 4],
    /// The score (detections only).
    pub score: Option<f64>,
}
