//! Decoding a 4096 × 4096 `PTM_FORMAT_JPEG_LRGB` file: the whole read (planes decoded in
//! parallel) against decoding the same nine JPEG streams one after another.
//!
//! Besides criterion's report it prints its own measurement: the best of several runs of each,
//! and their ratio, so that the speed-up can be quoted directly.

use std::hint::black_box;
use std::io::Cursor;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use ptm_io::ptm::jpeg::decode_plane;
use ptm_io::ptm::parse_header;
use ptm_io::{Limits, ReadContext, Registry, WriteOptions};

const SIDE: u32 = 4096;

/// A 4096² LRGB map with smooth, photograph-like planes, written as JPEG_LRGB at quality 90.
fn file() -> Vec<u8> {
    let centre = SIDE as f32 / 2.0;
    let map = ptm_core::synthetic::from_normals(
        SIDE,
        SIDE,
        |x, y| {
            let (u, v) = ((x as f32 - centre) / centre * 0.8, (centre - y as f32) / centre * 0.8);
            let ripple = 0.08 * ((x as f32 * 0.05).sin() + (y as f32 * 0.031).cos());
            let (u, v) = (u + ripple, v - ripple);
            let z = (1.0 - u * u - v * v).max(0.05).sqrt();
            let l = (u * u + v * v + z * z).sqrt();
            [u / l, v / l, z / l]
        },
        |x, y| [(x / 16 % 256) as u8, (y / 16 % 256) as u8, ((x ^ y) / 32 % 256) as u8],
    )
    .expect("generated map");
    let mut out = Vec::new();
    Registry::with_builtins()
        .writer("JPEG_LRGB")
        .expect("JPEG_LRGB writer")
        .write(&map, &mut out, &WriteOptions { jpeg_quality: 90, crop_width_to_multiple_of_8: false })
        .expect("encode");
    out
}

/// The nine JPEG streams of the file, cut out by the header's sizes.
fn streams(bytes: &[u8]) -> Vec<&[u8]> {
    let mut input = Cursor::new(bytes);
    let header = parse_header(&mut input, &mut ReadContext::new("bench", Limits::default())).expect("header");
    let c = header.compression.expect("compression block");
    let mut at = header.body_offset as usize;
    c.compressed_size
        .iter()
        .zip(&c.side_info_size)
        .map(|(&len, &side)| {
            let stream = &bytes[at..at + len as usize];
            at += len as usize + side as usize;
            stream
        })
        .collect()
}

fn read_whole(registry: &Registry, bytes: &[u8]) {
    black_box(registry.read_bytes(bytes, "bench.ptm").expect("read"));
}

/// Keeps all nine planes, as a reader must: dropping each plane at once would let the allocator
/// hand the same warm 16 MB back every time, a saving no real read can have (measured: about
/// 150 ms of the 9 × 16 MB first touches).
fn decode_one_after_another(streams: &[&[u8]]) {
    let planes: Vec<Vec<u8>> = streams.iter().map(|s| decode_plane(s, SIDE, SIDE).expect("decode")).collect();
    black_box(planes);
}

fn best_of(runs: usize, mut f: impl FnMut()) -> Duration {
    (0..runs)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed()
        })
        .min()
        .expect("at least one run")
}

/// A control with no memory traffic: the same pure arithmetic on 1 thread and on all threads,
/// split in nine parts like the planes. Its ratio is what the machine gives at this moment
/// (on a shared machine other processes take cores), so the decode's ratio can be judged.
fn compute_ratio() -> f64 {
    fn work(seed: u64) -> u64 {
        (0..30_000_000u64).fold(seed, |x, _| x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1))
    }
    let one = best_of(3, || {
        black_box((0..9u64).map(work).collect::<Vec<_>>());
    });
    let all = best_of(3, || {
        use rayon::prelude::*;
        black_box((0..9u64).into_par_iter().map(work).collect::<Vec<_>>());
    });
    one.as_secs_f64() / all.as_secs_f64()
}

fn bench(c: &mut Criterion) {
    let bytes = file();
    let streams = streams(&bytes);
    let registry = Registry::with_builtins();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());

    let whole = best_of(5, || read_whole(&registry, &bytes));
    let sequential = best_of(5, || decode_one_after_another(&streams));
    println!(
        "jpeg_decode: {SIDE}×{SIDE} JPEG_LRGB, {} MB, {threads} threads: whole read (parallel decode + rebuild) \
         {:.1} ms, nine streams one after another {:.1} ms, ratio sequential / parallel = {:.2}",
        bytes.len() as f64 / 1e6,
        whole.as_secs_f64() * 1e3,
        sequential.as_secs_f64() * 1e3,
        sequential.as_secs_f64() / whole.as_secs_f64()
    );
    println!("jpeg_decode: control, pure arithmetic on {threads} threads vs 1: ratio {:.2}", compute_ratio());

    let mut group = c.benchmark_group("jpeg_decode_4096");
    group.sample_size(10);
    group.bench_function("read_whole_file_parallel", |b| b.iter(|| read_whole(&registry, &bytes)));
    group.bench_function("nine_streams_one_after_another", |b| b.iter(|| decode_one_after_another(&streams)));
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
