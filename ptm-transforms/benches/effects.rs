//! Criterion benchmark of every built-in effect and the streaming baseline on a generated LRGB
//! map, and of the normal solver (the preparation that the normal-based effects share) on PTM
//! and HSH maps. CI only compiles it; run `cargo bench -p ptm-transforms` (or `ptm bench`) to
//! measure. `PTM_BENCH_SIZE` sets the side of the maps (default 1024).

use std::sync::Arc;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use ptm_core::{Basis, Layout, NormalMap};
use ptm_transforms::{EffectRegistry, Frame, LightPath, Params, Region, Renderer, baseline};

fn size() -> u32 {
    std::env::var("PTM_BENCH_SIZE").ok().and_then(|s| s.parse().ok()).unwrap_or(1024u32)
}

fn normals(c: &mut Criterion) {
    let size = size();
    let mut group = c.benchmark_group(format!("normals-{size}"));
    group.throughput(Throughput::Elements(u64::from(size) * u64::from(size)));
    group.sample_size(10);
    for (name, basis, layout) in [
        ("ptm-lrgb", Basis::Ptm, Layout::Lrgb),
        ("ptm-rgb", Basis::Ptm, Layout::Rgb),
        ("hsh3-lrgb", Basis::Hsh { order: 3 }, Layout::Lrgb),
        ("hsh3-rgb", Basis::Hsh { order: 3 }, Layout::Rgb),
    ] {
        let map = ptm_core::synthetic::noise(size, size, basis, layout, 7).expect("map");
        group.bench_function(name, |b| b.iter(|| NormalMap::compute(&map)));
    }
    group.finish();
}

fn effects(c: &mut Criterion) {
    let size = size();
    let map = Arc::new(ptm_core::synthetic::noise(size, size, Basis::Ptm, Layout::Lrgb, 7).expect("map"));
    let mut out = vec![0u8; map.pixel_count() * 4];
    let mut group = c.benchmark_group(format!("lrgb-{size}"));
    group.throughput(Throughput::Elements(map.pixel_count() as u64));
    group.sample_size(10);
    group.bench_function("baseline", |b| b.iter(|| baseline::stream(&map, &mut out)));
    let path = LightPath::lissajous_seed();
    for effect in EffectRegistry::with_builtins().iter() {
        let Ok(renderer) = Renderer::new(Arc::clone(effect), Arc::clone(&map), &Params::default()) else {
            continue;
        };
        let mut t = 0.0f32;
        group.bench_function(&effect.info().name, |b| {
            b.iter(|| {
                t += 10.0;
                let frame = Frame { light: path.light_at(t), region: Region::full(&map) };
                renderer.render_into(&frame, &mut out).expect("render");
            })
        });
    }
    group.finish();
}

criterion_group!(benches, normals, effects);
criterion_main!(benches);
