//! Writing an [`EpisodeLog`] as MCAP: five JSON channels per step, on a deterministic clock.

use super::foxglove::{
    COMPRESSED_IMAGE_SCHEMA, Color, CompressedImage, FRAME_TRANSFORM_SCHEMA, FrameTransform, IMAGE_ANNOTATIONS_SCHEMA,
    ImageAnnotations, JsonSchema, LINE_LOOP, Point2, PointsAnnotation, Quaternion, STEP_SCHEMA, TextAnnotation, Time,
    Vector3,
};
use super::pose::camera_pose;
use super::{
    CAMERA_FRAME, DETECTIONS_TOPIC, EPISODE_GAP_NS, EPOCH_NS, EpisodeLog, GROUND_TRUTH_TOPIC, IMAGE_TOPIC, LoggedBox,
    LoggedStep, STEP_NS, STEP_TOPIC, StepMessage, StepPose, TARGET_FRAME, TF_TOPIC, TOPICS,
};
use crate::grid::Action;
use anyhow::{Context, Result, bail, ensure};
use base64::Engine as _;
use mcap::records::{MessageHeader, Metadata};
use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

/// What a recording holds, for the summary line and tests.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecordSummary {
    /// Episodes written.
    pub episodes: usize,
    /// Messages written, over all channels.
    pub messages: u64,
    /// The channels' topics, in channel-id order.
    pub channels: Vec<String>,
    /// Size of the file in bytes.
    pub bytes: u64,
}

/// Detection boxes: green.
const DETECTION_COLOR: Color = Color { r: 0.1, g: 0.9, b: 0.2, a: 1.0 };
/// Ground-truth boxes: yellow.
const GROUND_TRUTH_COLOR: Color = Color { r: 1.0, g: 0.85, b: 0.1, a: 1.0 };
/// Behind label text: translucent black, readable over any image.
const LABEL_BACKGROUND: Color = Color { r: 0.0, g: 0.0, b: 0.0, a: 0.6 };
/// No fill: boxes are outlines.
const NO_FILL: Color = Color { r: 0.0, g: 0.0, b: 0.0, a: 0.0 };
/// Label size in image pixels (the images are small, about 160 px wide).
const FONT_SIZE_PX: f64 = 8.0;
/// Box outline width in image pixels.
const THICKNESS_PX: f64 = 1.0;
/// The MCAP `library` header field.
const LIBRARY: &str = concat!("aod/", env!("CARGO_PKG_VERSION"));

/// Writes `log`'s episodes to `path` (a temporary name in the same folder, renamed into place on
/// success; nothing left behind on error). Image bytes are the PNG files read from
/// `log.dataset` joined with each step's `image` (read error names the file).
///
/// The file is built in memory first (an episode log holds a few episodes of small images), so
/// a failure leaves no file at all. The same log always gives the same bytes: times come from a
/// fixed epoch ([`EPOCH_NS`]), never from the clock, and compression runs single-threaded.
pub fn write_mcap(path: &Path, log: &EpisodeLog) -> Result<RecordSummary> {
    let (bytes, messages) = encode(log).with_context(|| format!("recording {}", path.display()))?;
    crate::fsutil::write_atomic(path, &bytes)?;
    Ok(RecordSummary {
        episodes: log.episodes.len(),
        messages,
        channels: TOPICS.iter().map(|t| t.to_string()).collect(),
        bytes: bytes.len() as u64,
    })
}

/// The channel ids of the five topics.
struct Channels {
    image: u16,
    detections: u16,
    ground_truth: u16,
    tf: u16,
    step: u16,
}

