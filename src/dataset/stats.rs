//! Dataset statistics for `aod dataset inspect`: instances per class, box size per scale
//! (the paper's scale axis: nearer views give bigger boxes) and, per scenario, how occluded
//! the targets are in each view (the reason an active camera helps). Plain Rust, no tensors.
//!
//! Visibility and truncation are optional in the format (real datasets rarely have them);
//! the statistics built on them are `None` when no annotation carries them.

use super::Dataset;
use crate::grid::ViewGrid;
use crate::table::Table;
use serde::Serialize;
use std::collections::{BTreeMap, HashSet};

/// An instance counts as occluded when its visibility is below this.
pub const OCCLUDED_BELOW: f32 = 0.5;
/// A view counts as heavily occluded when at least this share (in percent) of its instances is occluded.
pub const HEAVY_VIEW_PERCENT: usize = 30;

/// Everything `aod dataset inspect` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DatasetStats {
    /// The view grid.
    pub grid: ViewGrid,
    /// Image width in pixels.
    pub image_width: u32,
    /// Image height in pixels.
    pub image_height: u32,
    /// Number of scenarios.
    pub n_scenarios: usize,
    /// Number of training scenarios.
    pub n_train_scenarios: usize,
    /// Number of validation scenarios.
    pub n_val_scenarios: usize,
    /// Number of test scenarios.
    pub n_test_scenarios: usize,
    /// Number of images.
    pub n_images: usize,
    /// Number of annotated instances (boxes) over all images.
    pub n_instances: usize,
    /// Mean number of instances per image.
    pub instances_per_image_mean: f64,
    /// Class names in category order.
    pub class_names: Vec<String>,
    /// Instances per class name.
    pub instances_per_class: BTreeMap<String, usize>,
    /// Distinct objects (scenario, `instance_id`) per class name and split; `None` unless
    /// every box has an `instance_id`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub objects_per_class: Option<BTreeMap<String, SplitCounts>>,
    /// Mean box height in pixels per class at the nearest scale (`None` for a class without boxes there).
    pub nearest_scale_mean_box_height_px: BTreeMap<String, Option<f64>>,
    /// Box sizes per scale, nearest first.
    pub per_scale: Vec<ScaleStats>,
    /// Images and boxes per brightness level, darkest first; empty for a space without
    /// brightness levels. `mean_luma` is filled by [`DatasetStats::measure_luma`].
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub per_brightness: Vec<BrightnessStats>,
    /// Per-scenario counts and occlusion, sorted by name.
    pub per_scenario: Vec<ScenarioStats>,
    /// Instances with visibility exactly 0 (fully hidden); `None` when no visibility is known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub n_hidden: Option<usize>,
    /// Instances cut by the image border; `None` when no truncation flag is known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub n_truncated: Option<usize>,
}

/// A count in each split.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct SplitCounts {
    /// In the training scenarios.
    pub train: usize,
    /// In the validation scenarios.
    pub val: usize,
    /// In the test scenarios.
    pub test: usize,
}

/// Box sizes at one distance.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScaleStats {
    /// Index into the grid's distances.
    pub scale_idx: usize,
    /// Camera distance in metres.
    pub distance_m: f64,
    /// Number of boxes.
    pub n_boxes: usize,
    /// Mean box width in pixels (`None` without boxes).
    pub mean_box_width_px: Option<f64>,
    /// Mean box height in pixels (`None` without boxes).
    pub mean_box_height_px: Option<f64>,
}

/// Images and boxes at one brightness level (Virtual Park's space).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BrightnessStats {
    /// Index into the grid's brightness levels.
    pub bright_idx: usize,
    /// The level's brightness factor.
    pub factor: f64,
    /// Number of images.
    pub n_images: usize,
    /// Number of boxes.
    pub n_boxes: usize,
    /// Mean luma (Rec. 601, 0 to 255) of the level's pixels; `None` until measured.
    pub mean_luma: Option<f64>,
}

