//! Loading a dataset folder (`grid.json`, `annotations.json`, `split.json`, the images) with
//! full validation. Every problem becomes a [`DatasetError`] that names the dataset-relative
//! file, the image or annotation id and the field, so a hand-made or converted real dataset
//! can be fixed from the message alone. Nothing here panics on bad input.
//!
//! What is checked:
//! - the three JSON files exist, parse, and have no unknown keys (the error gives the JSON
//!   path, e.g. `images[3].camerra`); `grid.json` passes `ViewGrid::validate`;
//! - `images`: at least one; unique ids; `file_name` relative and without `..`; camera
//!   indices on the grid; one declared size for all; one image per (scenario, state) and
//!   every state of every scenario present;
//! - `categories`: unique ids and names; `annotations`: unique ids, known image and
//!   category, a finite box with w, h > 0 inside its image (within [`BOX_TOLERANCE_PX`]),
//!   visibility in [0, 1];
//! - `split.json`: every scenario in exactly one of `train` / `test`, no unknown names;
//! - every image file exists, decodes fully and has its declared size.
//!
//! Checks run cheapest first (JSON, then ids and boxes, then the split) and the images are
//! decoded last, fully and in parallel, so a truncated PNG is caught. Whenever several things
//! are wrong, the first one in a fixed order is reported: file order for JSON entries, and
//! (scenario name, grid index) order for the image files.

// DatasetError is ~136 bytes: it is built at most once per load, never in a loop, and stays
// a flat enum so callers and tests can match on its fields.
#![allow(clippy::result_large_err)]

use super::coco::{ANNOTATIONS_FILE, CocoAnnotation, CocoFile, CocoImage, GRID_FILE, SPLIT_FILE, SplitFile};
use super::{Dataset, GtObject, ImageEntry, Scenario};
use crate::grid::{CameraState, GridError, ViewGrid};
use indicatif::ProgressBar;
use rayon::prelude::*;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::fmt;
use std::path::{Component, Path, PathBuf};

/// Slack, in pixels, allowed when checking that a box lies inside its image (float round-off).
pub const BOX_TOLERANCE_PX: f64 = 1e-3;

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
    /// `split.json` puts a scenario in both train and test.
    #[error("{file}: scenario {scenario} is in both `train` and `test`")]
    ScenarioInBothSplits {
        /// The file.
        file: String,
        /// The scenario.
        scenario: String,
    },
    /// `split.json` leaves a scenario out of both lists.
    #[error("{file}: scenario {scenario} is in neither `train` nor `test`")]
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

/// Reads one JSON file of the format, naming the file and JSON path in every error.
fn read_json<T: serde::de::DeserializeOwned>(root: &Path, file: &str) -> Result<T, DatasetError> {
    let bytes = match std::fs::read(root.join(file)) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(DatasetError::MissingFile { file: file.into() });
        }
        Err(error) => {
            return Err(DatasetError::Read { file: file.into(), error });
        }
    };
    let syntax = |e: serde_json::Error| DatasetError::JsonSyntax { file: file.into(), message: e.to_string() };
    let mut de = serde_json::Deserializer::from_slice(&bytes);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        if inner.is_data() {
            DatasetError::JsonContent { file: file.into(), path, message: inner.to_string() }
        } else {
            syntax(inner)
        }
    })?;
    // Trailing text after the value is a syntax error too.
    de.end().map_err(syntax)?;
    Ok(value)
}

/// Whether `name` is a relative path that stays inside the dataset folder.
fn is_safe_relative(name: &str) -> bool {
    let path = Path::new(name);
    let mut normal = 0;
    for c in path.components() {
        match c {
            Component::Normal(_) => normal += 1,
            Component::CurDir => {}
            Component::ParentDir | Component::RootDir | Component::Prefix(_) => return false,
        }
    }
    normal > 0 && !name.contains('\\')
}

