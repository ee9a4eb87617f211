//! Rendering speed: building a scenario's world, its shadow map, one labelled view, and the
//! labels alone (what layout screening costs per view). `cargo bench --bench render`.

use aod::config::ExperimentConfig;
use aod::dataset::generate::camera_positions;
use aod::render::Renderer;
use aod::world::{ScenarioKind, carla};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn bench_render(c: &mut Criterion) {
    let cfg = ExperimentConfig::default();
    let d = &cfg.dataset;
    let cameras = camera_positions(&d.grid, &d.render);
    for kind in ScenarioKind::ALL {
        let name = format!("{}-01", kind.name());
        c.bench_function(&format!("world/build_scene/{}", kind.name()), |b| {
            b.iter(|| carla::build_scene(black_box(0), &name, kind, 0, 0, &cameras))
        });
        let scene = carla::build_scene(0, &name, kind, 0, 0, &cameras);
        c.bench_function(&format!("render/shadow_map_1024/{}", kind.name()), |b| {
            b.iter(|| Renderer::new(black_box(&scene), &d.render))
        });
        let r = Renderer::new(&scene, &d.render);
        // Longitude 45, latitude 30, 60 m: a mid-grid view.
        c.bench_function(&format!("render/view_160x128_ss2/{}", kind.name()), |b| {
            b.iter(|| r.render(black_box(45.0), 30.0, 60.0, 1))
        });
        c.bench_function(&format!("render/labels_only/{}", kind.name()), |b| {
            b.iter(|| r.labels_at(black_box(45.0), 30.0, 60.0))
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20);
    targets = bench_render
}
criterion_main!(benches);
