//! The Foxglove message types the recording uses, as serde structs whose JSON matches the
//! official JSON schemas (foxglove/foxglove-sdk, `schemas/jsonschema/` at commit d3fce12, July
//! 2026, MIT licence), which are embedded verbatim under `src/record/schemas/` and written into
//! the MCAP file next to their channels. Every field a schema lists as `required` is written;
//! the recording test validates every message against its schema.
//!
//! Field names are the schemas' (snake_case); `bytes` fields are base64 strings, as the
//! schemas' `"contentEncoding": "base64"` says.

use serde::{Deserialize, Serialize};

/// A named JSON schema, as stored in an MCAP `Schema` record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct JsonSchema {
    /// The schema name (`foxglove.CompressedImage`): Foxglove picks its panels by it.
    pub name: &'static str,
    /// The JSON schema text.
    pub text: &'static str,
}

/// `foxglove.CompressedImage`.
pub const COMPRESSED_IMAGE_SCHEMA: JsonSchema =
    JsonSchema { name: "foxglove.CompressedImage", text: include_str!("schemas/CompressedImage.json") };
/// `foxglove.ImageAnnotations` (with `PointsAnnotation`, `TextAnnotation`, `CircleAnnotation`,
/// `Color`, `Point2` and `time` inlined, as upstream generates it).
pub const IMAGE_ANNOTATIONS_SCHEMA: JsonSchema =
    JsonSchema { name: "foxglove.ImageAnnotations", text: include_str!("schemas/ImageAnnotations.json") };
/// `foxglove.FrameTransform` (with `Vector3`, `Quaternion` and `time` inlined).
pub const FRAME_TRANSFORM_SCHEMA: JsonSchema =
    JsonSchema { name: "foxglove.FrameTransform", text: include_str!("schemas/FrameTransform.json") };
/// `foxglove.CameraCalibration`.
pub const CAMERA_CALIBRATION_SCHEMA: JsonSchema =
    JsonSchema { name: "foxglove.CameraCalibration", text: include_str!("schemas/CameraCalibration.json") };
/// `foxglove.SceneUpdate` (with `SceneEntity`, its primitives, `Pose`, `Point3` and `Color`
/// inlined).
pub const SCENE_UPDATE_SCHEMA: JsonSchema =
    JsonSchema { name: "foxglove.SceneUpdate", text: include_str!("schemas/SceneUpdate.json") };
/// Every schema a recording embeds.
pub const SCHEMAS: [JsonSchema; 6] = [
    COMPRESSED_IMAGE_SCHEMA,
    IMAGE_ANNOTATIONS_SCHEMA,
    FRAME_TRANSFORM_SCHEMA,
    CAMERA_CALIBRATION_SCHEMA,
    SCENE_UPDATE_SCHEMA,
    STEP_SCHEMA,
];
/// `aod.Step`: this crate's own per-step record (see [`super::StepMessage`]).
pub const STEP_SCHEMA: JsonSchema = JsonSchema { name: "aod.Step", text: include_str!("schemas/aod.Step.json") };

/// `time`: seconds and nanoseconds since the epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: u32,
    /// Nanoseconds, `0..1e9`.
    pub nsec: u32,
}

impl Time {
    /// The time `ns` nanoseconds after the Unix epoch.
    ///
    /// # Panics
    /// If `ns` lies past the year 2106 (the schema's seconds are 32 bit).
    pub fn from_nanos(ns: u64) -> Self {
        let sec = u32::try_from(ns / 1_000_000_000).expect("log times stay within 32-bit seconds");
        Self { sec, nsec: (ns % 1_000_000_000) as u32 }
    }
}

/// `foxglove.CompressedImage`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CompressedImage {
    /// Timestamp of the image.
    pub timestamp: Time,
    /// The camera frame (optical: +x right, +y down, +z into the image).
    pub frame_id: String,
    /// The compressed image, base64.
    pub data: String,
    /// `png`, `jpeg` or `webp`.
    pub format: String,
}

/// `foxglove.Color`, components in `[0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Color {
    /// Red.
    pub r: f64,
    /// Green.
    pub g: f64,
    /// Blue.
    pub b: f64,
    /// Alpha (1 = opaque).
    pub a: f64,
}

