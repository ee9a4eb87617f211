//! The discretised view grid of Section III-B: the camera sits on a hemisphere around the
//! target area O, always looking at O, at one of `longitudes x latitudes x distances` states.
//! Seven actions move it one cell (up/down = latitude +/-, left/right = longitude -/+,
//! forward/backward = distance -/+) or stop. Pure: no I/O, no tensors.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// The grid as `grid.json` holds it: the angles and distances of every axis, in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ViewGrid {
    /// Longitudes δ in degrees, in the order `right` walks them.
    pub longitudes_deg: Vec<f64>,
    /// Whether `right` from the last longitude comes back to the first (a full circle).
    pub wrap_longitude: bool,
    /// Latitudes θ (elevation above the ground plane) in degrees, in the order `up` walks them.
    pub latitudes_deg: Vec<f64>,
    /// Distances λ from O in metres, in the order `backward` walks them (nearest first).
    pub distances_m: Vec<f64>,
}

/// A camera state as indices into the grid's three axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraState {
    /// Index into `longitudes_deg`.
    pub lon_idx: usize,
    /// Index into `latitudes_deg`.
    pub lat_idx: usize,
    /// Index into `distances_m`.
    pub scale_idx: usize,
}

impl CameraState {
    /// A state from its three indices.
    pub const fn new(lon_idx: usize, lat_idx: usize, scale_idx: usize) -> Self {
        Self { lon_idx, lat_idx, scale_idx }
    }
}

impl fmt::Display for CameraState {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "({}, {}, {})", self.lon_idx, self.lat_idx, self.scale_idx)
    }
}

/// The seven camera actions of Section III-B.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Action {
    /// Latitude index + 1 (a steeper view).
    Up,
    /// Latitude index - 1 (a flatter view).
    Down,
    /// Longitude index - 1 (wraps on a full circle).
    Left,
    /// Longitude index + 1 (wraps on a full circle).
    Right,
    /// Distance index - 1 (closer).
    Forward,
    /// Distance index + 1 (further away).
    Backward,
    /// Stay and end the episode.
    Stop,
}

impl Action {
    /// All actions, in the order of their index (the policy's output order).
    pub const ALL: [Action; 7] =
        [Action::Up, Action::Down, Action::Left, Action::Right, Action::Forward, Action::Backward, Action::Stop];
    /// Number of actions.
    pub const COUNT: usize = 7;

    /// The action's index in [`Action::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The action with index `i`, if `i < 7`.
    pub fn from_index(i: usize) -> Option<Action> {
        Self::ALL.get(i).copied()
    }

    /// The move that undoes this one; `Stop` has none.
    pub fn opposite(self) -> Option<Action> {
        match self {
            Action::Up => Some(Action::Down),
            Action::Down => Some(Action::Up),
            Action::Left => Some(Action::Right),
            Action::Right => Some(Action::Left),
            Action::Forward => Some(Action::Backward),
            Action::Backward => Some(Action::Forward),
            Action::Stop => None,
        }
    }

    /// The lowercase name used in files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Action::Up => "up",
            Action::Down => "down",
            Action::Left => "left",
            Action::Right => "right",
            Action::Forward => "forward",
            Action::Backward => "backward",
            Action::Stop => "stop",
        }
    }
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Action {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Action::ALL.into_iter().find(|a| a.name() == s).ok_or_else(|| {
            format!("unknown action `{s}`, expected one of up, down, left, right, forward, backward, stop")
        })
    }
}

/// Why a grid definition is unusable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GridError {
    /// An axis has no values.
    #[error("`{axis}` is empty: a grid needs at least one value on every axis")]
    EmptyAxis {
        /// The field name.
        axis: &'static str,
    },
    /// A value is not finite or out of its range.
    #[error("`{axis}[{index}]` = {value} is invalid: expected {expected}")]
    BadValue {
        /// The field name.
        axis: &'static str,
        /// Position in the list.
        index: usize,
        /// The offending value.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// Values are not strictly increasing.
    #[error("`{axis}` must be strictly increasing, but [{index}] = {value} does not exceed the value before it")]
    NotIncreasing {
        /// The field name.
        axis: &'static str,
        /// Position in the list.
        index: usize,
        /// The offending value.
        value: f64,
    },
}

impl ViewGrid {
    /// The paper's CARLA-AOD grid: 8 longitudes 45 deg apart (wrapping), latitudes
    /// {30, 45, 60} deg, distances {40, 50, 60, 70, 80} m = 120 states.
    pub fn carla_aod() -> Self {
        Self {
            longitudes_deg: (0..8).map(|k| 45.0 * k as f64).collect(),
            wrap_longitude: true,
            latitudes_deg: vec![30.0, 45.0, 60.0],
            distances_m: vec![40.0, 50.0, 60.0, 70.0, 80.0],
        }
    }

