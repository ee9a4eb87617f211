//! MCAP recordings of evaluated episodes, for Foxglove: each step of an [`EpisodeLog`] becomes
//! the image the camera saw, the detector's boxes and the ground truth drawn over it, the
//! camera's pose on the view hemisphere (Section III-B) and a record of what the policy did.
//!
//! | topic | schema | what |
//! | --- | --- | --- |
//! | `/camera/image` | `foxglove.CompressedImage` | the PNG, frame `camera` |
//! | `/camera/detections` | `foxglove.ImageAnnotations` | detector boxes (green) with `label score` |
//! | `/camera/ground_truth` | `foxglove.ImageAnnotations` | ground-truth boxes (yellow) with labels |
//! | `/tf` | `foxglove.FrameTransform` | `target` → `camera` ([`pose`]) |
//! | `/aod/step` | `aod.Step` | policy, scenario, episode, step, state, pose, action, Q-values, mAP |
//!
//! Every message is JSON (`json` message encoding) with its JSON schema embedded (`jsonschema`);
//! the Foxglove schemas are upstream's verbatim (foxglove/schemas, `schemas/jsonschema/`).
//! Log time starts at [`EPOCH_NS`], advances [`STEP_NS`] a step and leaves [`EPISODE_GAP_NS`]
//! between the last step of an episode and the first of the next. All five messages of a step
//! share its time, which Foxglove uses to pair an image with its annotations.

pub mod foxglove;
mod log;
pub mod pose;
mod read;
mod write;

pub use log::{EpisodeLog, LOGGED_SCORE, LoggedBox, LoggedEpisode, LoggedStep};
pub use read::{ReadBack, decode_image, read_summary};
pub use write::{RecordSummary, write_mcap};

use crate::grid::{Action, CameraState};
use foxglove::Time;
use serde::{Deserialize, Serialize};

/// The camera image topic.
pub const IMAGE_TOPIC: &str = "/camera/image";
/// The detections topic.
pub const DETECTIONS_TOPIC: &str = "/camera/detections";
/// The ground-truth topic.
pub const GROUND_TRUTH_TOPIC: &str = "/camera/ground_truth";
/// The transform topic.
pub const TF_TOPIC: &str = "/tf";
/// The per-step record topic.
pub const STEP_TOPIC: &str = "/aod/step";
/// All topics, in channel-id order.
pub const TOPICS: [&str; 5] = [IMAGE_TOPIC, DETECTIONS_TOPIC, GROUND_TRUTH_TOPIC, TF_TOPIC, STEP_TOPIC];

/// The frame at the target O: x east-ish (longitude 0), z up.
pub const TARGET_FRAME: &str = "target";
/// The camera's optical frame: x right, y down, z along the optical axis.
pub const CAMERA_FRAME: &str = "camera";

/// Log time of the first step: 2024-01-01T00:00:00Z in nanoseconds since the Unix epoch (a
/// fixed date, so recordings are reproducible).
pub const EPOCH_NS: u64 = 1_704_067_200_000_000_000;
/// Log time between two steps of an episode: 0.5 s.
pub const STEP_NS: u64 = 500_000_000;
/// Log time between the last step of an episode and the first of the next: 1 s.
pub const EPISODE_GAP_NS: u64 = 1_000_000_000;

/// An `/aod/step` message (schema `aod.Step`, `src/record/schemas/aod.Step.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepMessage {
    /// The step's log time.
    pub timestamp: Time,
    /// The policy's name.
    pub policy: String,
    /// The scenario's name.
    pub scenario: String,
    /// Index of the episode in the log.
    pub episode: usize,
    /// Step within the episode, 0 for the start image.
    pub step: usize,
    /// The image file, relative to the dataset root.
    pub image: String,
    /// The camera state (grid indices).
    pub state: CameraState,
    /// The camera's place on the hemisphere.
    pub pose: StepPose,
    /// The action taken; `None` on the last image when the step cap ended the episode.
    pub action: Option<Action>,
    /// The policy's Q-values, for trained policies.
    pub q_values: Option<QValues>,
    /// The per-image mAP@0.5.
    pub map: f64,
}

/// A camera pose on the view hemisphere.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepPose {
    /// Longitude in degrees.
    pub longitude_deg: f64,
    /// Latitude (elevation above the ground) in degrees.
    pub latitude_deg: f64,
    /// Distance from the target in metres.
    pub distance_m: f64,
}

