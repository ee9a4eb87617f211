//! A-star expert speed: one path, and every start state of an 18-scenario benchmark (2,160
//! paths, what `aod astar-experts` plans on the default config). `cargo bench --bench astar`.

use aod::grid::{CameraState, ViewGrid};
use aod::matrix::MapMatrix;
use aod::planning::astar::plan_expert;
use aod::planning::plan_all;
use criterion::{Criterion, criterion_group, criterion_main};
use std::collections::BTreeMap;

/// A deterministic pseudo-random matrix in [0, 1).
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

fn bench_astar(c: &mut Criterion) {
    let grid = ViewGrid::carla_aod();
    let m = matrix(grid.len(), 1);
    c.bench_function("astar/one_path", |b| b.iter(|| plan_expert(&grid, &m, CameraState::new(4, 0, 4))));
    let flat: BTreeMap<String, Vec<f64>> = (0..18).map(|s| (format!("s{s:02}"), matrix(grid.len(), s + 2))).collect();
    let all = MapMatrix::from_flat(grid, flat);
    c.bench_function("astar/18_scenarios_all_starts", |b| b.iter(|| plan_all(&all).unwrap()));
}

criterion_group!(benches, bench_astar);
criterion_main!(benches);
