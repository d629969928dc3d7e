//! Criterion benchmark of every built-in effect and the streaming baseline on a generated LRGB
//! map. CI only compiles it; run `cargo bench -p ptm-transforms` (or `ptm bench`) to measure.
//! `PTM_BENCH_SIZE` sets the side of the map (default 1024).

use std::sync::Arc;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use ptm_core::{Basis, Layout};
use ptm_transforms::{EffectRegistry, Frame, LightPath, Params, Region, Renderer, baseline};

fn effects(c: &mut Criterion) {
    let size = std::env::var("PTM_BENCH_SIZE").ok().and_then(|s| s.parse().ok()).unwrap_or(1024u32);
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

criterion_group!(benches, effects);
criterion_main!(benches);