/// Checks a box against its image; the first problem found.
fn box_problem(b: [f64; 4], width: u32, height: u32) -> Option<BoxProblem> {
    let [x, y, w, h] = b;
    let tol = BOX_TOLERANCE_PX;
    if b.iter().any(|v| !v.is_finite()) {
        Some(BoxProblem::NonFinite)
    } else if w <= 0.0 {
        Some(BoxProblem::NonPositiveWidth)
    } else if h <= 0.0 {
        Some(BoxProblem::NonPositiveHeight)
    } else if x < -tol {
        Some(BoxProblem::LeftOfImage)
    } else if y < -tol {
        Some(BoxProblem::AboveImage)
    } else if x + w > f64::from(width) + tol {
        Some(BoxProblem::PastRightEdge { width })
    } else if y + h > f64::from(height) + tol {
        Some(BoxProblem::PastBottomEdge { height })
    } else {
        None
    }
}

/// The first camera index outside `grid`, as (field, value, axis length, noun).
fn outside_axis(grid: &ViewGrid, s: CameraState) -> Option<(&'static str, usize, usize, &'static str)> {
    [
        ("lon_idx", s.lon_idx, grid.n_lon(), "longitude"),
        ("lat_idx", s.lat_idx, grid.n_lat(), "latitude"),
        ("scale_idx", s.scale_idx, grid.n_scale(), "distance"),
    ]
    .into_iter()
    .find(|&(_, i, n, _)| i >= n)
}

/// Checks `images`: ids, file names, camera states, sizes, one image per state and every
/// state covered. Returns, per scenario (sorted by name), the position in `images` of the
/// image at each grid index.
fn check_images(coco: &CocoFile, grid: &ViewGrid) -> Result<BTreeMap<String, Vec<usize>>, DatasetError> {
    let file = || ANNOTATIONS_FILE.to_string();
    let Some(first) = coco.images.first() else {
        return Err(DatasetError::NoImages { file: file() });
    };
    let mut seen: HashMap<u64, usize> = HashMap::new();
    let mut slots: BTreeMap<String, Vec<Option<usize>>> = BTreeMap::new();
    for (pos, img) in coco.images.iter().enumerate() {
        if let Some(&earlier) = seen.get(&img.id) {
            return Err(DatasetError::DuplicateId {
                file: file(),
                kind: "image",
                id: img.id,
                first: earlier,
                second: pos,
            });
        }
        seen.insert(img.id, pos);
        if !is_safe_relative(&img.file_name) {
            return Err(DatasetError::UnsafeFileName {
                file: file(),
                image_id: img.id,
                file_name: img.file_name.clone(),
            });
        }
        if let Some((axis, index, len, noun)) = outside_axis(grid, img.camera) {
            return Err(DatasetError::CameraOutsideGrid {
                file: file(),
                image_id: img.id,
                scenario: img.scenario.clone(),
                camera: img.camera,
                axis,
                index,
                len,
                noun,
            });
        }
        if (img.width, img.height) != (first.width, first.height) {
            return Err(DatasetError::MixedSizes {
                file: file(),
                image_id: img.id,
                scenario: img.scenario.clone(),
                camera: img.camera,
                width: img.width,
                height: img.height,
                first_id: first.id,
                first_width: first.width,
                first_height: first.height,
            });
        }
        let index = grid.index_of(img.camera).expect("camera was just checked to be on the grid");
        let states = slots.entry(img.scenario.clone()).or_insert_with(|| vec![None; grid.len()]);
        if let Some(earlier) = states[index] {
            return Err(DatasetError::DuplicateState {
                file: file(),
                scenario: img.scenario.clone(),
                camera: img.camera,
                first_id: coco.images[earlier].id,
                second_id: img.id,
            });
        }
        states[index] = Some(pos);
    }
    let mut scenarios = BTreeMap::new();
    for (name, states) in slots {
        let missing = states.iter().filter(|s| s.is_none()).count();
        let first_missing = states.iter().position(Option::is_none).and_then(|i| grid.state_at(i));
        if let Some(first) = first_missing {
            return Err(DatasetError::MissingStates { file: file(), scenario: name, missing, first });
        }
        scenarios.insert(name, states.into_iter().flatten().collect());
    }
    Ok(scenarios)
}

