//! The Foxglove message types the recording uses, as serde structs whose JSON matches the
//! official JSON schemas (foxglove/schemas, `schemas/jsonschema/` at commit dd8b4f3, February
//! 2025), which are embedded verbatim under `src/record/schemas/` and written into the MCAP file
//! next to their channels.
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_schemas_parse_and_carry_their_names() {
        for s in [COMPRESSED_IMAGE_SCHEMA, IMAGE_ANNOTATIONS_SCHEMA, FRAME_TRANSFORM_SCHEMA, STEP_SCHEMA] {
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
        for s in [COMPRESSED_IMAGE_SCHEMA, IMAGE_ANNOTATIONS_SCHEMA, FRAME_TRANSFORM_SCHEMA, STEP_SCHEMA] {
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