/// One scenario's counts and occlusion.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScenarioStats {
    /// Scenario name.
    pub name: String,
    /// `train` or `test`.
    pub split: String,
    /// Number of images.
    pub n_images: usize,
    /// Number of instances over all its images.
    pub n_instances: usize,
    /// Number of distinct target objects: distinct `instance_id`s when every box has one,
    /// otherwise the most boxes in any one image.
    pub n_targets: usize,
    /// Whether `n_targets` counts `instance_id`s (true) or is the per-image maximum (false).
    pub targets_from_instance_ids: bool,
    /// Occlusion per view; `None` when no box of the scenario has a visibility.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub occlusion: Option<OcclusionStats>,
}

/// The share of occluded instances (visibility < [`OCCLUDED_BELOW`]) in each view of one
/// scenario, summarised over the views that have instances with a known visibility.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OcclusionStats {
    /// Views summarised (images with at least one instance of known visibility).
    pub n_views: usize,
    /// Smallest share in [0, 1].
    pub min_share: f64,
    /// Mean share in [0, 1].
    pub mean_share: f64,
    /// Largest share in [0, 1].
    pub max_share: f64,
    /// Views where no instance is occluded.
    pub n_views_unoccluded: usize,
    /// Views where at least [`HEAVY_VIEW_PERCENT`] % of the instances are occluded.
    pub n_views_heavily_occluded: usize,
}

/// The mean of `sum / n`, `None` for `n == 0`.
fn mean(sum: f64, n: usize) -> Option<f64> {
    (n > 0).then(|| sum / n as f64)
}

/// Occlusion of one scenario's views.
fn occlusion(scenario: &super::Scenario) -> Option<OcclusionStats> {
    let mut shares = Vec::new();
    let mut unoccluded = 0;
    let mut heavy = 0;
    for img in &scenario.images {
        let known: Vec<f32> = img.objects.iter().filter_map(|o| o.visibility).collect();
        if known.is_empty() {
            continue;
        }
        let occluded = known.iter().filter(|&&v| v < OCCLUDED_BELOW).count();
        if occluded == 0 {
            unoccluded += 1;
        }
        // Integer comparison: a share of exactly 30 % counts.
        if occluded * 100 >= HEAVY_VIEW_PERCENT * known.len() {
            heavy += 1;
        }
        shares.push(occluded as f64 / known.len() as f64);
    }
    let n_views = shares.len();
    Some(OcclusionStats {
        n_views,
        min_share: shares.iter().copied().reduce(f64::min)?,
        mean_share: mean(shares.iter().sum(), n_views)?,
        max_share: shares.iter().copied().reduce(f64::max)?,
        n_views_unoccluded: unoccluded,
        n_views_heavily_occluded: heavy,
    })
}