/// Checks `categories`: unique ids and names. Returns category id -> class index.
fn check_categories(coco: &CocoFile) -> Result<HashMap<u64, usize>, DatasetError> {
    let mut by_id: HashMap<u64, usize> = HashMap::new();
    let mut by_name: HashMap<&str, u64> = HashMap::new();
    for (pos, c) in coco.categories.iter().enumerate() {
        if let Some(&earlier) = by_id.get(&c.id) {
            return Err(DatasetError::DuplicateId {
                file: ANNOTATIONS_FILE.into(),
                kind: "category",
                id: c.id,
                first: earlier,
                second: pos,
            });
        }
        if let Some(&first_id) = by_name.get(c.name.as_str()) {
            return Err(DatasetError::DuplicateCategoryName {
                file: ANNOTATIONS_FILE.into(),
                name: c.name.clone(),
                first_id,
                second_id: c.id,
            });
        }
        by_id.insert(c.id, pos);
        by_name.insert(&c.name, c.id);
    }
    Ok(by_id)
}

/// Checks one annotation against its image and the categories; returns the object.
fn check_annotation(
    a: &CocoAnnotation,
    img: &CocoImage,
    classes: &HashMap<u64, usize>,
    coco: &CocoFile,
) -> Result<GtObject, DatasetError> {
    let file = || ANNOTATIONS_FILE.to_string();
    let Some(&class) = classes.get(&a.category_id) else {
        let known: Vec<String> = coco.categories.iter().map(|c| c.id.to_string()).collect();
        return Err(DatasetError::UnknownCategory {
            file: file(),
            annotation_id: a.id,
            image_id: a.image_id,
            category_id: a.category_id,
            known: known.join(", "),
        });
    };
    if let Some(problem) = box_problem(a.bbox, img.width, img.height) {
        return Err(DatasetError::BadBox {
            file: file(),
            annotation_id: a.id,
            image_id: img.id,
            scenario: img.scenario.clone(),
            camera: img.camera,
            bbox: a.bbox,
            problem,
        });
    }
    if let Some(value) = a.visibility
        && !(0.0..=1.0).contains(&value)
    {
        return Err(DatasetError::BadVisibility { file: file(), annotation_id: a.id, image_id: a.image_id, value });
    }
    Ok(GtObject {
        class,
        bbox: a.bbox.map(|v| v as f32),
        visibility: a.visibility.map(|v| v as f32),
        truncated: a.truncated,
        instance_id: a.instance_id,
    })
}

/// Checks every annotation; returns the objects of each image, by position in `images`.
fn check_annotations(coco: &CocoFile) -> Result<Vec<Vec<GtObject>>, DatasetError> {
    let classes = check_categories(coco)?;
    let image_pos: HashMap<u64, usize> = coco.images.iter().enumerate().map(|(pos, img)| (img.id, pos)).collect();
    let mut objects = vec![Vec::new(); coco.images.len()];
    let mut seen: HashMap<u64, usize> = HashMap::new();
    for (pos, a) in coco.annotations.iter().enumerate() {
        if let Some(&earlier) = seen.get(&a.id) {
            return Err(DatasetError::DuplicateId {
                file: ANNOTATIONS_FILE.into(),
                kind: "annotation",
                id: a.id,
                first: earlier,
                second: pos,
            });
        }
        seen.insert(a.id, pos);
        let Some(&img_pos) = image_pos.get(&a.image_id) else {
            return Err(DatasetError::UnknownImage {
                file: ANNOTATIONS_FILE.into(),
                annotation_id: a.id,
                image_id: a.image_id,
            });
        };
        let object = check_annotation(a, &coco.images[img_pos], &classes, coco)?;
        objects[img_pos].push(object);
    }
    Ok(objects)
}