/// The MCAP bytes of `log` and the number of messages in them.
fn encode(log: &EpisodeLog) -> Result<(Vec<u8>, u64)> {
    let options = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        // NOTE: the default thread count is the machine's core count; one fixed setting keeps
        // the output identical everywhere.
        .compression_threads(0)
        .library(LIBRARY)
        .profile("");
    let mut w = options.create(Cursor::new(Vec::new())).context("starting the MCAP writer")?;
    let mut channel = |topic: &str, schema: JsonSchema| -> Result<u16> {
        let schema_id = w.add_schema(schema.name, "jsonschema", schema.text.as_bytes())?;
        Ok(w.add_channel(schema_id, topic, "json", &BTreeMap::new())?)
    };
    let ch = Channels {
        image: channel(IMAGE_TOPIC, COMPRESSED_IMAGE_SCHEMA)?,
        detections: channel(DETECTIONS_TOPIC, IMAGE_ANNOTATIONS_SCHEMA)?,
        ground_truth: channel(GROUND_TRUTH_TOPIC, IMAGE_ANNOTATIONS_SCHEMA)?,
        tf: channel(TF_TOPIC, FRAME_TRANSFORM_SCHEMA)?,
        step: channel(STEP_TOPIC, STEP_SCHEMA)?,
    };

    let mut messages = 0u64;
    let mut sequence = 0u32;
    let mut last_time: Option<u64> = None;
    for (e, episode) in log.episodes.iter().enumerate() {
        for (i, step) in episode.steps.iter().enumerate() {
            let log_time = match (last_time, i) {
                (None, _) => EPOCH_NS,
                (Some(t), 0) => t + EPISODE_GAP_NS,
                (Some(t), _) => t + STEP_NS,
            };
            last_time = Some(log_time);
            let at = |what: &str| {
                format!("episode {e} ({} on {}) step {}: {what}", episode.policy, episode.scenario, step.step)
            };
            let stamp = Time::from_nanos(log_time);
            let png_path = log.dataset.join(&step.image);
            let png = std::fs::read(&png_path).with_context(|| format!("reading {}", png_path.display()))?;
            if !png.starts_with(b"\x89PNG\r\n\x1a\n") {
                bail!("{} is not a PNG file", png_path.display());
            }
            let step_msg = step_message(log_time, e, &episode.policy, &episode.scenario, step)
                .with_context(|| at("bad Q-values"))?;
            let (translation, rotation) = camera_pose(step.pose[0], step.pose[1], step.pose[2]);
            let tf = FrameTransform {
                timestamp: stamp,
                parent_frame_id: TARGET_FRAME.into(),
                child_frame_id: CAMERA_FRAME.into(),
                translation: Vector3 { x: translation.x, y: translation.y, z: translation.z },
                rotation: Quaternion { x: rotation.x, y: rotation.y, z: rotation.z, w: rotation.w },
            };
            let image = CompressedImage {
                timestamp: stamp,
                frame_id: CAMERA_FRAME.into(),
                data: base64::engine::general_purpose::STANDARD.encode(&png),
                format: "png".into(),
            };
            let height = f64::from(log.image_size[1]);
            let detections = annotations(&step.detections, stamp, DETECTION_COLOR, LabelAt::Above, height);
            let ground_truth = annotations(&step.ground_truth, stamp, GROUND_TRUTH_COLOR, LabelAt::Below, height);

            // The transform first, so a viewer knows the camera frame when the image arrives.
            let payloads: [(u16, Vec<u8>); 5] = [
                (ch.tf, serde_json::to_vec(&tf)?),
                (ch.image, serde_json::to_vec(&image)?),
                (ch.detections, serde_json::to_vec(&detections)?),
                (ch.ground_truth, serde_json::to_vec(&ground_truth)?),
                (ch.step, serde_json::to_vec(&step_msg)?),
            ];
            for (channel_id, data) in payloads {
                let header = MessageHeader { channel_id, sequence, log_time, publish_time: log_time };
                w.write_to_known_channel(&header, &data).with_context(|| at("writing a message"))?;
                messages += 1;
            }
            sequence += 1;
        }
    }

    let meta = BTreeMap::from([
        ("episodes".to_string(), log.episodes.len().to_string()),
        ("max_steps".to_string(), log.max_steps.to_string()),
        ("image_size".to_string(), format!("{}x{}", log.image_size[0], log.image_size[1])),
        ("classes".to_string(), serde_json::to_string(&log.classes)?),
    ]);
    w.write_metadata(&Metadata { name: "aod".into(), metadata: meta }).context("writing the metadata record")?;
    w.finish().context("finishing the MCAP file")?;
    Ok((w.into_inner().into_inner(), messages))
}

/// The `/aod/step` record of `step`.
fn step_message(log_time: u64, episode: usize, policy: &str, scenario: &str, step: &LoggedStep) -> Result<StepMessage> {
    let q_values = match &step.q_values {
        None => None,
        Some(q) => {
            ensure!(q.len() == Action::COUNT, "{} Q-values, expected {} (one per action)", q.len(), Action::COUNT);
            Some(super::QValues {
                up: q[Action::Up.index()],
                down: q[Action::Down.index()],
                left: q[Action::Left.index()],
                right: q[Action::Right.index()],
                forward: q[Action::Forward.index()],
                backward: q[Action::Backward.index()],
                stop: q[Action::Stop.index()],
            })
        }
    };
    Ok(StepMessage {
        timestamp: Time::from_nanos(log_time),
        policy: policy.to_string(),
        scenario: scenario.to_string(),
        episode,
        step: step.step,
        image: step.image.clone(),
        state: step.state,
        pose: StepPose { longitude_deg: step.pose[0], latitude_deg: step.pose[1], distance_m: step.pose[2] },
        action: step.action,
        q_values,
        map: step.map,
    })
}

/// Where a box's label goes.
#[derive(Debug, Clone, Copy)]
enum LabelAt {
    /// Over the top edge (detections).
    Above,
    /// Under the bottom edge (ground truth), so the two labels of one object do not overlap.
    Below,
}

/// Outlines and labels of `boxes` (`[x, y, w, h]` px) in `color`, for an image `height_px` tall.
fn annotations(boxes: &[LoggedBox], stamp: Time, color: Color, label_at: LabelAt, height_px: f64) -> ImageAnnotations {
    let points = boxes
        .iter()
        .map(|b| {
            let [x, y, w, h] = b.bbox;
            PointsAnnotation {
                timestamp: stamp,
                kind: LINE_LOOP,
                points: vec![
                    Point2 { x, y },
                    Point2 { x: x + w, y },
                    Point2 { x: x + w, y: y + h },
                    Point2 { x, y: y + h },
                ],
                outline_color: color,
                outline_colors: Vec::new(),
                fill_color: NO_FILL,
                thickness: THICKNESS_PX,
            }
        })
        .collect();
    let texts = boxes
        .iter()
        .map(|b| {
            let [x, y, _, h] = b.bbox;
            // The position is the text's bottom-left corner; keep the label inside the image.
            let baseline = match label_at {
                LabelAt::Above if y - 1.0 >= FONT_SIZE_PX => y - 1.0,
                LabelAt::Above => y + FONT_SIZE_PX + 1.0,
                LabelAt::Below if y + h + FONT_SIZE_PX + 1.0 <= height_px => y + h + FONT_SIZE_PX + 1.0,
                LabelAt::Below => y + h - 1.0,
            };
            let text = match b.score {
                Some(s) => format!("{} {s:.2}", b.label),
                None => b.label.clone(),
            };
            TextAnnotation {
                timestamp: stamp,
                position: Point2 { x, y: baseline },
                text,
                font_size: FONT_SIZE_PX,
                text_color: color,
                background_color: LABEL_BACKGROUND,
            }
        })
        .collect();
    ImageAnnotations { circles: Vec::new(), points, texts }
}
