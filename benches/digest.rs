//! The cost of the content checks on the default benchmark's sizes: the dataset fingerprint
//! (every file of a folder shaped like the default dataset: 2,160 images of about 41 KB, the
//! size the renderer's PNGs have at 160 x 128, and its JSON files) and the cache verification
//! (`features.npy`, 237.5 MB on the default benchmark, hashed when a cache is opened).
//! `cargo bench --bench digest`; `AOD_BENCH_DATASET=<folder>` hashes a real dataset instead.

use criterion::{Criterion, criterion_group, criterion_main};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use std::io::Write;
use std::path::PathBuf;

/// Deterministic incompressible bytes.
fn noise(n: usize, seed: u64) -> Vec<u8> {
    let mut bytes = vec![0u8; n];
    StdRng::seed_from_u64(seed).fill_bytes(&mut bytes);
    bytes
}

fn bench_digest(c: &mut Criterion) {
    let root = tempfile::tempdir().unwrap();
    let dataset: PathBuf = match std::env::var_os("AOD_BENCH_DATASET") {
        Some(d) => d.into(),
        None => {
            let d = root.path().join("dataset");
            for s in 0..18 {
                let dir = d.join(format!("images/scenario-{s:02}"));
                std::fs::create_dir_all(&dir).unwrap();
                for v in 0..120 {
                    std::fs::write(dir.join(format!("{v}.png")), noise(41_000, s * 1000 + v)).unwrap();
                }
            }
            std::fs::write(d.join("annotations.json"), noise(3_000_000, 7)).unwrap();
            std::fs::write(d.join("grid.json"), b"{}").unwrap();
            std::fs::write(d.join("split.json"), b"{}").unwrap();
            d
        }
    };
    let features = root.path().join("features.npy");
    let mut f = std::fs::File::create(&features).unwrap();
    for i in 0..95 {
        f.write_all(&noise(2_500_000, 100 + i)).unwrap();
    }
    drop(f);
    let mut g = c.benchmark_group("digest");
    g.sample_size(10);
    g.bench_function("dataset_folder", |b| b.iter(|| aod::fsutil::digest_path(&dataset).unwrap()));
    g.bench_function("features_237mb", |b| b.iter(|| aod::fsutil::digest_file(&features).unwrap()));
    g.finish();
}

criterion_group!(benches, bench_digest);
criterion_main!(benches);