/// Checks that the split names every scenario exactly once.
fn check_split(split: &SplitFile, scenarios: &[&str]) -> Result<(), DatasetError> {
    let file = || SPLIT_FILE.to_string();
    let known: HashSet<&str> = scenarios.iter().copied().collect();
    let mut side: HashMap<&str, &'static str> = HashMap::new();
    for (list, names) in [("train", &split.train), ("test", &split.test)] {
        for name in names {
            if !known.contains(name.as_str()) {
                return Err(DatasetError::UnknownSplitScenario {
                    file: file(),
                    list,
                    scenario: name.clone(),
                    known: scenarios.join(", "),
                });
            }
            match side.insert(name, list) {
                Some(earlier) if earlier == list => {
                    return Err(DatasetError::DuplicateSplitEntry { file: file(), list, scenario: name.clone() });
                }
                Some(_) => {
                    return Err(DatasetError::ScenarioInBothSplits { file: file(), scenario: name.clone() });
                }
                None => {}
            }
        }
    }
    if let Some(name) = scenarios.iter().find(|n| !side.contains_key(*n)) {
        return Err(DatasetError::ScenarioNotInSplit { file: file(), scenario: name.to_string() });
    }
    Ok(())
}

/// Decodes one image fully and checks its size against the declared one.
fn check_image_file(root: &Path, img: &CocoImage) -> Result<(), DatasetError> {
    let shape = ImageShape {
        image_id: img.id,
        scenario: &img.scenario,
        camera: img.camera,
        width: img.width,
        height: img.height,
    };
    decode_image_file(root, &img.file_name, &shape).map(|_| ())
}

/// What an image file must be, for decoding and error messages.
struct ImageShape<'a> {
    image_id: u64,
    scenario: &'a str,
    camera: CameraState,
    width: u32,
    height: u32,
}

/// Reads and fully decodes an image file, checking it has its declared size.
fn decode_image_file(root: &Path, file_name: &str, shape: &ImageShape) -> Result<image::DynamicImage, DatasetError> {
    let file = || file_name.to_string();
    let bytes = match std::fs::read(root.join(file_name)) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(DatasetError::MissingImage {
                file: file(),
                image_id: shape.image_id,
                scenario: shape.scenario.to_string(),
                camera: shape.camera,
            });
        }
        Err(error) => {
            return Err(DatasetError::Read { file: file(), error });
        }
    };
    let corrupt = |message: String| DatasetError::CorruptImage { file: file(), image_id: shape.image_id, message };
    let decoded = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| corrupt(e.to_string()))?
        .decode()
        .map_err(|e| corrupt(e.to_string()))?;
    if (decoded.width(), decoded.height()) != (shape.width, shape.height) {
        return Err(DatasetError::ImageSizeMismatch {
            file: file(),
            image_id: shape.image_id,
            width: decoded.width(),
            height: decoded.height(),
            declared_width: shape.width,
            declared_height: shape.height,
        });
    }
    Ok(decoded)
}

impl Dataset {
    /// Reads the RGB image of `scenario` at camera state `state` (decoded and size-checked;
    /// `None` when the state is outside the grid).
    pub fn read_image(&self, scenario: &Scenario, state: CameraState) -> Option<Result<image::RgbImage, DatasetError>> {
        let entry = scenario.image_at(&self.grid, state)?;
        let shape = ImageShape {
            image_id: entry.id,
            scenario: &scenario.name,
            camera: state,
            width: self.width,
            height: self.height,
        };
        Some(decode_image_file(&self.root, &entry.file_name, &shape).map(|img| img.into_rgb8()))
    }

    /// Loads and validates the dataset in `root` (see the module docs for every check).
    pub fn load(root: &Path) -> Result<Dataset, DatasetError> {
        Self::load_with_progress(root, &ProgressBar::hidden())
    }