/// Q-values by action name (plottable in Foxglove as `/aod/step.q_values.stop`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QValues {
    /// Q(s, up).
    pub up: f32,
    /// Q(s, down).
    pub down: f32,
    /// Q(s, left).
    pub left: f32,
    /// Q(s, right).
    pub right: f32,
    /// Q(s, forward).
    pub forward: f32,
    /// Q(s, backward).
    pub backward: f32,
    /// Q(s, stop).
    pub stop: f32,
}

#[cfg(test)]
mod tests {
    use super::*;
    use super::{EpisodeLog, LoggedBox, LoggedEpisode, LoggedStep};
    use glam::{DQuat, DVec3};
    use std::collections::BTreeMap;
    use std::path::{Path, PathBuf};

    const SIZE: [u32; 2] = [8, 6];

    /// Writes a small distinct PNG `name` under `dataset`.
    fn write_png(dataset: &Path, name: &str, shade: u8) {
        let img = image::RgbImage::from_fn(SIZE[0], SIZE[1], |x, y| image::Rgb([shade, x as u8 * 20, y as u8 * 30]));
        let p = dataset.join(name);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        img.save(&p).unwrap();
    }

    fn boxed(label: &str, bbox: [f64; 4], score: Option<f64>) -> LoggedBox {
        LoggedBox { label: label.into(), bbox, score }
    }

    /// Two episodes (3 and 2 steps) over PNGs written into `dataset`; the first step looks
    /// straight down from 30 m.
    fn synthetic_log(dataset: &Path) -> EpisodeLog {
        let poses = [[0.0, 90.0, 30.0], [30.0, 60.0, 30.0], [60.0, 60.0, 40.0], [0.0, 30.0, 50.0], [330.0, 30.0, 50.0]];
        let mut steps: Vec<LoggedStep> = poses
            .iter()
            .enumerate()
            .map(|(k, &pose)| {
                let image = format!("images/s{k}.png");
                write_png(dataset, &image, 40 * k as u8);
                LoggedStep {
                    step: 0,
                    state: CameraState::new(k, 1, 0),
                    pose,
                    image,
                    map: 0.1 * k as f64,
                    action: None,
                    q_values: None,
                    detections: vec![boxed("car", [1.0, 1.0, 4.0, 3.0], Some(0.87))],
                    ground_truth: vec![
                        boxed("car", [1.5, 1.0, 4.0, 3.5], None),
                        boxed("truck", [0.0, 0.0, 2.0, 2.0], None),
                    ],
                }
            })
            .collect();
        let second: Vec<LoggedStep> = steps.split_off(3);
        let mut first = steps;
        for (t, (s, a)) in first.iter_mut().zip([Action::Right, Action::Right, Action::Stop]).enumerate() {
            s.step = t;
            s.action = Some(a);
            s.q_values = Some((0..7).map(|i| i as f32 + t as f32).collect());
        }
        let mut second = second;
        second[0].action = Some(Action::Left);
        second[1].step = 1;
        EpisodeLog {
            max_steps: 2,
            dataset: dataset.to_path_buf(),
            image_size: SIZE,
            classes: vec!["car".into(), "truck".into()],
            episodes: vec![
                LoggedEpisode { policy: "dqn".into(), scenario: "town".into(), steps: first },
                LoggedEpisode { policy: "bc".into(), scenario: "lot".into(), steps: second },
            ],
        }
    }

    /// A log over a fresh dataset folder, and a path for the recording in another folder.
    fn setup() -> (tempfile::TempDir, EpisodeLog, PathBuf) {
        let root = tempfile::tempdir().unwrap();
        let log = synthetic_log(&root.path().join("dataset"));
        let out = root.path().join("out").join("episodes.mcap");
        (root, log, out)
    }

