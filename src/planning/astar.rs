//! Algorithm 1 of the paper: the A-star expert that leads the camera from a start state to the
//! nearest of the scenario's three best views, over the per-state mAP matrix `M`.
//!
//! As the paper writes it, the search pushes `f = g[Cur] + H(neighbor)` with
//! `H(P) = M(E0) - M(P)` and stores that `f` as the neighbour's `g`: the cost of a path is the
//! sum of `H` over the states it enters, and the search is a best-first (Dijkstra) search on
//! those node costs with a closed list. A path through good views is therefore cheaper than a
//! path through poor ones, which is what makes the expert "maintain reasonable detection
//! quality during the transition".
//!
//! `H` is negative only on a state strictly better than `E0`, that is on one of the other two
//! endpoints (E0 is itself one of the three best). A negative node cost breaks the closed
//! list (a node closed early could later be reached more cheaply) and lets a walk that loops
//! between two such states lower its cost without end. We keep the search exact by clamping
//! the node cost at zero, `max(0, M(E0) - M(P))`: crossing a better view is free, never a
//! gain. With every cost non-negative the first time `E0` is popped its cost is minimal.
//! Among paths of equal cost the one with fewer moves wins, then the lower flat state index,
//! so the result is deterministic.
//!
//! Pure: plain slices, no I/O.

use crate::grid::{Action, CameraState, ViewGrid};
use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;

/// How many of the best states of a scenario are endpoints (the paper's three).
pub const N_ENDPOINTS: usize = 3;

/// The expert's plan from one start state.
#[derive(Debug, Clone, PartialEq)]
pub struct ExpertPlan {
    /// The endpoint the path leads to (E0).
    pub endpoint: CameraState,
    /// The states visited, from the start to the endpoint, both included.
    pub states: Vec<CameraState>,
    /// The moves between consecutive states, then `Stop`.
    pub actions: Vec<Action>,
    /// The path's cost: the sum of the clamped `H` over every state after the start.
    pub cost: f64,
}

/// The flat indices of the `k` states with the highest `m`, best first; ties go to the lower
/// flat index. NaN entries are never endpoints.
pub fn endpoints(m: &[f64], k: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..m.len()).filter(|&i| !m[i].is_nan()).collect();
    order.sort_by(|&a, &b| m[b].total_cmp(&m[a]).then(a.cmp(&b)));
    order.truncate(k);
    order
}

/// The endpoint nearest `start` in grid moves (honouring longitude wrap); on equal distance
/// the better-ranked endpoint (earlier in `ends`).
pub fn nearest_endpoint(grid: &ViewGrid, start: CameraState, ends: &[usize]) -> Option<usize> {
    ends.iter()
        .enumerate()
        .filter_map(|(rank, &e)| grid.state_at(e).map(|s| (grid.distance(start, s), rank, e)))
        .min()
        .map(|(_, _, e)| e)
}

/// The node cost the search adds on entering `state`: `max(0, M(E0) - M(state))`.
pub fn node_cost(m: &[f64], goal: usize, state: usize) -> f64 {
    (m[goal] - m[state]).max(0.0)
}

/// A heap entry: cost, then moves, then state index, smallest first.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Key {
    cost: f64,
    moves: usize,
    state: usize,
}

impl Eq for Key {}

impl Ord for Key {
    fn cmp(&self, other: &Self) -> Ordering {
        self.cost.total_cmp(&other.cost).then(self.moves.cmp(&other.moves)).then(self.state.cmp(&other.state))
    }
}

impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Algorithm 1: the minimum-cost path from `start` to `goal` (flat indices), as flat indices
/// from start to goal, with its cost. `None` if `goal` cannot be reached.
///
/// # Panics
/// If `m` does not have one entry per grid state.
pub fn astar(grid: &ViewGrid, m: &[f64], start: usize, goal: usize) -> Option<(Vec<usize>, f64)> {
    assert_eq!(m.len(), grid.len(), "the mAP matrix has one entry per grid state");
    let n = grid.len();
    if start >= n || goal >= n {
        return None;
    }
    // g = (cost, moves) of the best path found so far; parent links; the closed list.
    let mut g: Vec<Option<(f64, usize)>> = vec![None; n];
    let mut parent: Vec<Option<usize>> = vec![None; n];
    let mut closed = vec![false; n];
    let mut heap = BinaryHeap::new();
    g[start] = Some((0.0, 0));
    heap.push(Reverse(Key { cost: 0.0, moves: 0, state: start }));
    while let Some(Reverse(cur)) = heap.pop() {
        if closed[cur.state] || g[cur.state] != Some((cur.cost, cur.moves)) {
            continue; // a stale entry: the state was improved or closed after this push
        }
        closed[cur.state] = true;
        if cur.state == goal {
            let mut path = vec![goal];
            while let Some(p) = parent[*path.last().expect("the path holds the goal")] {
                path.push(p);
            }
            path.reverse();
            return Some((path, cur.cost));
        }
        let here = grid.state_at(cur.state).expect("heap states lie on the grid");
        for (_, next) in grid.neighbours(here) {
            let j = grid.index_of(next).expect("neighbours lie on the grid");
            if closed[j] {
                continue;
            }
            let f = Key { cost: cur.cost + node_cost(m, goal, j), moves: cur.moves + 1, state: j };
            let better = match g[j] {
                None => true,
                Some((c, k)) => Key { cost: c, moves: k, state: j } > f,
            };
            if better {
                g[j] = Some((f.cost, f.moves));
                parent[j] = Some(cur.state);
                heap.push(Reverse(f));
            }
        }
    }
    None
}

/// The moves that walk `states` (consecutive states one move apart), then `Stop`.
///
/// # Panics
/// If two consecutive states are not one move apart.
pub fn path_actions(grid: &ViewGrid, states: &[CameraState]) -> Vec<Action> {
    let mut actions: Vec<Action> = states
        .windows(2)
        .map(|w| {
            grid.neighbours(w[0])
                .into_iter()
                .find(|&(_, s)| s == w[1])
                .map(|(a, _)| a)
                .unwrap_or_else(|| panic!("{} and {} are not one move apart", w[0], w[1]))
        })
        .collect();
    actions.push(Action::Stop);
    actions
}

