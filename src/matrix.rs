//! The mAP matrix of Section III-D: `M[scenario][lon][lat][scale]` (on a product grid; on
//! DCCL's spaces, with a nadir or brightness levels, one flat list per scenario in
//! [`ViewGrid::index_of`] order) = mAP@0.5 of the frozen detector on that one image (the metric of `metrics::image_map50`; an image without ground
//! truth scores 0). Saved as `map_matrix.json` in the cache folder (and in the held-out
//! environment's), which A-star, the environment and the oracle read. It sits below `cache` and
//! `planning`, which both use it.

use crate::dataset::coco::SplitFile;
use crate::grid::{CameraState, ViewGrid};
use anyhow::{Result, bail};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// `map_matrix.json` (field names are a stable interface).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapMatrix {
    /// The view grid, as `grid.json` holds it.
    pub grid: ViewGrid,
    /// Per scenario, `[[[m per scale] per lat] per lon]` on a product grid, else flat.
    pub scenarios: BTreeMap<String, ScenarioValues>,
    /// The dataset's train/test split, when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub split: Option<SplitFile>,
    /// Checksum of the detector weights the matrix was computed with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detector_checksum: Option<String>,
    /// Checksum of the dataset's annotations, grid and split.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dataset_checksum: Option<String>,
}

/// One scenario's values as `map_matrix.json` holds them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ScenarioValues {
    /// A product grid's `[[[m per scale] per lat] per lon]`.
    Nested(Vec<Vec<Vec<f64>>>),
    /// The values of any other space, in [`ViewGrid::index_of`] order.
    Flat(Vec<f64>),
}

impl MapMatrix {
    /// A matrix from flat per-scenario values (in [`ViewGrid::index_of`] order).
    pub fn from_flat(grid: ViewGrid, flat: BTreeMap<String, Vec<f64>>) -> Self {
        let scenarios = flat
            .into_iter()
            .map(|(name, m)| {
                if !grid.is_product() {
                    return (name, ScenarioValues::Flat(m));
                }
                let nested = (0..grid.n_lon())
                    .map(|lon| {
                        (0..grid.n_lat())
                            .map(|lat| {
                                (0..grid.n_scale())
                                    .map(|k| m[grid.index_of(CameraState::new(lon, lat, k)).expect("on the grid")])
                                    .collect()
                            })
                            .collect()
                    })
                    .collect();
                (name, ScenarioValues::Nested(nested))
            })
            .collect();
        Self { grid, scenarios, split: None, detector_checksum: None, dataset_checksum: None }
    }

    /// Loads and checks `path`: the grid is valid and every scenario has one finite value in
    /// [0, 1] per state.
    pub fn load(path: &Path) -> Result<Self> {
        let m: MapMatrix = crate::fsutil::read_json_file(path)?;
        m.check().map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        Ok(m)
    }

    /// Checks the shapes and values against the grid.
    pub fn check(&self) -> Result<()> {
        let g = &self.grid;
        if let Err(problem) = g.validate() {
            bail!("`grid`: {problem}");
        }
        if self.scenarios.is_empty() {
            bail!("`scenarios` is empty: expected at least one scenario");
        }
        for (name, values) in &self.scenarios {
            let lons = match (values, g.is_product()) {
                (ScenarioValues::Nested(lons), true) => lons,
                (ScenarioValues::Flat(m), false) => {
                    if m.len() != g.len() {
                        bail!("`scenarios.{name}` has {} values; the grid has {} states", m.len(), g.len());
                    }
                    if let Some(k) = m.iter().position(|v| !(0.0..=1.0).contains(v)) {
                        bail!("`scenarios.{name}[{k}]` is {}: expected an mAP in [0, 1]", m[k]);
                    }
                    continue;
                }
                (ScenarioValues::Flat(_), true) => {
                    bail!(
                        "`scenarios.{name}` is a flat list; on a product grid it is [[[m per scale] per lat] per lon]"
                    )
                }
                (ScenarioValues::Nested(_), false) => bail!(
                    "`scenarios.{name}` is nested by longitude; the grid has a nadir or brightness levels, so it is a flat list of {} values in state order",
                    g.len()
                ),
            };
            if lons.len() != g.n_lon() {
                bail!("`scenarios.{name}` has {} longitudes; the grid has {}", lons.len(), g.n_lon());
            }
            for (i, lats) in lons.iter().enumerate() {
                if lats.len() != g.n_lat() {
                    bail!("`scenarios.{name}[{i}]` has {} latitudes; the grid has {}", lats.len(), g.n_lat());
                }
                for (j, scales) in lats.iter().enumerate() {
                    if scales.len() != g.n_scale() {
                        bail!(
                            "`scenarios.{name}[{i}][{j}]` has {} distances; the grid has {}",
                            scales.len(),
                            g.n_scale()
                        );
                    }
                    if let Some(k) = scales.iter().position(|v| !(0.0..=1.0).contains(v)) {
                        bail!("`scenarios.{name}[{i}][{j}][{k}]` is {}: expected an mAP in [0, 1]", scales[k]);
                    }
                }
            }
        }
        Ok(())
    }

