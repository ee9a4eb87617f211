//! The error types of dataset loading: [`DatasetError`], one variant per problem, each
//! naming the dataset-relative file, the image or annotation id and the field, and
//! [`BoxProblem`], what is wrong with one box.

use crate::dataset::coco::ANNOTATIONS_FILE;
use crate::grid::{CameraState, GridError};
use std::fmt;
use std::path::PathBuf;

/// What is wrong with one box `[x, y, w, h]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BoxProblem {
    /// A value is NaN or infinite.
    NonFinite,
    /// The width is zero or negative.
    NonPositiveWidth,
    /// The height is zero or negative.
    NonPositiveHeight,
    /// `x < 0`.
    LeftOfImage,
    /// `y < 0`.
    AboveImage,
    /// `x + w` exceeds the image width.
    PastRightEdge {
        /// The image width in pixels.
        width: u32,
    },
    /// `y + h` exceeds the image height.
    PastBottomEdge {
        /// The image height in pixels.
        height: u32,
    },
}

impl fmt::Display for BoxProblem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BoxProblem::NonFinite => f.write_str("a value is not a finite number"),
            BoxProblem::NonPositiveWidth => f.write_str("the width w must be > 0"),
            BoxProblem::NonPositiveHeight => f.write_str("the height h must be > 0"),
            BoxProblem::LeftOfImage => f.write_str("x < 0: the box starts left of the image"),
            BoxProblem::AboveImage => f.write_str("y < 0: the box starts above the image"),
            BoxProblem::PastRightEdge { width } => {
                write!(f, "x + w exceeds the image width {width}")
            }
            BoxProblem::PastBottomEdge { height } => {
                write!(f, "y + h exceeds the image height {height}")
            }
        }
    }
}