    /// A quarter-hemisphere grid shaped like Small Airport / Virtual Park: 10 views
    /// (5 longitudes over 90 deg, no wrap, x 2 latitudes) x 5 scales = 50 states.
    pub fn quarter_hemisphere() -> Self {
        Self {
            longitudes_deg: vec![0.0, 22.5, 45.0, 67.5, 90.0],
            wrap_longitude: false,
            latitudes_deg: vec![40.0, 65.0],
            distances_m: vec![40.0, 50.0, 60.0, 70.0, 80.0],
        }
    }

    /// Checks that every axis is non-empty, finite, in range and strictly increasing.
    pub fn validate(&self) -> Result<(), GridError> {
        let axes: [(&'static str, &[f64], f64, f64, &'static str); 3] = [
            ("longitudes_deg", &self.longitudes_deg, 0.0, 360.0, "a longitude in [0, 360) degrees"),
            ("latitudes_deg", &self.latitudes_deg, 0.0, 90.0, "a latitude in (0, 90] degrees"),
            ("distances_m", &self.distances_m, 0.0, f64::INFINITY, "a distance > 0 metres"),
        ];
        for (axis, values, lo, hi, expected) in axes {
            if values.is_empty() {
                return Err(GridError::EmptyAxis { axis });
            }
            for (index, &value) in values.iter().enumerate() {
                let in_range = match axis {
                    "longitudes_deg" => value >= lo && value < hi,
                    _ => value > lo && value <= hi,
                };
                if !value.is_finite() || !in_range {
                    return Err(GridError::BadValue { axis, index, value, expected });
                }
                if index > 0 && value <= values[index - 1] {
                    return Err(GridError::NotIncreasing { axis, index, value });
                }
            }
        }
        Ok(())
    }

    /// Number of longitudes.
    pub fn n_lon(&self) -> usize {
        self.longitudes_deg.len()
    }

    /// Number of latitudes.
    pub fn n_lat(&self) -> usize {
        self.latitudes_deg.len()
    }

    /// Number of distances (scales).
    pub fn n_scale(&self) -> usize {
        self.distances_m.len()
    }

    /// Number of views (longitude x latitude), as the datasets count them.
    pub fn n_views(&self) -> usize {
        self.n_lon() * self.n_lat()
    }

    /// Number of states (views x scales).
    pub fn len(&self) -> usize {
        self.n_views() * self.n_scale()
    }

    /// Whether the grid has no states (never true for a validated grid).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Whether `s` lies inside the grid.
    pub fn contains(&self, s: CameraState) -> bool {
        s.lon_idx < self.n_lon() && s.lat_idx < self.n_lat() && s.scale_idx < self.n_scale()
    }

    /// The flat index of a state: `(lon * n_lat + lat) * n_scale + scale`, the nesting of the
    /// mAP matrix `M[lon][lat][scale]`. `None` outside the grid.
    pub fn index_of(&self, s: CameraState) -> Option<usize> {
        self.contains(s).then(|| (s.lon_idx * self.n_lat() + s.lat_idx) * self.n_scale() + s.scale_idx)
    }

    /// The state with flat index `i`, `None` when `i >= len()`.
    pub fn state_at(&self, i: usize) -> Option<CameraState> {
        (i < self.len()).then(|| {
            let scale_idx = i % self.n_scale();
            let view = i / self.n_scale();
            CameraState::new(view / self.n_lat(), view % self.n_lat(), scale_idx)
        })
    }