    /// One scenario's values, flat in [`ViewGrid::index_of`] order.
    pub fn flat(&self, scenario: &str) -> Result<Vec<f64>> {
        let lons = match self.scenarios.get(scenario) {
            None => bail!("the mAP matrix has no scenario `{scenario}`"),
            Some(ScenarioValues::Flat(m)) if m.len() == self.grid.len() => return Ok(m.clone()),
            Some(ScenarioValues::Flat(m)) => {
                bail!("the mAP matrix of `{scenario}` has {} values for {} states", m.len(), self.grid.len())
            }
            Some(ScenarioValues::Nested(lons)) => lons,
        };
        let g = &self.grid;
        let mut out = vec![f64::NAN; g.len()];
        for s in g.states() {
            let v = lons
                .get(s.lon_idx)
                .and_then(|l| l.get(s.lat_idx))
                .and_then(|l| l.get(s.scale_idx))
                .ok_or_else(|| anyhow::anyhow!("the mAP matrix of `{scenario}` has no entry for state {s}"))?;
            out[g.index_of(s).expect("on the grid")] = *v;
        }
        Ok(out)
    }

    /// `train`, `val`, `test`, or `unknown` when the matrix has no split or the name is in none.
    pub fn split_of(&self, scenario: &str) -> &'static str {
        match &self.split {
            Some(s) if s.train.iter().any(|n| n == scenario) => "train",
            Some(s) if s.val.iter().any(|n| n == scenario) => "val",
            Some(s) if s.test.iter().any(|n| n == scenario) => "test",
            _ => "unknown",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nested(m: &mut MapMatrix) -> &mut Vec<Vec<Vec<f64>>> {
        match m.scenarios.get_mut("a").unwrap() {
            ScenarioValues::Nested(lons) => lons,
            ScenarioValues::Flat(_) => panic!("a product grid's matrix is nested"),
        }
    }

    #[test]
    fn flat_and_nested_agree_and_bad_shapes_are_named() {
        let grid = ViewGrid::quarter_hemisphere();
        let flat: Vec<f64> = (0..grid.len()).map(|i| i as f64 / grid.len() as f64).collect();
        let mut m = MapMatrix::from_flat(grid.clone(), BTreeMap::from([("a".to_string(), flat.clone())]));
        assert_eq!(m.flat("a").unwrap(), flat);
        let s = CameraState::new(3, 1, 2);
        assert_eq!(nested(&mut m)[3][1][2], flat[grid.index_of(s).unwrap()]);
        m.check().unwrap();
        assert!(m.flat("b").is_err());

        let mut bad = m.clone();
        nested(&mut bad)[1].pop();
        assert!(bad.check().unwrap_err().to_string().contains("`scenarios.a[1]` has 1 latitudes"));
        let mut bad = m.clone();
        nested(&mut bad)[0][0][4] = f64::NAN;
        assert!(bad.check().unwrap_err().to_string().contains("expected an mAP in [0, 1]"));
    }

    #[test]
    fn dccl_spaces_keep_a_flat_list_that_round_trips_through_json() {
        for grid in [ViewGrid::small_airport(), ViewGrid::virtual_park()] {
            let flat: Vec<f64> = (0..grid.len()).map(|i| i as f64 / grid.len() as f64).collect();
            let m = MapMatrix::from_flat(grid.clone(), BTreeMap::from([("a".to_string(), flat.clone())]));
            assert!(matches!(m.scenarios["a"], ScenarioValues::Flat(_)));
            m.check().unwrap();
            let back: MapMatrix = serde_json::from_str(&serde_json::to_string(&m).unwrap()).unwrap();
            assert_eq!((back.flat("a").unwrap(), &back), (flat.clone(), &m));
            // A list of the wrong length, or a nested one, is refused with the reason.
            let mut bad = m.clone();
            bad.scenarios.insert("a".into(), ScenarioValues::Flat(flat[1..].to_vec()));
            assert!(bad.check().unwrap_err().to_string().contains("values; the grid has"));
            bad.scenarios.insert("a".into(), ScenarioValues::Nested(vec![vec![vec![0.5]]]));
            assert!(bad.check().unwrap_err().to_string().contains("a flat list"));
        }
        // A product grid's matrix is never flat.
        let mut m = MapMatrix::from_flat(ViewGrid::carla_aod(), BTreeMap::from([("a".into(), vec![0.5; 120])]));
        m.scenarios.insert("a".into(), ScenarioValues::Flat(vec![0.5; 120]));
        assert!(m.check().unwrap_err().to_string().contains("on a product grid"));
    }
}