/// `foxglove.Point2`: pixels, origin at the top-left corner of the top-left pixel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Point2 {
    /// Column, growing to the right.
    pub x: f64,
    /// Row, growing downwards.
    pub y: f64,
}

/// `foxglove.PointsAnnotationType::LINE_LOOP`: a closed polygon.
pub const LINE_LOOP: u8 = 2;

/// `foxglove.PointsAnnotation`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PointsAnnotation {
    /// Timestamp of the annotation (the image's, so Foxglove pairs them).
    pub timestamp: Time,
    /// A `foxglove.PointsAnnotationType` value ([`LINE_LOOP`] here).
    #[serde(rename = "type")]
    pub kind: u8,
    /// The polygon's corners.
    pub points: Vec<Point2>,
    /// Stroke colour.
    pub outline_color: Color,
    /// Per-segment stroke colours (empty: use `outline_color`).
    pub outline_colors: Vec<Color>,
    /// Fill colour.
    pub fill_color: Color,
    /// Stroke thickness in pixels.
    pub thickness: f64,
}

/// `foxglove.TextAnnotation`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TextAnnotation {
    /// Timestamp of the annotation.
    pub timestamp: Time,
    /// Bottom-left corner of the text, in pixels.
    pub position: Point2,
    /// The text.
    pub text: String,
    /// Font size in pixels.
    pub font_size: f64,
    /// Text colour.
    pub text_color: Color,
    /// Background fill colour.
    pub background_color: Color,
}

/// `foxglove.ImageAnnotations` (no circles are drawn; the field is kept, empty).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ImageAnnotations {
    /// The image's timestamp: Foxglove pairs the annotations with their image by it, also when
    /// there is no box to draw.
    pub timestamp: Time,
    /// Circle annotations (always empty here).
    pub circles: Vec<serde_json::Value>,
    /// Polygons.
    pub points: Vec<PointsAnnotation>,
    /// Labels.
    pub texts: Vec<TextAnnotation>,
}

/// `foxglove.Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Vector3 {
    /// x in metres.
    pub x: f64,
    /// y in metres.
    pub y: f64,
    /// z in metres.
    pub z: f64,
}

/// `foxglove.Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w (the scalar part).
    pub w: f64,
}

/// `foxglove.FrameTransform`: maps points of the child frame into the parent frame,
/// `p_parent = rotation * p_child + translation`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameTransform {
    /// Timestamp of the transform.
    pub timestamp: Time,
    /// The parent frame.
    pub parent_frame_id: String,
    /// The child frame.
    pub child_frame_id: String,
    /// The child's origin in the parent frame.
    pub translation: Vector3,
    /// The child's orientation in the parent frame.
    pub rotation: Quaternion,
}

/// `foxglove.CameraCalibration` of a pinhole camera without distortion.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CameraCalibration {
    /// Timestamp of the image it calibrates.
    pub timestamp: Time,
    /// The camera's optical frame.
    pub frame_id: String,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// `plumb_bob` with zero coefficients: no distortion.
    pub distortion_model: String,
    /// Distortion coefficients (k1, k2, p1, p2, k3).
    #[serde(rename = "D")]
    pub d: Vec<f64>,
    /// Intrinsic matrix, 3x3 row-major.
    #[serde(rename = "K")]
    pub k: [f64; 9],
    /// Rectification matrix (identity), 3x3 row-major.
    #[serde(rename = "R")]
    pub r: [f64; 9],
    /// Projection matrix, 3x4 row-major.
    #[serde(rename = "P")]
    pub p: [f64; 12],
}

impl CameraCalibration {
    /// The calibration of an ideal pinhole camera `width` x `height` pixels with horizontal
    /// field of view `hfov_deg`, square pixels and its principal point at the image centre (the
    /// renderer's camera, `render::camera::Camera`).
    pub fn pinhole(timestamp: Time, frame_id: &str, width: u32, height: u32, hfov_deg: f64) -> Self {
        let f = f64::from(width) / 2.0 / (hfov_deg.to_radians() / 2.0).tan();
        let (cx, cy) = (f64::from(width) / 2.0, f64::from(height) / 2.0);
        Self {
            timestamp,
            frame_id: frame_id.into(),
            width,
            height,
            distortion_model: "plumb_bob".into(),
            d: vec![0.0; 5],
            k: [f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        }
    }
}

/// `foxglove.Point3`, metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Point3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `foxglove.Pose`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pose {
    /// Position.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// At `p`, not rotated.
    pub fn at(p: [f64; 3]) -> Self {
        Self { position: Vector3 { x: p[0], y: p[1], z: p[2] }, orientation: Quaternion::IDENTITY }
    }
}