/// Computes the statistics of a loaded dataset.
pub fn dataset_stats(ds: &Dataset) -> DatasetStats {
    let n_classes = ds.categories.len();
    let n_scale = ds.grid.n_scale();
    let mut per_class = vec![0usize; n_classes];
    let mut nearest_height = vec![(0.0f64, 0usize); n_classes];
    // (sum w, sum h, n) per scale.
    let mut per_scale = vec![(0.0f64, 0.0f64, 0usize); n_scale];
    // (images, boxes) per brightness level.
    let mut per_bright = vec![(0usize, 0usize); if ds.grid.brightness.is_empty() { 0 } else { ds.grid.n_bright() }];
    let (mut n_visibility, mut n_hidden) = (0usize, 0usize);
    let (mut n_truncation, mut n_truncated) = (0usize, 0usize);
    let mut per_scenario = Vec::with_capacity(ds.scenarios.len());
    let mut objects = vec![SplitCounts::default(); n_classes];
    let mut every_box_has_id = true;
    for sc in &ds.scenarios {
        let mut ids = HashSet::new();
        let mut class_of_id = HashSet::new();
        let mut all_have_ids = true;
        let mut max_per_image = 0;
        let mut n_instances = 0;
        for img in &sc.images {
            max_per_image = max_per_image.max(img.objects.len());
            n_instances += img.objects.len();
            if let Some((n_img, n_box)) = per_bright.get_mut(img.camera.bright_idx) {
                *n_img += 1;
                *n_box += img.objects.len();
            }
            for o in &img.objects {
                let [_, _, w, h] = o.bbox.map(f64::from);
                // Classes come from the loader and index `categories`; the guards keep a
                // hand-built dataset with a bad index from panicking here.
                if let Some(c) = per_class.get_mut(o.class) {
                    *c += 1;
                }
                if img.camera.scale_idx == 0
                    && let Some((sum, n)) = nearest_height.get_mut(o.class)
                {
                    *sum += h;
                    *n += 1;
                }
                if let Some((sw, sh, n)) = per_scale.get_mut(img.camera.scale_idx) {
                    *sw += w;
                    *sh += h;
                    *n += 1;
                }
                if let Some(v) = o.visibility {
                    n_visibility += 1;
                    n_hidden += usize::from(v == 0.0);
                }
                if let Some(t) = o.truncated {
                    n_truncation += 1;
                    n_truncated += usize::from(t);
                }
                match o.instance_id {
                    Some(id) => {
                        ids.insert(id);
                        class_of_id.insert((o.class, id));
                    }
                    None => all_have_ids = false,
                }
            }
        }
        let from_ids = all_have_ids && n_instances > 0;
        every_box_has_id &= all_have_ids;
        let split = if ds.split.train.contains(&sc.name) {
            "train"
        } else if ds.split.val.contains(&sc.name) {
            "val"
        } else {
            "test"
        };
        for &(class, _) in &class_of_id {
            if let Some(c) = objects.get_mut(class) {
                *match split {
                    "train" => &mut c.train,
                    "val" => &mut c.val,
                    _ => &mut c.test,
                } += 1;
            }
        }
        per_scenario.push(ScenarioStats {
            name: sc.name.clone(),
            split: split.into(),
            n_images: sc.images.len(),
            n_instances,
            n_targets: if from_ids { ids.len() } else { max_per_image },
            targets_from_instance_ids: from_ids,
            occlusion: occlusion(sc),
        });
    }
    let n_images = ds.n_images();
    let n_instances: usize = per_class.iter().sum();
    let class_names: Vec<String> = ds.categories.iter().map(|c| c.name.clone()).collect();
    DatasetStats {
        grid: ds.grid.clone(),
        image_width: ds.width,
        image_height: ds.height,
        n_scenarios: ds.scenarios.len(),
        n_train_scenarios: ds.split.train.len(),
        n_val_scenarios: ds.split.val.len(),
        n_test_scenarios: ds.split.test.len(),
        n_images,
        n_instances,
        instances_per_image_mean: mean(n_instances as f64, n_images).unwrap_or(0.0),
        instances_per_class: class_names.iter().cloned().zip(per_class).collect(),
        objects_per_class: (every_box_has_id && n_instances > 0)
            .then(|| class_names.iter().cloned().zip(objects).collect()),
        nearest_scale_mean_box_height_px: class_names
            .iter()
            .cloned()
            .zip(nearest_height.iter().map(|&(sum, n)| mean(sum, n)))
            .collect(),
        class_names,
        per_scale: per_scale
            .iter()
            .enumerate()
            .map(|(scale_idx, &(sw, sh, n))| ScaleStats {
                scale_idx,
                distance_m: ds.grid.distances_m[scale_idx],
                n_boxes: n,
                mean_box_width_px: mean(sw, n),
                mean_box_height_px: mean(sh, n),
            })
            .collect(),
        per_brightness: per_bright
            .iter()
            .enumerate()
            .map(|(bright_idx, &(n_images, n_boxes))| BrightnessStats {
                bright_idx,
                factor: ds.grid.brightness[bright_idx],
                n_images,
                n_boxes,
                mean_luma: None,
            })
            .collect(),
        per_scenario,
        n_hidden: (n_visibility > 0).then_some(n_hidden),
        n_truncated: (n_truncation > 0).then_some(n_truncated),
    }
}