    /// As [`Dataset::load`], advancing `progress` once per decoded image (its length is set here).
    pub fn load_with_progress(root: &Path, progress: &ProgressBar) -> Result<Dataset, DatasetError> {
        if !root.is_dir() {
            return Err(DatasetError::NoFolder { root: root.to_path_buf() });
        }
        let grid: ViewGrid = read_json(root, GRID_FILE)?;
        grid.validate().map_err(|problem| DatasetError::BadGrid { file: GRID_FILE.into(), problem })?;
        let coco: CocoFile = read_json(root, ANNOTATIONS_FILE)?;
        let split: SplitFile = read_json(root, SPLIT_FILE)?;

        let layout = check_images(&coco, &grid)?;
        let mut objects = check_annotations(&coco)?;
        let names: Vec<&str> = layout.keys().map(String::as_str).collect();
        check_split(&split, &names)?;

        // Decode in dataset order so the first bad image reported does not depend on threads.
        let order: Vec<&CocoImage> = layout.values().flatten().map(|&pos| &coco.images[pos]).collect();
        progress.set_length(order.len() as u64);
        let results: Vec<Result<(), DatasetError>> = order
            .par_iter()
            .map(|img| {
                let r = check_image_file(root, img);
                progress.inc(1);
                r
            })
            .collect();
        progress.finish_and_clear();
        if let Some(err) = results.into_iter().find_map(Result::err) {
            return Err(err);
        }

        let scenarios = layout
            .into_iter()
            .map(|(name, positions)| Scenario {
                name,
                images: positions
                    .into_iter()
                    .map(|pos| {
                        let img = &coco.images[pos];
                        ImageEntry {
                            id: img.id,
                            file_name: img.file_name.clone(),
                            camera: img.camera,
                            objects: std::mem::take(&mut objects[pos]),
                        }
                    })
                    .collect(),
            })
            .collect();
        // check_images returned an error when `images` was empty.
        let (width, height) = coco.images.first().map(|img| (img.width, img.height)).unwrap_or_default();
        Ok(Dataset { root: root.to_path_buf(), grid, categories: coco.categories, split, width, height, scenarios })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::coco::{CocoCategory, image_file_name};

    fn grid() -> ViewGrid {
        ViewGrid {
            longitudes_deg: vec![0.0, 90.0],
            wrap_longitude: false,
            latitudes_deg: vec![45.0],
            distances_m: vec![40.0, 80.0],
        }
    }

    fn coco(scenarios: &[&str]) -> CocoFile {
        let g = grid();
        let mut images = Vec::new();
        let mut annotations = Vec::new();
        for (k, name) in scenarios.iter().enumerate() {
            for s in g.states() {
                let id = (k * g.len() + g.index_of(s).unwrap()) as u64 + 1;
                images.push(CocoImage {
                    id,
                    file_name: image_file_name(name, s),
                    width: 16,
                    height: 8,
                    scenario: name.to_string(),
                    camera: s,
                    license: None,
                    date_captured: None,
                });
                annotations.push(CocoAnnotation {
                    id: 100 + id,
                    image_id: id,
                    category_id: 7,
                    bbox: [1.0, 1.0, 4.0, 3.0],
                    area: 12.0,
                    iscrowd: 0,
                    visibility: Some(0.5),
                    truncated: Some(false),
                    instance_id: Some(1),
                    segmentation: None,
                });
            }
        }
        CocoFile {
            info: None,
            licenses: None,
            images,
            annotations,
            categories: vec![
                CocoCategory { id: 3, name: "van".into(), supercategory: None },
                CocoCategory { id: 7, name: "car".into(), supercategory: None },
            ],
        }
    }

    fn write(root: &Path, coco: &CocoFile, split: &SplitFile) {
        std::fs::write(root.join(GRID_FILE), serde_json::to_vec(&grid()).unwrap()).unwrap();
        std::fs::write(root.join(ANNOTATIONS_FILE), serde_json::to_vec(coco).unwrap()).unwrap();
        std::fs::write(root.join(SPLIT_FILE), serde_json::to_vec(split).unwrap()).unwrap();
        for img in &coco.images {
            let path = root.join(&img.file_name);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            image::RgbImage::new(img.width, img.height).save(&path).unwrap();
        }
    }

    fn split() -> SplitFile {
        SplitFile { train: vec!["b".into()], test: vec!["a".into()] }
    }

    #[test]
    fn good_dataset_loads_sorted_and_indexed_by_grid_state() {
        let dir = tempfile::tempdir().unwrap();
        let mut c = coco(&["b", "a"]);
        c.images.reverse();
        write(dir.path(), &c, &split());
        let ds = Dataset::load(dir.path()).unwrap();
        assert_eq!((ds.width, ds.height), (16, 8));
        let names: Vec<_> = ds.scenarios.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(names, ["a", "b"]);
        for sc in &ds.scenarios {
            for (i, img) in sc.images.iter().enumerate() {
                assert_eq!(ds.grid.index_of(img.camera), Some(i));
                assert_eq!(img.objects.len(), 1);
                // Category id 7 is the second category.
                assert_eq!(img.objects[0].class, 1);
                assert_eq!(img.objects[0].visibility, Some(0.5));
            }
        }
        assert_eq!(ds.n_images(), 8);
    }

    #[test]
    fn missing_states_name_the_count_and_first_state() {
        let dir = tempfile::tempdir().unwrap();
        let mut c = coco(&["a", "b"]);
        // Drop b's states 1 and 3 (flat index) and their boxes.
        c.images.retain(|img| !(img.scenario == "b" && [6, 8].contains(&img.id)));
        c.annotations.retain(|a| ![6, 8].contains(&a.image_id));
        write(dir.path(), &c, &split());
        let err = Dataset::load(dir.path()).unwrap_err();
        match &err {
            DatasetError::MissingStates { file, scenario, missing, first } => {
                assert_eq!(file, ANNOTATIONS_FILE);
                assert_eq!(scenario, "b");
                assert_eq!(*missing, 2);
                assert_eq!(*first, CameraState::new(0, 0, 1));
            }
            other => panic!("wrong error: {other}"),
        }
        assert_eq!(
            err.to_string(),
            "annotations.json: scenario b has no image for 2 states of the grid (first missing: 0_0_1)"
        );
    }

    #[test]
    fn camera_outside_the_grid_names_the_axis() {
        let dir = tempfile::tempdir().unwrap();
        let mut c = coco(&["a", "b"]);
        c.images[2].camera.lat_idx = 5;
        write(dir.path(), &c, &split());
        let err = Dataset::load(dir.path()).unwrap_err();
        assert!(matches!(err, DatasetError::CameraOutsideGrid { axis: "lat_idx", index: 5, len: 1, .. }));
        assert_eq!(
            err.to_string(),
            "annotations.json: image 3 (a 1_5_0): camera lat_idx 5 is outside the grid (1 latitude)"
        );
    }

    #[test]
    fn boxes_are_checked_against_their_image() {
        assert_eq!(box_problem([0.0, 0.0, 16.0, 8.0], 16, 8), None);
        assert_eq!(box_problem([-0.0005, 0.0, 16.0005, 8.0], 16, 8), None);
        assert_eq!(box_problem([f64::NAN, 0.0, 1.0, 1.0], 16, 8), Some(BoxProblem::NonFinite));
        assert_eq!(box_problem([0.0, 0.0, 0.0, 1.0], 16, 8), Some(BoxProblem::NonPositiveWidth));
        assert_eq!(box_problem([0.0, 0.0, 1.0, -1.0], 16, 8), Some(BoxProblem::NonPositiveHeight));
        assert_eq!(box_problem([-1.0, 0.0, 1.0, 1.0], 16, 8), Some(BoxProblem::LeftOfImage));
        assert_eq!(box_problem([0.0, -1.0, 1.0, 1.0], 16, 8), Some(BoxProblem::AboveImage));
        assert_eq!(box_problem([10.0, 0.0, 7.0, 1.0], 16, 8), Some(BoxProblem::PastRightEdge { width: 16 }));
        assert_eq!(box_problem([0.0, 4.0, 1.0, 4.1], 16, 8), Some(BoxProblem::PastBottomEdge { height: 8 }));
    }

    #[test]
    fn file_names_must_stay_inside_the_folder() {
        assert!(is_safe_relative("images/a/0_0_0.png"));
        assert!(is_safe_relative("./x.png"));
        assert!(!is_safe_relative("/etc/passwd"));
        assert!(!is_safe_relative("images/../../x.png"));
        assert!(!is_safe_relative(""));
        assert!(!is_safe_relative("..\\x.png"));
    }

    #[test]
    fn split_must_cover_every_scenario_once() {
        let names = ["a", "b", "c"];
        let s = |train: &[&str], test: &[&str]| SplitFile {
            train: train.iter().map(|n| n.to_string()).collect(),
            test: test.iter().map(|n| n.to_string()).collect(),
        };
        check_split(&s(&["a", "b"], &["c"]), &names).unwrap();
        assert!(matches!(
            check_split(&s(&["a", "b", "z"], &["c"]), &names),
            Err(DatasetError::UnknownSplitScenario { list: "train", .. })
        ));
        assert!(matches!(
            check_split(&s(&["a", "b"], &["c", "a"]), &names),
            Err(DatasetError::ScenarioInBothSplits { .. })
        ));
        assert!(matches!(
            check_split(&s(&["a", "a"], &["c"]), &names),
            Err(DatasetError::DuplicateSplitEntry { list: "train", .. })
        ));
        let err = check_split(&s(&["a"], &["c"]), &names).unwrap_err();
        assert!(matches!(&err, DatasetError::ScenarioNotInSplit { scenario, .. } if scenario == "b"));
    }

    #[test]
    fn unknown_keys_report_their_json_path() {
        let dir = tempfile::tempdir().unwrap();
        let c = coco(&["a", "b"]);
        write(dir.path(), &c, &split());
        let mut v = serde_json::to_value(&c).unwrap();
        v["images"][3]["camerra"] = serde_json::json!(1);
        std::fs::write(dir.path().join(ANNOTATIONS_FILE), v.to_string()).unwrap();
        let err = Dataset::load(dir.path()).unwrap_err();
        let DatasetError::JsonContent { file, path, .. } = &err else {
            panic!("wrong error: {err}");
        };
        assert_eq!((file.as_str(), path.as_str()), (ANNOTATIONS_FILE, "images[3].camerra"));
        std::fs::write(dir.path().join(ANNOTATIONS_FILE), "{\"images\": [").unwrap();
        assert!(matches!(Dataset::load(dir.path()).unwrap_err(), DatasetError::JsonSyntax { .. }));
        let good = serde_json::to_string(&c).unwrap();
        std::fs::write(dir.path().join(ANNOTATIONS_FILE), format!("{good} x")).unwrap();
        assert!(matches!(Dataset::load(dir.path()).unwrap_err(), DatasetError::JsonSyntax { .. }));
    }

    #[test]
    fn first_bad_image_is_reported_in_dataset_order() {
        let dir = tempfile::tempdir().unwrap();
        let c = coco(&["a", "b"]);
        write(dir.path(), &c, &split());
        // Break b's last image and a's second one: a's is reported, every time.
        std::fs::remove_file(dir.path().join(image_file_name("b", CameraState::new(1, 0, 1)))).unwrap();
        let a1 = dir.path().join(image_file_name("a", CameraState::new(0, 0, 1)));
        let bytes = std::fs::read(&a1).unwrap();
        std::fs::write(&a1, &bytes[..bytes.len() / 2]).unwrap();
        for _ in 0..3 {
            let err = Dataset::load(dir.path()).unwrap_err();
            assert!(
                matches!(&err, DatasetError::CorruptImage { file, image_id: 2, .. } if file == "images/a/0_0_1.png"),
                "{err}"
            );
        }
    }
}