    #[test]
    fn a_recording_holds_five_channels_with_one_message_per_step() {
        let (_root, log, out) = setup();
        let summary = write_mcap(&out, &log).unwrap();
        assert_eq!(summary.episodes, 2);
        assert_eq!(summary.messages, 25);
        assert_eq!(summary.channels, TOPICS.map(String::from).to_vec());
        let bytes = std::fs::read(&out).unwrap();
        assert_eq!(summary.bytes, bytes.len() as u64);

        // Channels and schemas, from the file's summary section.
        let mcap_summary = mcap::Summary::read(&bytes).unwrap().expect("a summary section");
        let channels: BTreeMap<String, (String, String, String)> = mcap_summary
            .channels
            .values()
            .map(|c| {
                let s = c.schema.as_ref().expect("every channel has a schema");
                (c.topic.clone(), (s.name.clone(), s.encoding.clone(), c.message_encoding.clone()))
            })
            .collect();
        let expect = |name: &str| (name.to_string(), "jsonschema".to_string(), "json".to_string());
        assert_eq!(
            channels,
            BTreeMap::from([
                (IMAGE_TOPIC.to_string(), expect("foxglove.CompressedImage")),
                (DETECTIONS_TOPIC.to_string(), expect("foxglove.ImageAnnotations")),
                (GROUND_TRUTH_TOPIC.to_string(), expect("foxglove.ImageAnnotations")),
                (TF_TOPIC.to_string(), expect("foxglove.FrameTransform")),
                (STEP_TOPIC.to_string(), expect("aod.Step")),
            ])
        );

        // Messages: counts, times, contents.
        let mut times: BTreeMap<String, Vec<u64>> = BTreeMap::new();
        let mut all_times = Vec::new();
        let mut tfs = Vec::new();
        let mut steps = Vec::new();
        let mut dets = Vec::new();
        let mut gts = Vec::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            times.entry(m.channel.topic.clone()).or_default().push(m.log_time);
            all_times.push(m.log_time);
            let json: serde_json::Value = serde_json::from_slice(&m.data).unwrap();
            match m.channel.topic.as_str() {
                IMAGE_TOPIC => {
                    let img = decode_image(&m.data).unwrap();
                    assert_eq!((img.width(), img.height()), (SIZE[0], SIZE[1]));
                    assert_eq!(json["format"], "png");
                    assert_eq!(json["frame_id"], CAMERA_FRAME);
                }
                TF_TOPIC => tfs.push(json),
                STEP_TOPIC => steps.push(serde_json::from_value::<StepMessage>(json).unwrap()),
                DETECTIONS_TOPIC => dets.push(json),
                GROUND_TRUTH_TOPIC => gts.push(json),
                other => panic!("unexpected topic {other}"),
            }
        }
        assert!(all_times.windows(2).all(|w| w[0] <= w[1]), "file order follows log time");
        assert_eq!(times.len(), 5);
        for (topic, t) in &times {
            assert_eq!(t.len(), 5, "{topic}");
            assert!(t.windows(2).all(|w| w[0] < w[1]), "{topic}: {t:?}");
            assert_eq!(t[0], EPOCH_NS);
            // 0.5 s a step, 1 s between the episodes.
            assert_eq!(t[2] - t[1], STEP_NS);
            assert_eq!(t[3] - t[2], EPISODE_GAP_NS);
        }

        // The first pose looks straight down from 30 m.
        let tr = &tfs[0]["translation"];
        let t = DVec3::new(tr["x"].as_f64().unwrap(), tr["y"].as_f64().unwrap(), tr["z"].as_f64().unwrap());
        assert!((t - DVec3::new(0.0, 0.0, 30.0)).length() < 1e-9, "{t}");
        for tf in &tfs {
            assert_eq!(
                (tf["parent_frame_id"].as_str(), tf["child_frame_id"].as_str()),
                (Some("target"), Some("camera"))
            );
            let (r, tr) = (&tf["rotation"], &tf["translation"]);
            let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap();
            let q = DQuat::from_xyzw(f(r, "x"), f(r, "y"), f(r, "z"), f(r, "w"));
            let t = DVec3::new(f(tr, "x"), f(tr, "y"), f(tr, "z"));
            assert!((q.length() - 1.0).abs() < 1e-9);
            // The optical axis (+z) points from the camera at the origin.
            assert!((q * DVec3::Z - (-t).normalize()).length() < 1e-9, "{tf}");
        }

        // The step records carry the log's fields.
        assert_eq!(steps.len(), 5);
        assert_eq!((steps[0].policy.as_str(), steps[0].episode, steps[0].step), ("dqn", 0, 0));
        assert_eq!(steps[2].action, Some(Action::Stop));
        assert_eq!(steps[1].q_values.unwrap().up, 1.0);
        assert_eq!(steps[1].q_values.unwrap().stop, 7.0);
        assert_eq!((steps[4].scenario.as_str(), steps[4].episode, steps[4].step), ("lot", 1, 1));
        assert_eq!((steps[4].action, steps[4].q_values), (None, None));
        assert_eq!(steps[3].pose, StepPose { longitude_deg: 0.0, latitude_deg: 30.0, distance_m: 50.0 });
        assert_eq!(steps[3].state, CameraState::new(3, 1, 0));
        let raw: serde_json::Value = serde_json::to_value(&steps[4]).unwrap();
        assert!(raw["action"].is_null() && raw["q_values"].is_null());