/// The expert from `start` over one scenario's matrix `m` (flat, [`ViewGrid::index_of`] order):
/// endpoints = the [`N_ENDPOINTS`] best states, E0 = the nearest, the A-star path to it. A start
/// that is an endpoint gets `[Stop]`.
///
/// # Panics
/// If `m` does not have one entry per grid state or `start` is off the grid.
pub fn plan_expert(grid: &ViewGrid, m: &[f64], start: CameraState) -> ExpertPlan {
    let s = grid.index_of(start).expect("the start lies on the grid");
    let ends = endpoints(m, N_ENDPOINTS);
    let goal = nearest_endpoint(grid, start, &ends).expect("a grid has at least one state");
    // Every state of a connected grid reaches every other; the grid's axes are all connected.
    let (path, cost) = astar(grid, m, s, goal).expect("the grid is connected");
    let states: Vec<CameraState> =
        path.iter().map(|&i| grid.state_at(i).expect("path states lie on the grid")).collect();
    let actions = path_actions(grid, &states);
    ExpertPlan { endpoint: grid.state_at(goal).expect("the goal lies on the grid"), states, actions, cost }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reference minimum-cost path cost by Bellman-Ford relaxation (a different algorithm,
    /// no heap, no closed list) under the same node costs.
    fn brute_force_cost(grid: &ViewGrid, m: &[f64], start: usize, goal: usize) -> f64 {
        let mut dist = vec![f64::INFINITY; grid.len()];
        dist[start] = 0.0;
        for _ in 0..grid.len() {
            let mut changed = false;
            for i in 0..grid.len() {
                if dist[i].is_infinite() {
                    continue;
                }
                for (_, n) in grid.neighbours(grid.state_at(i).unwrap()) {
                    let j = grid.index_of(n).unwrap();
                    let d = dist[i] + node_cost(m, goal, j);
                    if d < dist[j] - 1e-12 {
                        dist[j] = d;
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        dist[goal]
    }

    /// A deterministic pseudo-random matrix in [0, 1].
    fn matrix(n: usize, seed: u64) -> Vec<f64> {
        let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
        (0..n)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                (x % 1000) as f64 / 1000.0
            })
            .collect()
    }

    fn small(n_lon: usize, wrap: bool) -> ViewGrid {
        ViewGrid {
            longitudes_deg: (0..n_lon).map(|i| 360.0 * i as f64 / n_lon as f64).collect(),
            wrap_longitude: wrap,
            latitudes_deg: vec![30.0, 45.0, 60.0],
            distances_m: vec![40.0, 60.0],
            nadir: false,
            brightness: Vec::new(),
        }
    }

    #[test]
    fn endpoints_are_the_three_best_with_ties_to_the_lower_index() {
        let m = [0.2, 0.9, 0.5, 0.9, 0.1, 0.7, f64::NAN];
        assert_eq!(endpoints(&m, 3), vec![1, 3, 5]);
        assert_eq!(endpoints(&[0.5; 5], 3), vec![0, 1, 2]);
    }

    /// Checks one plan: its cost is the brute-force minimum and its actions replay to E0.
    fn check_plan(grid: &ViewGrid, m: &[f64], start: CameraState) -> ExpertPlan {
        let plan = plan_expert(grid, m, start);
        let goal = grid.index_of(plan.endpoint).unwrap();
        assert!(endpoints(m, N_ENDPOINTS).contains(&goal));
        let reference = brute_force_cost(grid, m, grid.index_of(start).unwrap(), goal);
        assert!((plan.cost - reference).abs() < 1e-9, "start {start}: cost {} vs {reference}", plan.cost);
        let mut s = start;
        for (t, &a) in plan.actions.iter().enumerate() {
            assert_eq!(s, plan.states[t]);
            s = grid.step(s, a).expect("expert moves stay on the grid");
        }
        assert_eq!(s, plan.endpoint);
        assert_eq!(plan.actions.last(), Some(&Action::Stop));
        assert_eq!(plan.actions.len(), plan.states.len());
        plan
    }

    #[test]
    fn the_path_costs_what_a_brute_force_search_finds_and_replays_to_the_endpoint() {
        // DCCL's spaces too: Small Airport's nadir (moves that are not their own inverse, a
        // distance that is not symmetric) and Virtual Park's brightness levels.
        for (grid, seeds) in [
            (small(4, true), 0..40u64),
            (small(5, false), 40..80),
            (ViewGrid::carla_aod(), 80..90),
            (ViewGrid::small_airport(), 90..120),
            (ViewGrid::virtual_park(), 120..124),
        ] {
            for seed in seeds {
                let m = matrix(grid.len(), seed);
                for start in grid.states() {
                    check_plan(&grid, &m, start);
                }
            }
        }
    }

    #[test]
    fn a_start_at_an_endpoint_stops_at_once_and_e0_is_the_nearest() {
        let grid = small(4, true);
        let mut m = vec![0.1; grid.len()];
        let far = CameraState::new(2, 2, 1);
        let near = CameraState::new(0, 1, 0);
        m[grid.index_of(far).unwrap()] = 1.0;
        m[grid.index_of(near).unwrap()] = 0.8;
        m[grid.index_of(CameraState::new(2, 0, 0)).unwrap()] = 0.9;
        let plan = plan_expert(&grid, &m, far);
        assert_eq!((plan.states.clone(), plan.actions.clone()), (vec![far], vec![Action::Stop]));
        // From (0, 0, 0) the nearest endpoint is (0, 1, 0), one move up, though it is the worst of the three.
        let plan = plan_expert(&grid, &m, CameraState::new(0, 0, 0));
        assert_eq!(plan.endpoint, near);
        assert_eq!(plan.actions, vec![Action::Up, Action::Stop]);
    }

    #[test]
    fn wrap_around_paths_are_found() {
        // Longitudes 0..8 wrapping: from longitude 1 to longitude 7 the short way is left, twice.
        let grid = ViewGrid::carla_aod();
        let mut m = vec![0.0; grid.len()];
        let goal = CameraState::new(7, 0, 0);
        m[grid.index_of(goal).unwrap()] = 1.0;
        m[grid.index_of(CameraState::new(0, 0, 0)).unwrap()] = 0.9;
        m[grid.index_of(CameraState::new(4, 2, 4)).unwrap()] = 0.9;
        let plan = plan_expert(&grid, &m, CameraState::new(1, 0, 0));
        // (0, 0, 0) is an endpoint one move away: the nearest, reached by one left.
        assert_eq!(plan.endpoint, CameraState::new(0, 0, 0));
        m[grid.index_of(CameraState::new(0, 0, 0)).unwrap()] = 0.0;
        m[grid.index_of(CameraState::new(3, 2, 4)).unwrap()] = 0.9;
        let plan = plan_expert(&grid, &m, CameraState::new(1, 0, 0));
        assert_eq!(plan.endpoint, goal);
        assert_eq!(plan.actions, vec![Action::Left, Action::Left, Action::Stop]);
        assert_eq!(plan.states[1], CameraState::new(0, 0, 0));
    }

    #[test]
    fn the_path_prefers_good_views_over_the_fewest_moves() {
        // 1 x 3 x 2 without wrap: from (0,0,0) to (0,2,0) straight up crosses (0,1,0) = 0.0;
        // going back, up twice and forward crosses (0,1,1) and (0,2,1) = 0.9.
        let grid = ViewGrid {
            longitudes_deg: vec![0.0],
            wrap_longitude: false,
            latitudes_deg: vec![30.0, 45.0, 60.0],
            distances_m: vec![40.0, 60.0],
            nadir: false,
            brightness: Vec::new(),
        };
        let at = |lat, scale| grid.index_of(CameraState::new(0, lat, scale)).unwrap();
        let mut m = vec![0.0; grid.len()];
        m[at(2, 0)] = 1.0;
        m[at(1, 1)] = 0.95;
        m[at(2, 1)] = 0.95;
        m[at(0, 1)] = 0.95;
        let plan = plan_expert(&grid, &m, CameraState::new(0, 0, 0));
        // Endpoints: (0,2,0), then (0,0,1) and (0,1,1) tie at 0.95 and the lower index wins.
        assert_eq!(plan.endpoint, CameraState::new(0, 0, 1), "the nearest endpoint is one move away");
        // (0,0,1) drops out of the endpoints; E0 = (0,2,0) two moves up, through (0,1,0) = 0.0
        // (cost 1.0), or four moves round through 0.9, 0.95, 0.95 (cost 0.1 + 0.05 + 0.05).
        m[at(0, 1)] = 0.9;
        let plan = check_plan(&grid, &m, CameraState::new(0, 0, 0));
        assert_eq!(plan.endpoint, CameraState::new(0, 2, 0));
        assert_eq!(plan.actions, vec![Action::Backward, Action::Up, Action::Up, Action::Forward, Action::Stop]);
        assert!((plan.cost - 0.2).abs() < 1e-12, "cost {}", plan.cost);
    }

    #[test]
    fn states_better_than_e0_cost_nothing_and_keep_the_search_exact() {
        // E0 is the nearest endpoint but not the best: H would be negative on the best two.
        let grid = small(4, true);
        for seed in 0..30 {
            let mut m = matrix(grid.len(), 1000 + seed);
            m[grid.index_of(CameraState::new(0, 0, 1)).unwrap()] = 0.99;
            let start = CameraState::new(0, 0, 0);
            let plan = check_plan(&grid, &m, start);
            assert!(plan.cost >= 0.0);
        }
    }

    #[test]
    fn the_quarter_hemisphere_grid_works() {
        let grid = ViewGrid::quarter_hemisphere();
        let m = matrix(grid.len(), 7);
        for start in grid.states() {
            let plan = check_plan(&grid, &m, start);
            assert!(plan.actions.len() > grid.distance(start, plan.endpoint));
        }
        // At the last longitude there is no `right`: the path to the first goes left all the way.
        let mut m = vec![0.0; grid.len()];
        for (i, v) in [(0, 1.0), (1, 0.9), (2, 0.9)] {
            m[i] = v;
        }
        let plan = check_plan(&grid, &m, CameraState::new(grid.n_lon() - 1, 0, 0));
        assert!(plan.actions.iter().all(|&a| a != Action::Right));
    }
}