impl DatasetStats {
    /// Fills each brightness level's `mean_luma` from `ds`'s pixels (nothing to do without
    /// brightness levels).
    pub fn measure_luma(&mut self, ds: &Dataset) -> anyhow::Result<()> {
        for (level, luma) in self.per_brightness.iter_mut().zip(mean_luma_per_brightness(ds)?) {
            level.mean_luma = Some(luma);
        }
        Ok(())
    }
}

/// The mean luma (Rec. 601, 0 to 255) of every image at each brightness level of `ds`'s
/// space, decoding the images in parallel; empty for a space without brightness levels.
pub fn mean_luma_per_brightness(ds: &Dataset) -> anyhow::Result<Vec<f64>> {
    use anyhow::Context;
    use rayon::prelude::*;
    if ds.grid.brightness.is_empty() {
        return Ok(Vec::new());
    }
    let images: Vec<&super::ImageEntry> = ds.scenarios.iter().flat_map(|sc| &sc.images).collect();
    // (sum of luma over the pixels, pixels) per image.
    let sums = images
        .par_iter()
        .map(|img| {
            let path = ds.root.join(&img.file_name);
            let rgb = image::open(&path).with_context(|| format!("{}: cannot decode the image", path.display()))?;
            let rgb = rgb.to_rgb8();
            let sum: f64 =
                rgb.pixels().map(|p| 0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2])).sum();
            Ok((img.camera.bright_idx, sum, rgb.len() / 3))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut per_level = vec![(0.0f64, 0usize); ds.grid.n_bright()];
    for (b, sum, n) in sums {
        if let Some((s, count)) = per_level.get_mut(b) {
            *s += sum;
            *count += n;
        }
    }
    Ok(per_level.into_iter().map(|(s, n)| mean(s, n).unwrap_or(0.0)).collect())
}

/// `1 state`, `3 states`.
fn count(n: usize, noun: &str) -> String {
    if n == 1 { format!("{n} {noun}") } else { format!("{n} {noun}s") }
}

/// `12.3` or `-` when unknown.
fn one_decimal(v: Option<f64>) -> String {
    v.map_or_else(|| "-".into(), |v| format!("{v:.1}"))
}

/// `12.3%`.
fn percent(share: f64) -> String {
    format!("{:.1}%", 100.0 * share)
}