/// Why a dataset folder cannot be used. `file` is always relative to the dataset folder.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// The dataset folder itself does not exist or is not a folder.
    #[error("dataset folder {} does not exist or is not a folder", .root.display())]
    NoFolder {
        /// The folder given.
        root: PathBuf,
    },
    /// A JSON file of the format is missing.
    #[error("{file}: file is missing")]
    MissingFile {
        /// The missing file.
        file: String,
    },
    /// A file exists but cannot be read.
    #[error("{file}: cannot read the file: {error}")]
    Read {
        /// The file.
        file: String,
        /// The I/O error (part of the message, so not also a `source`).
        error: std::io::Error,
    },
    /// A JSON file is not valid JSON (or is cut short).
    #[error("{file}: invalid JSON: {message}")]
    JsonSyntax {
        /// The file.
        file: String,
        /// serde_json's message, with line and column.
        message: String,
    },
    /// A JSON file is valid JSON but does not match the format: an unknown key, a missing
    /// field or a value of the wrong type.
    #[error("{file}: at `{path}`: {message}")]
    JsonContent {
        /// The file.
        file: String,
        /// The JSON path of the offending value, e.g. `images[3].camerra`.
        path: String,
        /// serde's message, with line and column.
        message: String,
    },
    /// `grid.json` parses but describes an unusable grid.
    #[error("{file}: {problem}")]
    BadGrid {
        /// The file.
        file: String,
        /// What is wrong with the grid (part of the message, so not also a `source`).
        problem: GridError,
    },
    /// `annotations.json` lists no images.
    #[error("{file}: `images` is empty: a dataset needs at least one scenario")]
    NoImages {
        /// The file.
        file: String,
    },
    /// Two entries of one list share an id.
    #[error("{file}: {kind} id {id} is used twice (`{list}[{first}]` and `{list}[{second}]`)", list = list_name(kind))]
    DuplicateId {
        /// The file.
        file: String,
        /// `image`, `annotation` or `category`.
        kind: &'static str,
        /// The repeated id.
        id: u64,
        /// Position of the first entry with it.
        first: usize,
        /// Position of the second entry with it.
        second: usize,
    },
    /// Two categories share a name.
    #[error("{file}: category name `{name}` is used twice (ids {first_id} and {second_id})")]
    DuplicateCategoryName {
        /// The file.
        file: String,
        /// The repeated name.
        name: String,
        /// Id of the first category with it.
        first_id: u64,
        /// Id of the second category with it.
        second_id: u64,
    },
    /// An image's `file_name` is absolute, empty or climbs out of the folder with `..`.
    #[error(
        "{file}: image {image_id}: file_name `{file_name}` must be a relative path inside the dataset folder (no leading `/`, no `..`)"
    )]
    UnsafeFileName {
        /// The file.
        file: String,
        /// The image id.
        image_id: u64,
        /// The offending `file_name`.
        file_name: String,
    },
    /// An image's camera state is not on the grid.
    #[error(
        "{file}: image {image_id} ({scenario} {}): camera {axis} {index} is outside the grid ({})",
        state_name(.camera), count(*.len, .noun)
    )]
    CameraOutsideGrid {
        /// The file.
        file: String,
        /// The image id.
        image_id: u64,
        /// Its scenario.
        scenario: String,
        /// Its camera state as given.
        camera: CameraState,
        /// The offending field: `lon_idx`, `lat_idx` or `scale_idx`.
        axis: &'static str,
        /// The value given.
        index: usize,
        /// The grid's size along that axis.
        len: usize,
        /// What the axis counts: `longitude`, `latitude` or `distance`.
        noun: &'static str,
    },
    /// Two images claim the same (scenario, camera state).
    #[error(
        "{file}: images {first_id} and {second_id} are both scenario {scenario} at camera {}: one image per state",
        state_name(.camera)
    )]
    DuplicateState {
        /// The file.
        file: String,
        /// The scenario.
        scenario: String,
        /// The state.
        camera: CameraState,
        /// The first image at that state.
        first_id: u64,
        /// The second image at that state.
        second_id: u64,
    },
    /// A scenario does not have an image for every grid state.
    #[error(
        "{file}: scenario {scenario} has no image for {} of the grid (first missing: {})",
        count(*.missing, "state"), state_name(.first)
    )]
    MissingStates {
        /// The file.
        file: String,
        /// The scenario.
        scenario: String,
        /// How many states have no image.
        missing: usize,
        /// The first missing state in grid order.
        first: CameraState,
    },
    /// Declared image sizes differ within the dataset.
    #[error(
        "{file}: image {image_id} ({scenario} {}) is {width}x{height} but image {first_id} is {first_width}x{first_height}: every image must have the same size",
        state_name(.camera)
    )]
    MixedSizes {
        /// The file.
        file: String,
        /// The image id.
        image_id: u64,
        /// Its scenario.
        scenario: String,
        /// Its camera state.
        camera: CameraState,
        /// Its declared width.
        width: u32,
        /// Its declared height.
        height: u32,
        /// The first image's id.
        first_id: u64,
        /// The first image's width.
        first_width: u32,
        /// The first image's height.
        first_height: u32,
    },
    /// An annotation names an image id that `images` does not have.
    #[error("{file}: annotation {annotation_id}: image_id {image_id} is not in `images`")]
    UnknownImage {
        /// The file.
        file: String,
        /// The annotation id.
        annotation_id: u64,
        /// The unknown image id.
        image_id: u64,
    },
    /// An annotation names a category id that `categories` does not have.
    #[error(
        "{file}: annotation {annotation_id} (image {image_id}): category_id {category_id} is not in `categories` (known: {known})"
    )]
    UnknownCategory {
        /// The file.
        file: String,
        /// The annotation id.
        annotation_id: u64,
        /// Its image.
        image_id: u64,
        /// The unknown category id.
        category_id: u64,
        /// The known ids, comma-separated.
        known: String,
    },
    /// A box is not a positive, finite box inside its image.
    #[error(
        "{file}: annotation {annotation_id} (image {image_id}, {scenario} {}): bbox {bbox:?}: {problem}",
        state_name(.camera)
    )]
    BadBox {
        /// The file.
        file: String,
        /// The annotation id.
        annotation_id: u64,
        /// Its image.
        image_id: u64,
        /// The image's scenario.
        scenario: String,
        /// The image's camera state.
        camera: CameraState,
        /// The box as given, `[x, y, w, h]`.
        bbox: [f64; 4],
        /// What is wrong with it.
        problem: BoxProblem,
    },
    /// A visibility is not in [0, 1].
    #[error("{file}: annotation {annotation_id} (image {image_id}): visibility {value} is outside [0, 1]")]
    BadVisibility {
        /// The file.
        file: String,
        /// The annotation id.
        annotation_id: u64,
        /// Its image.
        image_id: u64,
        /// The value given.
        value: f64,
    },
    /// `split.json` names a scenario that has no images.
    #[error("{file}: `{list}` names scenario {scenario}, which has no images (known: {known})")]
    UnknownSplitScenario {
        /// The file.
        file: String,
        /// `train` or `test`.
        list: &'static str,
        /// The unknown name.
        scenario: String,
        /// The known scenario names, comma-separated.
        known: String,
    },
    /// `split.json` lists a scenario twice in one list.
    #[error("{file}: `{list}` lists scenario {scenario} twice")]
    DuplicateSplitEntry {
        /// The file.
        file: String,
        /// `train` or `test`.
        list: &'static str,
        /// The repeated name.
        scenario: String,
    },
    /// `split.json` puts a scenario in two of its lists.
    #[error("{file}: scenario {scenario} is in both `{first}` and `{second}`")]
    ScenarioInBothSplits {
        /// The file.
        file: String,
        /// The scenario.
        scenario: String,
        /// The list it is in first (`train`, `val` or `test`).
        first: &'static str,
        /// The other list it is in.
        second: &'static str,
    },
    /// `split.json` leaves a scenario out of both lists.
    #[error("{file}: scenario {scenario} is in none of `train`, `val` and `test`")]
    ScenarioNotInSplit {
        /// The file.
        file: String,
        /// The scenario.
        scenario: String,
    },
    /// An image file listed in `annotations.json` does not exist.
    #[error(
        "{file}: image file is missing ({ANNOTATIONS_FILE} image {image_id}, {scenario} {})",
        state_name(.camera)
    )]
    MissingImage {
        /// The image file.
        file: String,
        /// The image id.
        image_id: u64,
        /// Its scenario.
        scenario: String,
        /// Its camera state.
        camera: CameraState,
    },
    /// An image file cannot be decoded (corrupt, truncated or of an unsupported format).
    #[error("{file}: cannot decode the image ({ANNOTATIONS_FILE} image {image_id}): {message}")]
    CorruptImage {
        /// The image file.
        file: String,
        /// The image id.
        image_id: u64,
        /// The decoder's message.
        message: String,
    },
    /// An image file's pixel size differs from the size `annotations.json` declares.
    #[error(
        "{file}: image is {width}x{height} pixels but {ANNOTATIONS_FILE} image {image_id} declares {declared_width}x{declared_height}"
    )]
    ImageSizeMismatch {
        /// The image file.
        file: String,
        /// The image id.
        image_id: u64,
        /// Width on disk.
        width: u32,
        /// Height on disk.
        height: u32,
        /// Declared width.
        declared_width: u32,
        /// Declared height.
        declared_height: u32,
    },
}

