//! `world.json`, optional: what a dataset knows of its worlds beyond the images, for viewers.
//! The camera's horizontal field of view (so a recording can carry a camera calibration and
//! the images can be shown in a 3-D panel) and, per scenario, the target vehicles' 3-D boxes in
//! the target frame (origin at O, x at longitude 0, z up). No stage learns from it; the
//! generator writes it, and a user dataset may leave it out or give either part.
//!
//! ```json
//! {"camera": {"hfov_deg": 48.0},
//!  "scenarios": {"urban-01": {"vehicles": [
//!     {"instance_id": 1, "category_id": 1, "center_m": [3.1, -2.0, 0.75],
//!      "size_m": [4.5, 1.8, 1.5], "yaw_deg": 30.0}]}}}
//! ```

use super::coco::CocoCategory;
use super::load::DatasetError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The file's name in the dataset folder.
pub const WORLD_FILE: &str = "world.json";

/// The file.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldFile {
    /// The camera every image was taken with, where known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraInfo>,
    /// Per scenario name, its target vehicles (scenarios left out are unknown, not empty).
    #[serde(default)]
    pub scenarios: BTreeMap<String, ScenarioWorld>,
}

/// The camera.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraInfo {
    /// Horizontal field of view in degrees, in (0, 180): an ideal pinhole with square pixels
    /// and its principal point at the image centre.
    pub hfov_deg: f64,
}

/// One scenario's world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioWorld {
    /// Its target vehicles.
    pub vehicles: Vec<WorldVehicle>,
}

/// A target vehicle's 3-D bounding box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldVehicle {
    /// The `instance_id` its annotations carry, where they carry one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instance_id: Option<u64>,
    /// Its category (an id of `annotations.json`'s `categories`).
    pub category_id: u64,
    /// Centre of the box in metres, in the target frame.
    pub center_m: [f64; 3],
    /// Length (along its heading), width and height in metres, each > 0.
    pub size_m: [f64; 3],
    /// Heading in degrees from +x, counter-clockwise seen from above.
    pub yaw_deg: f64,
}

/// Checks `world` against the dataset's scenario names and categories.
// NOTE: DatasetError is large, as everywhere in the loader: built at most once per load.
#[allow(clippy::result_large_err)]
pub(crate) fn check_world(
    world: &WorldFile,
    scenarios: &[&str],
    categories: &[CocoCategory],
) -> Result<(), DatasetError> {
    let bad = |path: String, message: String| DatasetError::JsonContent { file: WORLD_FILE.into(), path, message };
    if let Some(c) = &world.camera
        && !(c.hfov_deg > 0.0 && c.hfov_deg < 180.0)
    {
        return Err(bad("camera.hfov_deg".into(), format!("{} is not in (0, 180) degrees", c.hfov_deg)));
    }
    for (name, sc) in &world.scenarios {
        if !scenarios.contains(&name.as_str()) {
            return Err(bad(format!("scenarios.{name}"), format!("no scenario `{name}` in annotations.json")));
        }
        for (i, v) in sc.vehicles.iter().enumerate() {
            let at = |field: &str| format!("scenarios.{name}.vehicles[{i}].{field}");
            if !categories.iter().any(|c| c.id == v.category_id) {
                return Err(bad(
                    at("category_id"),
                    format!("{} is not a category id of annotations.json", v.category_id),
                ));
            }
            if let Some(k) = v.size_m.iter().position(|s| !s.is_finite() || *s <= 0.0) {
                return Err(bad(format!("{}[{k}]", at("size_m")), format!("{} is not a size > 0 m", v.size_m[k])));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn categories() -> Vec<CocoCategory> {
        vec![CocoCategory { id: 1, name: "car".into(), supercategory: None }]
    }

    fn world(json: &str) -> WorldFile {
        serde_json::from_str(json).unwrap()
    }

    #[test]
    fn a_world_file_checks_its_scenarios_categories_sizes_and_field_of_view() {
        let ok = world(
            r#"{"camera": {"hfov_deg": 48}, "scenarios": {"a": {"vehicles": [
                {"category_id": 1, "center_m": [0, 0, 0.7], "size_m": [4, 2, 1.4], "yaw_deg": 10}]}}}"#,
        );
        check_world(&ok, &["a", "b"], &categories()).unwrap();
        check_world(&WorldFile::default(), &["a"], &categories()).unwrap();
        let msg = |w: &WorldFile| check_world(w, &["a"], &categories()).unwrap_err().to_string();
        let mut w = ok.clone();
        w.camera = Some(CameraInfo { hfov_deg: 180.0 });
        assert!(msg(&w).contains("world.json: at `camera.hfov_deg`: 180 is not in (0, 180)"), "{}", msg(&w));
        let mut w = ok.clone();
        w.scenarios.insert("zz".into(), ScenarioWorld { vehicles: vec![] });
        assert!(msg(&w).contains("`scenarios.zz`") && msg(&w).contains("no scenario `zz`"), "{}", msg(&w));
        let mut w = ok.clone();
        w.scenarios.get_mut("a").unwrap().vehicles[0].category_id = 9;
        assert!(msg(&w).contains("scenarios.a.vehicles[0].category_id"), "{}", msg(&w));
        let mut w = ok;
        w.scenarios.get_mut("a").unwrap().vehicles[0].size_m[2] = 0.0;
        assert!(msg(&w).contains("scenarios.a.vehicles[0].size_m[2]"), "{}", msg(&w));
        let e = serde_json::from_str::<WorldFile>(r#"{"camera": {"fov": 1}}"#).unwrap_err().to_string();
        assert!(e.contains("unknown field `fov`"), "{e}");
    }
}
