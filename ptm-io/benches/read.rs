//! Reading a generated 4096 × 4096 LRGB PTM (151 MB) with `ptm_io::open`, against
//! `std::fs::read` of the same file (both from the page cache), and the ratio of their speeds.
//! The target is a ratio of at least 0.5: parsing and de-interleaving into planes may cost at
//! most as much again as getting the bytes.
//!
//! Run: `cargo bench -p ptm-io --bench read`. Without `--bench` (as `cargo test --benches`
//! runs it) it uses a 64 × 64 file, once, to check that it works.

use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

use criterion::{Criterion, Throughput};
use ptm_core::{Basis, Layout, synthetic};
use ptm_io::{Registry, WriteOptions};

fn main() {
    let measuring = std::env::args().any(|a| a == "--bench");
    let side = if measuring { 4096 } else { 64 };
    let dir = tempfile::tempdir().expect("temporary directory");
    let path = dir.path().join("noise.ptm");
    {
        let map = synthetic::noise(side, side, Basis::Ptm, Layout::Lrgb, 7).expect("generated map");
        Registry::with_builtins().save(&map, &path, "LRGB", &WriteOptions::default()).expect("write the PTM");
    }
    let len = std::fs::metadata(&path).expect("file size").len();

    let mut criterion = Criterion::default()
        .configure_from_args()
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(8));
    let mut group = criterion.benchmark_group(format!("read {side}x{side} LRGB"));
    group.throughput(Throughput::Bytes(len));
    group.bench_function("std::fs::read", |b| b.iter_with_large_drop(|| std::fs::read(&path).expect("read")));
    group.bench_function("ptm_io::open", |b| b.iter_with_large_drop(|| ptm_io::open(&path).expect("open")));
    group.finish();
    criterion.final_summary();

    if measuring {
        print_ratio(&path, len);
    }
}

/// Alternates the two reads so that both see the same machine load, and prints the medians and
/// their ratio (the time of `fs::read` over the time of `open`: the fraction of its speed).
fn print_ratio(path: &Path, len: u64) {
    const RUNS: usize = 21;
    let mut fs_read = Vec::with_capacity(RUNS);
    let mut open = Vec::with_capacity(RUNS);
    for _ in 0..RUNS {
        let start = Instant::now();
        let bytes = black_box(std::fs::read(path).expect("read"));
        fs_read.push(start.elapsed());
        drop(bytes);
        let start = Instant::now();
        let map = black_box(ptm_io::open(path).expect("open"));
        open.push(start.elapsed());
        drop(map);
    }
    fs_read.sort();
    open.sort();
    let median = |v: &[Duration]| v[v.len() / 2];
    let speed = |d: Duration| len as f64 / d.as_secs_f64() / 1e9;
    let (f, o) = (median(&fs_read), median(&open));
    println!("file: {len} bytes, {RUNS} alternating runs each");
    println!(
        "std::fs::read  median {:7.1} ms ({:.2} GB/s), min {:7.1} ms, max {:7.1} ms",
        f.as_secs_f64() * 1e3,
        speed(f),
        fs_read[0].as_secs_f64() * 1e3,
        fs_read[RUNS - 1].as_secs_f64() * 1e3
    );
    println!(
        "ptm_io::open   median {:7.1} ms ({:.2} GB/s), min {:7.1} ms, max {:7.1} ms",
        o.as_secs_f64() * 1e3,
        speed(o),
        open[0].as_secs_f64() * 1e3,
        open[RUNS - 1].as_secs_f64() * 1e3
    );
    println!(
        "ratio (ptm_io::open speed / std::fs::read speed): median {:.2}, best-to-best {:.2} (target >= 0.50)",
        f.as_secs_f64() / o.as_secs_f64(),
        fs_read[0].as_secs_f64() / open[0].as_secs_f64()
    );
}