impl DatasetError {
    /// The dataset-relative file the error is about (`None` when the folder itself is missing).
    pub fn file(&self) -> Option<&str> {
        use DatasetError as E;
        match self {
            E::NoFolder { .. } => None,
            E::MissingFile { file }
            | E::Read { file, .. }
            | E::JsonSyntax { file, .. }
            | E::JsonContent { file, .. }
            | E::BadGrid { file, .. }
            | E::NoImages { file }
            | E::DuplicateId { file, .. }
            | E::DuplicateCategoryName { file, .. }
            | E::UnsafeFileName { file, .. }
            | E::CameraOutsideGrid { file, .. }
            | E::DuplicateState { file, .. }
            | E::MissingStates { file, .. }
            | E::MixedSizes { file, .. }
            | E::UnknownImage { file, .. }
            | E::UnknownCategory { file, .. }
            | E::BadBox { file, .. }
            | E::BadVisibility { file, .. }
            | E::UnknownSplitScenario { file, .. }
            | E::DuplicateSplitEntry { file, .. }
            | E::ScenarioInBothSplits { file, .. }
            | E::ScenarioNotInSplit { file, .. }
            | E::MissingImage { file, .. }
            | E::CorruptImage { file, .. }
            | E::ImageSizeMismatch { file, .. } => Some(file),
        }
    }
}

/// `3_1_2`: a state as it appears in image file names.
fn state_name(s: &CameraState) -> String {
    format!("{}_{}_{}", s.lon_idx, s.lat_idx, s.scale_idx)
}

/// `1 state`, `3 states`.
fn count(n: usize, noun: &str) -> String {
    if n == 1 { format!("{n} {noun}") } else { format!("{n} {noun}s") }
}

/// The JSON list an id kind lives in.
fn list_name(kind: &str) -> &'static str {
    match kind {
        "image" => "images",
        "annotation" => "annotations",
        _ => "categories",
    }
}
