//! Expert paths (Section III-D): Algorithm 1's A-star over each scenario's mAP matrix, from
//! every start state, as the `experts.json` that behaviour cloning reads.

pub mod astar;

use crate::grid::{Action, CameraState};
use crate::matrix::MapMatrix;
use anyhow::{Result, bail};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::fmt::Write;

/// One expert path, as `experts.json` stores it (field names are a stable interface).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpertPath {
    /// Scenario name.
    pub scenario: String,
    /// `train` or `test`: the scenario's split.
    pub split: String,
    /// The start state as [lon_idx, lat_idx, scale_idx].
    pub start: [usize; 3],
    /// E0, the endpoint the path leads to, as [lon_idx, lat_idx, scale_idx].
    pub endpoint: [usize; 3],
    /// Every state from the start to the endpoint, both included.
    pub states: Vec<[usize; 3]>,
    /// The moves between consecutive states, then `stop` (one per state).
    pub actions: Vec<Action>,
    /// M along the path, one per state.
    pub map: Vec<f64>,
    /// The path's A-star cost: the sum of max(0, M(E0) - M(P)) over the states after the start.
    pub cost: f64,
}

/// A state as `[lon_idx, lat_idx, scale_idx]`.
pub fn state_triple(s: CameraState) -> [usize; 3] {
    [s.lon_idx, s.lat_idx, s.scale_idx]
}

/// A `[lon_idx, lat_idx, scale_idx]` triple as a state.
pub fn triple_state(t: [usize; 3]) -> CameraState {
    CameraState::new(t[0], t[1], t[2])
}

/// The expert from every start state of every scenario of `matrix` (scenario order, then flat
/// state order).
pub fn plan_all(matrix: &MapMatrix) -> Result<Vec<ExpertPath>> {
    let grid = &matrix.grid;
    let mut out = Vec::with_capacity(matrix.scenarios.len() * grid.len());
    for name in matrix.scenarios.keys() {
        let m = matrix.flat(name)?;
        if let Some(i) = m.iter().position(|v| !v.is_finite()) {
            bail!("map matrix: scenario {name} has a non-finite mAP {} at state {}", m[i], i);
        }
        let split = matrix.split_of(name).to_string();
        let paths: Vec<ExpertPath> = grid
            .states()
            .collect::<Vec<_>>()
            .par_iter()
            .map(|&start| {
                let plan = astar::plan_expert(grid, &m, start);
                ExpertPath {
                    scenario: name.clone(),
                    split: split.clone(),
                    start: state_triple(start),
                    endpoint: state_triple(plan.endpoint),
                    states: plan.states.iter().copied().map(state_triple).collect(),
                    map: plan
                        .states
                        .iter()
                        .map(|&s| m[grid.index_of(s).expect("path states lie on the grid")])
                        .collect(),
                    actions: plan.actions,
                    cost: plan.cost,
                }
            })
            .collect();
        out.extend(paths);
    }
    Ok(out)
}

/// The summary of a set of expert paths.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ExpertSummary {
    /// Number of paths.
    pub n_paths: usize,
    /// Mean number of moves (actions before `stop`).
    pub mean_moves: f64,
    /// Mean of M(endpoint) - M(start).
    pub mean_map_gain: f64,
    /// Share of starts that are already an endpoint (their path is `[stop]`).
    pub share_at_endpoint: f64,
}

/// Summarises `paths`.
pub fn summarise(paths: &[ExpertPath]) -> ExpertSummary {
    let n = paths.len().max(1) as f64;
    ExpertSummary {
        n_paths: paths.len(),
        mean_moves: paths.iter().map(|p| p.actions.len() - 1).sum::<usize>() as f64 / n,
        mean_map_gain: paths.iter().map(|p| p.map.last().unwrap_or(&0.0) - p.map.first().unwrap_or(&0.0)).sum::<f64>()
            / n,
        share_at_endpoint: paths.iter().filter(|p| p.actions.len() == 1).count() as f64 / n,
    }
}

/// One scenario's matrix as text: a longitude x latitude table per distance, Algorithm 1's
/// endpoints starred.
pub fn matrix_table(matrix: &MapMatrix, scenario: &str) -> Result<String> {
    let m = matrix.flat(scenario)?;
    let g = &matrix.grid;
    let mut out = String::new();
    let best = astar::endpoints(&m, astar::N_ENDPOINTS);
    let _ = writeln!(
        out,
        "{scenario} ({}): per-image mAP@0.5, rows latitude, columns longitude; * = one of the {} endpoints",
        matrix.split_of(scenario),
        best.len()
    );
    for k in 0..g.n_scale() {
        let _ = writeln!(out, "\ndistance {} m", g.distances_m[k]);
        let _ = write!(out, "{:>8}", "lat\\lon");
        for lon in &g.longitudes_deg {
            let _ = write!(out, "{:>8}", format!("{lon}"));
        }
        let _ = writeln!(out);
        for lat in (0..g.n_lat()).rev() {
            let _ = write!(out, "{:>8}", format!("{}", g.latitudes_deg[lat]));
            for lon in 0..g.n_lon() {
                let i = g.index_of(CameraState::new(lon, lat, k)).expect("on the grid");
                let mark = if best.contains(&i) { "*" } else { " " };
                let _ = write!(out, "{:>7.3}{mark}", m[i]);
            }
            let _ = writeln!(out);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::ViewGrid;
    use std::collections::BTreeMap;

    #[test]
    fn the_matrix_table_shows_every_distance_and_stars_the_endpoints() {
        let grid = ViewGrid::quarter_hemisphere();
        let flat: Vec<f64> = (0..grid.len()).map(|i| i as f64 / grid.len() as f64).collect();
        let m = MapMatrix::from_flat(grid.clone(), BTreeMap::from([("a".to_string(), flat)]));
        let t = matrix_table(&m, "a").unwrap();
        assert!(t.contains("distance 80 m"), "{t}");
        assert_eq!(t.matches('*').count(), astar::N_ENDPOINTS + 1, "{t}"); // + the legend's
        assert!(matrix_table(&m, "b").is_err());
    }
}