impl DatasetStats {
    /// The statistics as readable text tables (what `aod dataset inspect` prints).
    pub fn tables(&self) -> String {
        let g = &self.grid;
        let mut out = String::new();
        let per_scenario =
            self.n_images.checked_div(self.n_scenarios).map_or_else(String::new, |n| format!(", {n} per scenario"));
        out.push_str(&format!(
            "grid       {}{} x {}{} x {}{} = {}\n",
            count(g.n_lon(), "longitude"),
            if g.wrap_longitude { " (full circle)" } else { "" },
            count(g.n_lat(), "latitude"),
            if g.nadir { " (the last the nadir, one view)" } else { "" },
            count(g.n_scale(), "distance"),
            if g.brightness.is_empty() {
                String::new()
            } else {
                format!(" x {}", count(g.n_bright(), "brightness level"))
            },
            count(g.len(), "state")
        ));
        out.push_str(&format!(
            "scenarios  {} ({} train, {} val, {} test)\n",
            self.n_scenarios, self.n_train_scenarios, self.n_val_scenarios, self.n_test_scenarios
        ));
        out.push_str(&format!(
            "images     {} of {}x{} px{per_scenario}\n",
            self.n_images, self.image_width, self.image_height
        ));
        out.push_str(&format!("instances  {} ({:.2} per image)\n", self.n_instances, self.instances_per_image_mean));
        if let Some(n) = self.n_hidden {
            out.push_str(&format!("hidden     {n} (visibility 0)\n"));
        }
        if let Some(n) = self.n_truncated {
            out.push_str(&format!("truncated  {n} (cut by the image border)\n"));
        }

        let nearest = g.distances_m.first().map_or_else(String::new, |d| format!("mean h @ {d} m (px)"));
        let rows: Vec<Vec<String>> = self
            .class_names
            .iter()
            .map(|name| {
                let n = self.instances_per_class.get(name).copied().unwrap_or(0);
                let share = if self.n_instances > 0 { n as f64 / self.n_instances as f64 } else { 0.0 };
                let h = self.nearest_scale_mean_box_height_px.get(name).copied().flatten();
                let objects = match self.objects_per_class.as_ref().and_then(|m| m.get(name)) {
                    Some(c) => format!("{} / {} / {}", c.train, c.val, c.test),
                    None => "-".into(),
                };
                vec![name.clone(), n.to_string(), percent(share), one_decimal(h), objects]
            })
            .collect();
        out.push_str("\ninstances per class\n");
        let header = ["class", "instances", "share", &nearest, "objects train / val / test"];
        out.push_str(&Table::new(header).align_right(&[false, true, true, true, true]).with_rows(&rows).text());

        let rows: Vec<Vec<String>> = self
            .per_scale
            .iter()
            .map(|s| {
                vec![
                    s.scale_idx.to_string(),
                    format!("{}", s.distance_m),
                    s.n_boxes.to_string(),
                    one_decimal(s.mean_box_width_px),
                    one_decimal(s.mean_box_height_px),
                ]
            })
            .collect();
        out.push_str("\nbox size per scale\n");
        out.push_str(
            &Table::new(["scale", "distance (m)", "boxes", "mean w (px)", "mean h (px)"])
                .align_right(&[true; 5])
                .with_rows(&rows)
                .text(),
        );

        if !self.per_brightness.is_empty() {
            let rows: Vec<Vec<String>> = self
                .per_brightness
                .iter()
                .map(|b| {
                    vec![
                        b.bright_idx.to_string(),
                        format!("{}", b.factor),
                        b.n_images.to_string(),
                        b.n_boxes.to_string(),
                        one_decimal(b.mean_luma),
                    ]
                })
                .collect();
            out.push_str("\nimages per brightness level\n");
            out.push_str(
                &Table::new(["level", "factor", "images", "boxes", "mean luma (0-255)"])
                    .align_right(&[true; 5])
                    .with_rows(&rows)
                    .text(),
            );
        }

        let heavy = format!("views >= {HEAVY_VIEW_PERCENT}%");
        let rows: Vec<Vec<String>> = self
            .per_scenario
            .iter()
            .map(|s| {
                let mut row = vec![
                    s.name.clone(),
                    s.split.clone(),
                    s.n_images.to_string(),
                    s.n_instances.to_string(),
                    s.n_targets.to_string(),
                ];
                match &s.occlusion {
                    Some(o) => row.extend([
                        percent(o.min_share),
                        percent(o.mean_share),
                        percent(o.max_share),
                        o.n_views_unoccluded.to_string(),
                        o.n_views_heavily_occluded.to_string(),
                    ]),
                    None => row.extend(std::iter::repeat_n("-".to_string(), 5)),
                }
                row
            })
            .collect();
        // A view is a state here: with brightness levels, each geometric view counts once per level.
        let levels = if g.brightness.is_empty() {
            String::new()
        } else {
            format!("; a view at each of its {} brightness levels counts once per level", g.n_bright())
        };
        out.push_str(&format!(
            "\nocclusion per scenario (share of instances with visibility < {OCCLUDED_BELOW} in each view{levels})\n"
        ));
        out.push_str(
            &Table::new([
                "scenario",
                "split",
                "images",
                "instances",
                "targets",
                "min",
                "mean",
                "max",
                "views at 0",
                &heavy,
            ])
            .align_right(&[false, false, true, true, true, true, true, true, true, true])
            .with_rows(&rows)
            .text(),
        );
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::coco::{CocoCategory, SplitFile};
    use crate::dataset::{GtObject, ImageEntry, Scenario};

    fn obj(class: usize, h: f32, vis: Option<f32>, id: Option<u64>) -> GtObject {
        GtObject {
            class,
            bbox: [0.0, 0.0, 2.0 * h, h],
            visibility: vis,
            truncated: vis.map(|v| v == 1.0),
            instance_id: id,
        }
    }

    /// 2 longitudes x 1 latitude x 2 distances; scenario `a` has visibility and ids, `b` has neither.
    fn dataset() -> Dataset {
        let grid = ViewGrid {
            longitudes_deg: vec![0.0, 90.0],
            wrap_longitude: false,
            latitudes_deg: vec![45.0],
            distances_m: vec![40.0, 80.0],
            nadir: false,
            brightness: Vec::new(),
        };
        let objects_a = [
            // (0,0,0): 1 of 2 occluded = 50 %
            vec![obj(0, 10.0, Some(1.0), Some(1)), obj(1, 20.0, Some(0.2), Some(2))],
            // (0,0,1): none occluded
            vec![obj(0, 5.0, Some(0.9), Some(1))],
            // (1,0,0): 1 of 4 occluded = 25 %, one fully hidden
            vec![
                obj(0, 12.0, Some(0.0), Some(1)),
                obj(0, 12.0, Some(0.6), Some(3)),
                obj(0, 12.0, Some(0.6), Some(4)),
                obj(1, 12.0, Some(0.6), Some(2)),
            ],
            // (1,0,1): no boxes
            vec![],
        ];
        let images = |objects: Vec<Vec<GtObject>>, name: &str| -> Vec<ImageEntry> {
            objects
                .into_iter()
                .enumerate()
                .map(|(i, objects)| {
                    let camera = grid.state_at(i).unwrap();
                    ImageEntry { id: i as u64, file_name: format!("{name}/{i}.png"), camera, objects }
                })
                .collect()
        };
        let objects_b = vec![
            vec![obj(1, 30.0, None, None)],
            vec![obj(1, 3.0, None, None), obj(1, 3.0, None, None)],
            vec![],
            vec![obj(0, 3.0, None, None)],
        ];
        Dataset {
            root: "/nowhere".into(),
            grid: grid.clone(),
            categories: ["car", "bus"]
                .iter()
                .enumerate()
                .map(|(i, n)| CocoCategory { id: i as u64 + 1, name: n.to_string(), supercategory: None })
                .collect(),
            split: SplitFile { train: vec!["a".into()], val: vec![], test: vec!["b".into()] },
            width: 64,
            height: 32,
            world: Default::default(),
            scenarios: vec![
                Scenario { name: "a".into(), images: images(objects_a.to_vec(), "a") },
                Scenario { name: "b".into(), images: images(objects_b, "b") },
            ],
        }
    }

    #[test]
    fn counts_per_class_scale_and_split() {
        let s = dataset_stats(&dataset());
        assert_eq!((s.n_scenarios, s.n_train_scenarios, s.n_test_scenarios), (2, 1, 1));
        assert_eq!((s.n_images, s.n_instances), (8, 11));
        assert_eq!(s.instances_per_image_mean, 11.0 / 8.0);
        assert_eq!(s.instances_per_class["car"], 6);
        assert_eq!(s.instances_per_class["bus"], 5);
        assert_eq!(s.class_names, ["car", "bus"]);
        // Scale 0 holds a's images 0 and 2 and b's images 0 and 2 (flat index = lon * 2 + scale).
        assert_eq!(s.per_scale[0].n_boxes, 2 + 4 + 1);
        let h0 = (10.0 + 20.0 + 4.0 * 12.0 + 30.0) / 7.0;
        assert!((s.per_scale[0].mean_box_height_px.unwrap() - h0).abs() < 1e-9);
        assert!((s.per_scale[0].mean_box_width_px.unwrap() - 2.0 * h0).abs() < 1e-9);
        assert_eq!(s.per_scale[1].n_boxes, 1 + 2 + 1);
        assert_eq!(s.per_scale[1].distance_m, 80.0);
        assert_eq!(s.nearest_scale_mean_box_height_px["car"], Some((10.0 + 36.0) / 4.0));
        assert_eq!(s.nearest_scale_mean_box_height_px["bus"], Some((20.0 + 12.0 + 30.0) / 3.0));
        // Only scenario a has visibility: one hidden (visibility 0), one fully visible (truncated flag).
        assert_eq!(s.n_hidden, Some(1));
        assert_eq!(s.n_truncated, Some(1));
    }

    #[test]
    fn targets_and_occlusion_per_scenario() {
        let s = dataset_stats(&dataset());
        let a = &s.per_scenario[0];
        assert_eq!((a.name.as_str(), a.split.as_str()), ("a", "train"));
        assert_eq!((a.n_images, a.n_instances, a.n_targets), (4, 7, 4));
        assert!(a.targets_from_instance_ids);
        let o = a.occlusion.as_ref().unwrap();
        // Three views have boxes: 50 %, 0 %, 25 %.
        assert_eq!(o.n_views, 3);
        assert_eq!((o.min_share, o.max_share), (0.0, 0.5));
        assert!((o.mean_share - 0.25).abs() < 1e-12);
        assert_eq!((o.n_views_unoccluded, o.n_views_heavily_occluded), (1, 1));
        let b = &s.per_scenario[1];
        assert_eq!(b.split, "test");
        // No instance ids: the most boxes in one image.
        assert_eq!((b.n_targets, b.targets_from_instance_ids), (2, false));
        assert_eq!(b.occlusion, None);
    }

    #[test]
    fn objects_per_class_count_distinct_ids_per_split() {
        // Scenario b has no instance ids: the per-class object counts are unknown.
        assert_eq!(dataset_stats(&dataset()).objects_per_class, None);
        let mut ds = dataset();
        ds.scenarios.remove(1);
        ds.split = SplitFile { train: vec!["a".into()], val: vec![], test: vec![] };
        let objects = dataset_stats(&ds).objects_per_class.unwrap();
        // Scenario a: cars 1, 3, 4 and bus 2, every one in training.
        assert_eq!(objects["car"], SplitCounts { train: 3, val: 0, test: 0 });
        assert_eq!(objects["bus"], SplitCounts { train: 1, val: 0, test: 0 });
    }

    #[test]
    fn missing_visibility_is_omitted_not_zero() {
        let mut ds = dataset();
        ds.scenarios.remove(0);
        ds.split.train.clear();
        let s = dataset_stats(&ds);
        assert_eq!((s.n_hidden, s.n_truncated), (None, None));
        let json = serde_json::to_value(&s).unwrap();
        assert!(json.get("n_hidden").is_none());
        assert!(json["per_scenario"][0].get("occlusion").is_none());
        assert_eq!(json["instances_per_class"]["bus"], 3);
        let tables = s.tables();
        assert!(!tables.contains("hidden"), "{tables}");
        let b_row = tables.lines().find(|l| l.starts_with("b ")).unwrap();
        assert!(b_row.contains("test") && b_row.ends_with('-'), "{tables}");
    }

    #[test]
    fn a_share_of_exactly_thirty_percent_is_heavy() {
        let mut ds = dataset();
        let mut objects: Vec<GtObject> = (0..7).map(|_| obj(0, 4.0, Some(0.9), None)).collect();
        objects.extend((0..3).map(|_| obj(0, 4.0, Some(0.1), None)));
        ds.scenarios[0].images[3].objects = objects;
        let o = dataset_stats(&ds).per_scenario[0].occlusion.clone().unwrap();
        assert_eq!((o.n_views, o.n_views_heavily_occluded), (4, 2));
        // One box without an id: targets fall back to the per-image maximum.
        assert_eq!(dataset_stats(&ds).per_scenario[0].n_targets, 10);
    }

    #[test]
    fn brightness_levels_count_their_images_and_measure_their_luma() {
        let dir = tempfile::tempdir().unwrap();
        let mut ds = dataset();
        ds.root = dir.path().to_path_buf();
        ds.grid.brightness = vec![0.5, 1.0];
        // 2 views x 2 distances x 2 levels: scenario `a`'s 4 images copied at the second level.
        let grid = ds.grid.clone();
        for sc in &mut ds.scenarios {
            let old = std::mem::take(&mut sc.images);
            sc.images = (0..grid.len())
                .map(|i| {
                    let camera = grid.state_at(i).unwrap();
                    let src = &old[(i / 2) % old.len()];
                    let file_name = format!("{}/{i}.png", sc.name);
                    // Luma of a grey pixel is its value: 40 at the first level, 200 at the second.
                    let v = if camera.bright_idx == 0 { 40 } else { 200 };
                    let path = dir.path().join(&file_name);
                    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
                    image::RgbImage::from_pixel(4, 2, image::Rgb([v, v, v])).save(&path).unwrap();
                    ImageEntry { id: i as u64, file_name, camera, objects: src.objects.clone() }
                })
                .collect();
        }
        let mut s = dataset_stats(&ds);
        let counts: Vec<(usize, f64, usize, usize)> =
            s.per_brightness.iter().map(|b| (b.bright_idx, b.factor, b.n_images, b.n_boxes)).collect();
        assert_eq!(counts, [(0, 0.5, 8, 11), (1, 1.0, 8, 11)]);
        assert!(s.per_brightness.iter().all(|b| b.mean_luma.is_none()));
        s.measure_luma(&ds).unwrap();
        let luma: Vec<f64> = s.per_brightness.iter().map(|b| b.mean_luma.unwrap()).collect();
        assert!((luma[0] - 40.0).abs() < 1e-6 && (luma[1] - 200.0).abs() < 1e-6, "{luma:?}");
        let t = s.tables();
        assert!(t.contains("images per brightness level") && t.contains("once per level"), "{t}");
        // A missing image is named.
        std::fs::remove_file(dir.path().join("a/3.png")).unwrap();
        let err = format!("{:#}", s.measure_luma(&ds).unwrap_err());
        assert!(err.contains("a/3.png"), "{err}");
        // Without brightness levels: no table, nothing to measure.
        let plain = dataset_stats(&dataset());
        assert!(plain.per_brightness.is_empty() && !plain.tables().contains("brightness"));
    }

    #[test]
    fn tables_show_every_section() {
        let t = dataset_stats(&dataset()).tables();
        for needle in [
            "scenarios  2 (1 train, 0 val, 1 test)",
            "images     8 of 64x32 px, 4 per scenario",
            "mean h @ 40 m (px)",
            "box size per scale",
            "views >= 30%",
            "hidden     1",
        ] {
            assert!(t.contains(needle), "{needle:?} missing in\n{t}");
        }
        // a: 0 %, 25 %, 50 %; 1 view at 0 and 1 view >= 30 %.
        let a_row = t.lines().find(|l| l.starts_with("a ")).unwrap();
        assert!(a_row.contains("0.0%  25.0%  50.0%"), "{a_row}");
        assert!(a_row.ends_with(" 1"), "{a_row}");
    }
}