        // Boxes: closed 4-corner polygons with labels, one colour per kind.
        let d = &dets[0];
        assert_eq!(d["points"].as_array().unwrap().len(), 1);
        assert_eq!(d["points"][0]["type"], foxglove::LINE_LOOP);
        let corners: Vec<(f64, f64)> = d["points"][0]["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| (p["x"].as_f64().unwrap(), p["y"].as_f64().unwrap()))
            .collect();
        assert_eq!(corners, vec![(1.0, 1.0), (5.0, 1.0), (5.0, 4.0), (1.0, 4.0)]);
        assert_eq!(d["texts"][0]["text"], "car 0.87");
        let g = &gts[0];
        assert_eq!(g["points"].as_array().unwrap().len(), 2);
        assert_eq!(g["texts"][1]["text"], "truck");
        assert_ne!(d["points"][0]["outline_color"], g["points"][0]["outline_color"]);
        // Annotations carry the image's timestamp.
        assert_eq!(d["points"][0]["timestamp"], serde_json::to_value(steps[0].timestamp).unwrap());
    }

    #[test]
    fn read_summary_counts_topics_and_decodes_images() {
        let (_root, log, out) = setup();
        write_mcap(&out, &log).unwrap();
        let back = read_summary(&out).unwrap();
        assert_eq!(back.messages, TOPICS.iter().map(|t| (t.to_string(), 5)).collect());
        assert_eq!(back.schemas[STEP_TOPIC], "aod.Step");
        assert_eq!(back.schemas[TF_TOPIC], "foxglove.FrameTransform");
        assert_eq!(back.images_decoded, 5);
        let last = EPOCH_NS + 2 * STEP_NS + EPISODE_GAP_NS + STEP_NS;
        assert_eq!(back.log_time_range_ns, Some((EPOCH_NS, last)));
    }

    #[test]
    fn read_summary_rejects_a_file_that_is_not_mcap() {
        let root = tempfile::tempdir().unwrap();
        let p = root.path().join("episodes.json");
        std::fs::write(&p, "{\"episodes\": []}").unwrap();
        let err = format!("{:#}", read_summary(&p).unwrap_err());
        assert!(err.contains("is not an MCAP file") && err.contains("episodes.json"), "{err}");
    }

    #[test]
    fn a_missing_image_names_the_file_and_leaves_nothing_behind() {
        let (root, log, out) = setup();
        let missing = log.dataset.join(&log.episodes[1].steps[0].image);
        std::fs::remove_file(&missing).unwrap();
        let err = format!("{:#}", write_mcap(&out, &log).unwrap_err());
        assert!(err.contains(&missing.display().to_string()), "{err}");
        assert!(!out.exists());
        let out_dir = out.parent().unwrap();
        let left: Vec<_> =
            std::fs::read_dir(out_dir).map(|d| d.map(|e| e.unwrap().file_name()).collect()).unwrap_or_default();
        assert!(left.is_empty(), "{left:?}");
        drop(root);
    }

    #[test]
    fn bad_q_values_are_an_error() {
        let (_root, mut log, out) = setup();
        log.episodes[0].steps[1].q_values = Some(vec![0.0; 3]);
        let err = format!("{:#}", write_mcap(&out, &log).unwrap_err());
        assert!(err.contains("3 Q-values") && err.contains("step 1"), "{err}");
        assert!(!out.exists());
    }

    #[test]
    fn the_same_log_gives_the_same_bytes() {
        let (root, log, out) = setup();
        write_mcap(&out, &log).unwrap();
        let first = std::fs::read(&out).unwrap();
        write_mcap(&out, &log).unwrap(); // over the old file
        let other = root.path().join("again.mcap");
        write_mcap(&other, &log).unwrap();
        assert_eq!(first, std::fs::read(&out).unwrap());
        assert_eq!(first, std::fs::read(&other).unwrap());
    }

    #[test]
    fn an_empty_log_is_a_valid_recording() {
        let root = tempfile::tempdir().unwrap();
        let log = EpisodeLog {
            max_steps: 10,
            dataset: root.path().to_path_buf(),
            image_size: SIZE,
            classes: vec![],
            episodes: vec![],
        };
        let out = root.path().join("empty.mcap");
        let summary = write_mcap(&out, &log).unwrap();
        assert_eq!((summary.episodes, summary.messages), (0, 0));
        let back = read_summary(&out).unwrap();
        assert_eq!(back.messages.values().sum::<u64>(), 0);
        assert_eq!(back.schemas.len(), 5);
        assert_eq!(back.log_time_range_ns, None);
    }
}