impl Quaternion {
    /// No rotation.
    pub const IDENTITY: Self = Self { x: 0.0, y: 0.0, z: 0.0, w: 1.0 };

    /// A rotation by `yaw` radians about +z.
    pub fn yaw(yaw: f64) -> Self {
        let (s, c) = (yaw / 2.0).sin_cos();
        Self { x: 0.0, y: 0.0, z: s, w: c }
    }
}

/// `foxglove.Duration`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Duration {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds, `0..1e9`.
    pub nsec: u32,
}

/// `foxglove.SpherePrimitive` (and `foxglove.CubePrimitive`, which has the same fields).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Solid {
    /// Centre and orientation.
    pub pose: Pose,
    /// Extent along each axis, metres.
    pub size: Vector3,
    /// Colour.
    pub color: Color,
}

/// `foxglove.LineType::LINE_STRIP`: connected segments.
pub const LINE_STRIP: u8 = 0;

/// `foxglove.LinePrimitive`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LinePrimitive {
    /// A `foxglove.LineType` value ([`LINE_STRIP`] here).
    #[serde(rename = "type")]
    pub kind: u8,
    /// Origin of the points.
    pub pose: Pose,
    /// Width in metres (or pixels when `scale_invariant`).
    pub thickness: f64,
    /// Whether `thickness` is in pixels.
    pub scale_invariant: bool,
    /// The points.
    pub points: Vec<Point3>,
    /// Colour of the whole line.
    pub color: Color,
    /// Per-point colours (empty: `color`).
    pub colors: Vec<Color>,
    /// Indices into `points` (empty: in order).
    pub indices: Vec<u32>,
}

/// `foxglove.TextPrimitive`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TextPrimitive {
    /// Where the text is anchored.
    pub pose: Pose,
    /// Whether it always faces the viewer.
    pub billboard: bool,
    /// Font size (pixels when `scale_invariant`).
    pub font_size: f64,
    /// Whether `font_size` is in pixels.
    pub scale_invariant: bool,
    /// Colour.
    pub color: Color,
    /// The text.
    pub text: String,
}

/// `foxglove.KeyValuePair`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct KeyValuePair {
    /// Key.
    pub key: String,
    /// Value.
    pub value: String,
}

/// `foxglove.SceneEntity`: the primitives this recording draws (spheres, cubes, lines, texts);
/// the kinds it never draws are written as empty lists, as the schema requires them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneEntity {
    /// Timestamp of the entity.
    pub timestamp: Time,
    /// The frame its poses are in.
    pub frame_id: String,
    /// Its id: an entity replaces the earlier one of the same id on the topic.
    pub id: String,
    /// Zero: shown until replaced.
    pub lifetime: Duration,
    /// Whether it moves with its frame.
    pub frame_locked: bool,
    /// Key-value pairs shown on selection.
    pub metadata: Vec<KeyValuePair>,
    /// Never drawn.
    pub arrows: Vec<serde_json::Value>,
    /// Boxes.
    pub cubes: Vec<Solid>,
    /// Spheres.
    pub spheres: Vec<Solid>,
    /// Never drawn.
    pub cylinders: Vec<serde_json::Value>,
    /// Lines.
    pub lines: Vec<LinePrimitive>,
    /// Never drawn.
    pub triangles: Vec<serde_json::Value>,
    /// Labels.
    pub texts: Vec<TextPrimitive>,
    /// Never drawn.
    pub models: Vec<serde_json::Value>,
}

impl SceneEntity {
    /// An entity `id` in `frame_id` at `timestamp` with nothing in it yet, shown until replaced.
    pub fn new(timestamp: Time, frame_id: &str, id: &str) -> Self {
        Self {
            timestamp,
            frame_id: frame_id.into(),
            id: id.into(),
            lifetime: Duration { sec: 0, nsec: 0 },
            frame_locked: false,
            metadata: Vec::new(),
            arrows: Vec::new(),
            cubes: Vec::new(),
            spheres: Vec::new(),
            cylinders: Vec::new(),
            lines: Vec::new(),
            triangles: Vec::new(),
            texts: Vec::new(),
            models: Vec::new(),
        }
    }
}