    /// Every state, in flat-index order.
    pub fn states(&self) -> impl Iterator<Item = CameraState> + '_ {
        (0..self.len()).filter_map(|i| self.state_at(i))
    }

    /// The state after `action`, or `None` when the move would leave the grid.
    /// `Stop` stays where it is. Longitude wraps when the grid says so.
    pub fn step(&self, s: CameraState, action: Action) -> Option<CameraState> {
        if !self.contains(s) {
            return None;
        }
        let inc = |i: usize, n: usize| (i + 1 < n).then_some(i + 1);
        let dec = |i: usize| i.checked_sub(1);
        let n_lon = self.n_lon();
        let mut next = s;
        match action {
            Action::Up => next.lat_idx = inc(s.lat_idx, self.n_lat())?,
            Action::Down => next.lat_idx = dec(s.lat_idx)?,
            Action::Right if self.wrap_longitude => next.lon_idx = (s.lon_idx + 1) % n_lon,
            Action::Left if self.wrap_longitude => next.lon_idx = (s.lon_idx + n_lon - 1) % n_lon,
            Action::Right => next.lon_idx = inc(s.lon_idx, n_lon)?,
            Action::Left => next.lon_idx = dec(s.lon_idx)?,
            Action::Forward => next.scale_idx = dec(s.scale_idx)?,
            Action::Backward => next.scale_idx = inc(s.scale_idx, self.n_scale())?,
            Action::Stop => {}
        }
        Some(next)
    }

    /// Which of the seven actions keep the camera on the grid (indexed as [`Action::ALL`]).
    pub fn valid_actions(&self, s: CameraState) -> [bool; Action::COUNT] {
        Action::ALL.map(|a| self.step(s, a).is_some())
    }

    /// The fewest moves from `a` to `b` (each move changes one index by one; longitude
    /// wraps when the grid does).
    pub fn distance(&self, a: CameraState, b: CameraState) -> usize {
        let dlon = a.lon_idx.abs_diff(b.lon_idx);
        let dlon = if self.wrap_longitude { dlon.min(self.n_lon() - dlon) } else { dlon };
        dlon + a.lat_idx.abs_diff(b.lat_idx) + a.scale_idx.abs_diff(b.scale_idx)
    }

    /// The states one move away from `s`, with the move that reaches each (no `Stop`).
    /// On a two-longitude wrapping circle, left and right reach the same state; it is listed once.
    pub fn neighbours(&self, s: CameraState) -> Vec<(Action, CameraState)> {
        let mut out: Vec<(Action, CameraState)> = Vec::with_capacity(6);
        for a in Action::ALL.into_iter().filter(|&a| a != Action::Stop) {
            if let Some(n) = self.step(s, a)
                && n != s
                && !out.iter().any(|&(_, m)| m == n)
            {
                out.push((a, n));
            }
        }
        out
    }

    /// The camera's angles and distance at `s`: (longitude deg, latitude deg, distance m).
    pub fn pose(&self, s: CameraState) -> Option<(f64, f64, f64)> {
        self.contains(s)
            .then(|| (self.longitudes_deg[s.lon_idx], self.latitudes_deg[s.lat_idx], self.distances_m[s.scale_idx]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> ViewGrid {
        ViewGrid::carla_aod()
    }

    #[test]
    fn paper_grid_has_120_states_and_validates() {
        let g = paper();
        g.validate().unwrap();
        assert_eq!((g.n_lon(), g.n_lat(), g.n_scale(), g.len()), (8, 3, 5, 120));
        let q = ViewGrid::quarter_hemisphere();
        q.validate().unwrap();
        assert_eq!((q.n_views(), q.n_scale(), q.len()), (10, 5, 50));
    }

    #[test]
    fn index_and_state_round_trip_on_both_grids() {
        for g in [paper(), ViewGrid::quarter_hemisphere()] {
            for i in 0..g.len() {
                let s = g.state_at(i).unwrap();
                assert_eq!(g.index_of(s), Some(i));
            }
            assert_eq!(g.state_at(g.len()), None);
            assert_eq!(g.index_of(CameraState::new(g.n_lon(), 0, 0)), None);
            assert_eq!(g.states().count(), g.len());
        }
        // The nesting is M[lon][lat][scale].
        assert_eq!(paper().index_of(CameraState::new(1, 2, 3)), Some((3 + 2) * 5 + 3));
    }

    #[test]
    fn longitude_wraps_on_the_full_circle() {
        let g = paper();
        assert_eq!(g.step(CameraState::new(7, 1, 2), Action::Right), Some(CameraState::new(0, 1, 2)));
        assert_eq!(g.step(CameraState::new(0, 1, 2), Action::Left), Some(CameraState::new(7, 1, 2)));
        assert_eq!(g.distance(CameraState::new(0, 0, 0), CameraState::new(7, 0, 0)), 1);
        assert_eq!(g.distance(CameraState::new(1, 0, 0), CameraState::new(5, 0, 0)), 4);
        assert_eq!(g.distance(CameraState::new(0, 0, 0), CameraState::new(6, 2, 4)), 2 + 2 + 4);
    }

    #[test]
    fn every_edge_of_the_paper_grid_is_closed_except_longitude() {
        let g = paper();
        let top = CameraState::new(3, 2, 2);
        assert_eq!(g.step(top, Action::Up), None);
        assert_eq!(g.step(top, Action::Down), Some(CameraState::new(3, 1, 2)));
        let bottom = CameraState::new(3, 0, 2);
        assert_eq!(g.step(bottom, Action::Down), None);
        assert_eq!(g.step(bottom, Action::Up), Some(CameraState::new(3, 1, 2)));
        let nearest = CameraState::new(3, 1, 0);
        assert_eq!(g.step(nearest, Action::Forward), None);
        assert_eq!(g.step(nearest, Action::Backward), Some(CameraState::new(3, 1, 1)));
        let furthest = CameraState::new(3, 1, 4);
        assert_eq!(g.step(furthest, Action::Backward), None);
        assert_eq!(g.step(furthest, Action::Forward), Some(CameraState::new(3, 1, 3)));
        // A corner: only the moves that stay inside are valid, and stop always is.
        let corner = CameraState::new(0, 0, 0);
        let valid = g.valid_actions(corner);
        assert_eq!(valid, [true, false, true, true, false, true, true]);
        assert_eq!(g.neighbours(corner).len(), 4);
        assert_eq!(g.step(corner, Action::Stop), Some(corner));
        assert_eq!(g.step(CameraState::new(8, 0, 0), Action::Stop), None);
    }

    #[test]
    fn quarter_hemisphere_longitude_does_not_wrap() {
        let g = ViewGrid::quarter_hemisphere();
        let west = CameraState::new(0, 0, 2);
        let east = CameraState::new(4, 1, 2);
        assert_eq!(g.step(west, Action::Left), None);
        assert_eq!(g.step(west, Action::Right), Some(CameraState::new(1, 0, 2)));
        assert_eq!(g.step(east, Action::Right), None);
        assert_eq!(g.step(east, Action::Up), None);
        assert_eq!(g.distance(west, CameraState::new(4, 0, 2)), 4);
        assert_eq!(g.valid_actions(east), [false, true, true, false, true, true, true]);
    }

    #[test]
    fn opposite_undoes_every_move() {
        let g = paper();
        for s in g.states() {
            for a in Action::ALL {
                let Some(back) = a.opposite() else {
                    assert_eq!(a, Action::Stop);
                    continue;
                };
                assert_eq!(back.opposite(), Some(a));
                if let Some(n) = g.step(s, a) {
                    assert_eq!(g.step(n, back), Some(s), "{a} then {back} from {s}");
                    assert_eq!(g.distance(s, n), 1);
                }
            }
        }
    }

    #[test]
    fn distance_is_the_fewest_moves_by_breadth_first_search() {
        for g in [paper(), ViewGrid::quarter_hemisphere()] {
            let start = CameraState::new(1, 0, 3);
            let mut dist = vec![usize::MAX; g.len()];
            let mut queue = std::collections::VecDeque::from([start]);
            dist[g.index_of(start).unwrap()] = 0;
            while let Some(s) = queue.pop_front() {
                let d = dist[g.index_of(s).unwrap()];
                for (_, n) in g.neighbours(s) {
                    let slot = &mut dist[g.index_of(n).unwrap()];
                    if *slot == usize::MAX {
                        *slot = d + 1;
                        queue.push_back(n);
                    }
                }
            }
            for s in g.states() {
                assert_eq!(g.distance(start, s), dist[g.index_of(s).unwrap()], "to {s}");
            }
        }
    }

    #[test]
    fn actions_parse_index_and_serialise_by_name() {
        for (i, a) in Action::ALL.into_iter().enumerate() {
            assert_eq!(a.index(), i);
            assert_eq!(Action::from_index(i), Some(a));
            assert_eq!(a.name().parse::<Action>(), Ok(a));
            assert_eq!(serde_json::to_string(&a).unwrap(), format!("\"{}\"", a.name()));
        }
        assert_eq!(Action::from_index(7), None);
        assert!("jump".parse::<Action>().unwrap_err().contains("jump"));
    }

    #[test]
    fn shipped_grid_files_match_the_built_in_grids() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("datasets/grids");
        let read = |name: &str| -> ViewGrid {
            serde_json::from_str(&std::fs::read_to_string(root.join(name)).unwrap()).unwrap()
        };
        assert_eq!(read("carla-aod.json"), paper());
        assert_eq!(read("quarter-hemisphere.json"), ViewGrid::quarter_hemisphere());
    }

    #[test]
    fn bad_grids_are_rejected_with_the_field() {
        let mut g = paper();
        g.latitudes_deg = vec![30.0, 30.0];
        assert!(g.validate().unwrap_err().to_string().contains("latitudes_deg"));
        let mut g = paper();
        g.distances_m.clear();
        assert_eq!(g.validate(), Err(GridError::EmptyAxis { axis: "distances_m" }));
        let mut g = paper();
        g.longitudes_deg.push(360.0);
        assert!(g.validate().unwrap_err().to_string().contains("longitudes_deg[8]"));
        let json = r#"{"longitudes_deg":[0],"wrap_longitude":false,"latitudes_deg":[30],"distances_m":[40],"extra":1}"#;
        assert!(serde_json::from_str::<ViewGrid>(json).unwrap_err().to_string().contains("extra"));
    }
}
