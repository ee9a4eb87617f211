//! The checks of `annotations.json` and `split.json` once parsed: ids, file names, camera
//! states, sizes and coverage of the grid (`images`), categories, boxes and visibilities
//! (`annotations`), and the train/test split. Each returns the first problem in file order.

use super::{BoxProblem, DatasetError};
use crate::dataset::GtObject;
use crate::dataset::coco::{ANNOTATIONS_FILE, CocoAnnotation, CocoFile, CocoImage, SPLIT_FILE, SplitFile};
use crate::grid::{CameraState, ViewGrid};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Component, Path};

/// Slack, in pixels, allowed when checking that a box lies inside its image (float round-off).
pub const BOX_TOLERANCE_PX: f64 = 1e-3;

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
pub(super) fn check_images(coco: &CocoFile, grid: &ViewGrid) -> Result<BTreeMap<String, Vec<usize>>, DatasetError> {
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
pub(super) fn check_annotations(coco: &CocoFile) -> Result<Vec<Vec<GtObject>>, DatasetError> {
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

/// Checks that the split names every scenario exactly once, in `train`, `val` or `test`.
pub(super) fn check_split(split: &SplitFile, scenarios: &[&str]) -> Result<(), DatasetError> {
    let file = || SPLIT_FILE.to_string();
    let known: HashSet<&str> = scenarios.iter().copied().collect();
    let mut side: HashMap<&str, &'static str> = HashMap::new();
    for (list, names) in [("train", &split.train), ("val", &split.val), ("test", &split.test)] {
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
                Some(first) => {
                    return Err(DatasetError::ScenarioInBothSplits {
                        file: file(),
                        scenario: name.clone(),
                        first,
                        second: list,
                    });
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

#[cfg(test)]
mod tests {
    use super::*;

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
            val: vec![],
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
}