/// `foxglove.SceneUpdate` (this recording never deletes: every entity is replaced by id).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SceneUpdate {
    /// Always empty.
    pub deletions: Vec<serde_json::Value>,
    /// The entities.
    pub entities: Vec<SceneEntity>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_schemas_parse_and_carry_their_names() {
        for s in SCHEMAS {
            let v: serde_json::Value = serde_json::from_str(s.text).unwrap();
            assert_eq!(v["title"], s.name);
            assert_eq!(v["type"], "object");
        }
        let image: serde_json::Value = serde_json::from_str(COMPRESSED_IMAGE_SCHEMA.text).unwrap();
        assert_eq!(image["properties"]["data"]["contentEncoding"], "base64");
    }

    #[test]
    fn schemas_use_only_what_foxglove_parses() {
        // Foxglove's JSON-schema reader (mcap-support `parseJsonSchema`) takes one type name per
        // field (no `["string", "null"]` unions) or a `oneOf` of numeric constants; anything
        // else makes it drop the channel. Nullable fields are therefore declared by their type.
        fn check(schema: &serde_json::Value, at: &str) {
            assert_eq!(schema["type"], "object", "{at}");
            for (name, field) in schema["properties"].as_object().unwrap() {
                let at = format!("{at}.{name}");
                if let Some(alts) = field.get("oneOf") {
                    assert!(alts.as_array().unwrap().iter().all(|a| a["const"].is_u64()), "{at}");
                    continue;
                }
                match field["type"].as_str() {
                    Some("object") => check(field, &at),
                    Some("array") => match field["items"]["type"].as_str() {
                        Some("object") => check(&field["items"], &at),
                        Some("boolean" | "string" | "number" | "integer") => {}
                        other => panic!("{at}: array of {other:?}"),
                    },
                    Some("boolean" | "string" | "number" | "integer") => {}
                    other => panic!("{at}: type {other:?}"),
                }
            }
        }
        for s in SCHEMAS {
            check(&serde_json::from_str(s.text).unwrap(), s.name);
        }
    }

    #[test]
    fn messages_use_only_fields_their_schema_names() {
        // Every key a message serialises must be a property of its schema (one level deep).
        fn keys_within(value: &serde_json::Value, schema: &str) {
            let schema: serde_json::Value = serde_json::from_str(schema).unwrap();
            for key in value.as_object().unwrap().keys() {
                assert!(schema["properties"].get(key).is_some(), "{key} is not in {}", schema["title"]);
            }
        }
        let t = Time::from_nanos(1_500_000_000);
        assert_eq!((t.sec, t.nsec), (1, 500_000_000));
        let img =
            CompressedImage { timestamp: t, frame_id: "camera".into(), data: String::new(), format: "png".into() };
        keys_within(&serde_json::to_value(&img).unwrap(), COMPRESSED_IMAGE_SCHEMA.text);
        let c = Color { r: 0.0, g: 1.0, b: 0.0, a: 1.0 };
        let ann = ImageAnnotations {
            timestamp: t,
            circles: vec![],
            points: vec![PointsAnnotation {
                timestamp: t,
                kind: LINE_LOOP,
                points: vec![Point2 { x: 0.0, y: 0.0 }],
                outline_color: c,
                outline_colors: vec![],
                fill_color: c,
                thickness: 1.0,
            }],
            texts: vec![],
        };
        let v = serde_json::to_value(&ann).unwrap();
        keys_within(&v, IMAGE_ANNOTATIONS_SCHEMA.text);
        assert_eq!(v["points"][0]["type"], 2);
        let tf = FrameTransform {
            timestamp: t,
            parent_frame_id: "target".into(),
            child_frame_id: "camera".into(),
            translation: Vector3 { x: 0.0, y: 0.0, z: 0.0 },
            rotation: Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 },
        };
        keys_within(&serde_json::to_value(&tf).unwrap(), FRAME_TRANSFORM_SCHEMA.text);
    }
}
