//! The feature cache at the default benchmark's size (18 scenarios x 120 states = 2,160
//! records of D_t and the five FPN levels of a 160 x 128 image, 64 channels: 237.5 MB): writing
//! it record by record as `aod cache` does, then opening it (the content check included) and
//! loading what the policies read: P3 for BC and DQN (`FeatureTable`), P3 to P7 for DCCL.
//! `cargo bench --bench cache`.

use aod::cache::{BOX_VALUES, CacheHeader, CacheRecord, CacheWriter, FORMAT, FeatureCache, LevelShape};
use aod::grid::ViewGrid;
use aod::policy::DcclTable;
use aod::policy::input::FeatureTable;
use criterion::{Criterion, criterion_group, criterion_main};
use std::collections::BTreeMap;
use std::path::Path;

fn header() -> CacheHeader {
    let specs = aod::detector::levels::level_specs(160, 128);
    CacheHeader {
        format: FORMAT.into(),
        version: aod::cache::VERSION,
        dtype: aod::cache::DTYPE.into(),
        detector_checksum: "bench".into(),
        dataset_checksum: "bench".into(),
        dataset_dir: "bench".into(),
        grid: ViewGrid {
            longitudes_deg: (0..8).map(|i| f64::from(i) * 45.0).collect(),
            wrap_longitude: true,
            latitudes_deg: vec![30.0, 45.0, 60.0],
            distances_m: vec![40.0, 50.0, 60.0, 70.0, 80.0],
            nadir: false,
            brightness: Vec::new(),
        },
        classes: vec!["car".into()],
        image_width: 160,
        image_height: 128,
        scenarios: (0..18).map(|s| format!("scenario-{s:02}")).collect(),
        levels: LevelShape::of_levels(&specs, 5, 64),
        box_values: BOX_VALUES,
        fields: BTreeMap::new(),
        files: BTreeMap::new(),
    }
}

fn record(h: &CacheHeader, r: usize) -> CacheRecord {
    let v = |i: usize| ((r * 7919 + i * 104_729) % 1000) as f32 * 1e-3;
    CacheRecord {
        boxes: (0..h.box_values).map(v).collect(),
        levels: h.levels.iter().map(|s| (0..s.len()).map(v).collect()).collect(),
    }
}

fn write(dir: &Path, h: &CacheHeader, records: &[CacheRecord]) {
    let mut w = CacheWriter::create(dir, h.clone()).unwrap();
    for r in 0..h.n_records() {
        w.push(&records[r % records.len()]).unwrap();
    }
    w.finish(&[]).unwrap();
}

fn bench_cache(c: &mut Criterion) {
    let h = header();
    let records: Vec<CacheRecord> = (0..64).map(|r| record(&h, r)).collect();
    let root = tempfile::tempdir().unwrap();
    let dir = root.path().join("cache");
    std::fs::create_dir_all(&dir).unwrap();
    write(&dir, &h, &records);
    let mut g = c.benchmark_group("cache");
    g.sample_size(10);
    g.bench_function("write_2160_records", |b| {
        let scratch = root.path().join("scratch");
        std::fs::create_dir_all(&scratch).unwrap();
        b.iter(|| write(&scratch, &h, &records));
    });
    g.bench_function("open", |b| b.iter(|| FeatureCache::open(&dir).unwrap()));
    let cache = FeatureCache::open(&dir).unwrap();
    g.bench_function("load_p3", |b| {
        b.iter(|| FeatureTable::load(&cache, 1, aod::config::DeeperLevels::OwnSize).unwrap())
    });
    g.bench_function("load_p3_to_p7", |b| b.iter(|| DcclTable::load(&cache, 5).unwrap()));
    g.finish();
}

criterion_group!(benches, bench_cache);
criterion_main!(benches);
