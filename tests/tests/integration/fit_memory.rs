//! Fitting in bounded memory (issue 18): a capture whose decoded photographs do not fit in
//! `--memory` is decoded once into a row-band store on disk and fitted band by band, giving the
//! same bytes as the fit in memory; the command says which it does, leaves no store behind, and
//! refuses a budget too small for even one band.

use std::path::{Path, PathBuf};

use ptm_core::Layout;
use ptm_fit::synthetic::spread_lights;
use ptm_fit::{Capture, CaptureFiles, FitOptions, MemoryPlan, Residence, fit, fit_and_assess};
use ptm_tests::run_ptm;

/// Writes `count` PNG photographs of `width` × `height` of a bumpy, coloured surface and their
/// light file into `dir`; returns the light file.
fn write_png_capture(dir: &Path, width: u32, height: u32, count: usize) -> PathBuf {
    let lights = spread_lights(count, 0.25);
    let mut text = format!("{count}\n");
    for (k, light) in lights.iter().enumerate() {
        let [lx, ly, lz] = light.direction();
        let mut pixels = Vec::with_capacity(width as usize * height as usize * 3);
        for y in 0..height {
            for x in 0..width {
                let (nx, ny) = (0.35 * (x as f32 * 0.5).sin(), 0.3 * (y as f32 * 0.37).cos());
                let shade = (nx * lx + ny * ly + (1.0 - nx * nx - ny * ny).sqrt() * lz).max(0.0);
                for c in 0..3 {
                    let albedo = 0.3 + 0.2 * c as f32 + 0.2 * ((x + 2 * y) as f32 * 0.21).sin();
                    pixels.push((255.0 * (0.04 + 0.9 * albedo * shade)).round().clamp(0.0, 255.0) as u8);
                }
            }
        }
        let name = format!("img_{k:02}.png");
        image::save_buffer(dir.join(&name), &pixels, width, height, image::ExtendedColorType::Rgb8).unwrap();
        text += &format!("{name} {lx:.9} {ly:.9} {lz:.9}\n");
    }
    let path = dir.join("lights.lp");
    std::fs::write(&path, text).unwrap();
    path
}

/// The files of a directory, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> =
        std::fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    names
}

/// A budget under which the plan is banded with several bands of `rows` rows or fewer.
fn banded_budget(files: &CaptureFiles, options: &FitOptions, rows: u32) -> u64 {
    let least = MemoryPlan::new(files.width(), files.height(), files.len(), options, u64::MAX).unwrap().banded;
    let mut budget = least;
    loop {
        let plan = files.plan(options, budget + 1).unwrap();
        match plan.residence {
            Residence::Banded { rows: r, .. } if r <= rows => budget += 1 + budget / 64,
            _ => return budget,
        }
    }
}

#[test]
fn the_banded_fit_writes_the_same_bytes_as_the_fit_in_memory() {
    let dir = tempfile::tempdir().unwrap();
    let lp = write_png_capture(dir.path(), 61, 37, 14);
    let files = CaptureFiles::open(&lp).unwrap();
    for (format, layout) in [("LRGB", Layout::Lrgb), ("RGB", Layout::Rgb)] {
        let options = FitOptions { layout, held_out: vec![4], ..FitOptions::default() };
        let budget = banded_budget(&files, &options, 5);
        let plan = files.plan(&options, budget).unwrap();
        let Residence::Banded { rows, .. } = plan.residence else { panic!("{plan:?}") };
        assert!(rows < 37 && plan.banded <= budget, "{plan:?}");

        let before = listing(dir.path());
        let run = |out: &Path, extra: &[&str]| {
            let mut args: Vec<std::ffi::OsString> = vec!["fit".into(), lp.clone().into(), "-o".into(), out.into()];
            args.extend(["--format", format, "--leave-out", "5", "--ceiling"].map(Into::into));
            args.extend(extra.iter().map(Into::into));
            let output = run_ptm(args);
            let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
            assert!(output.status.success(), "{stderr}");
            (String::from_utf8_lossy(&output.stdout).into_owned(), stderr)
        };
        let (in_memory, banded) = (dir.path().join("memory.ptm"), dir.path().join("banded.ptm"));
        let (memory_report, memory_said) = run(&in_memory, &[]);
        let budget_arg = budget.to_string();
        let (banded_report, banded_said) = run(&banded, &["--memory", &budget_arg]);
        assert!(memory_said.contains("fitting in memory"), "{memory_said}");
        assert!(
            banded_said.contains("fitting band by band from a store on disk") && banded_said.contains("allowed"),
            "{banded_said}"
        );
        assert_eq!(std::fs::read(&in_memory).unwrap(), std::fs::read(&banded).unwrap(), "{format}: the files differ");
        // The report (and the float ceiling) are the same figures, taken band by band.
        assert_eq!(memory_report, banded_report);
        assert!(banded_report.contains("float least-squares ceiling, held out"), "{banded_report}");
        // The store is gone: only the two outputs were added.
        let mut expected = before.clone();
        expected.extend(["banded.ptm".to_owned(), "memory.ptm".to_owned()]);
        expected.sort();
        expected.dedup();
        assert_eq!(listing(dir.path()), expected);
    }
}

#[test]
fn the_library_store_fits_like_the_capture_in_memory() {
    let dir = tempfile::tempdir().unwrap();
    let lp = write_png_capture(dir.path(), 23, 19, 11);
    let capture = Capture::load(&lp, None).unwrap();
    for keep_floats in [false, true] {
        for rows in [1, 3, 19] {
            let stored = CaptureFiles::open(&lp).unwrap().store(dir.path(), rows, keep_floats, None).unwrap();
            assert_eq!(stored.band_rows(), rows);
            let options = FitOptions { held_out: vec![0, 7], ..FitOptions::default() };
            let (banded, report) = stored.fit_and_assess(&options, None).unwrap();
            let (memory, memory_report) = fit_and_assess(&capture, &options, None).unwrap();
            assert_eq!(banded.map.planes(), memory.map.planes(), "{rows} rows, floats kept {keep_floats}");
            assert_eq!(banded.map.albedo(), memory.map.albedo());
            assert_eq!(fit(&capture, &options, None).unwrap().map.planes(), memory.map.planes());
            // The fit's own report is assess's.
            assert_eq!(memory_report, ptm_fit::assess(&capture, &memory.map, &options.held_out));
            for (a, b) in report.images.iter().zip(&memory_report.images) {
                assert!((a.rmse - b.rmse).abs() <= 1e-9 * b.rmse, "{a:?} {b:?}");
            }
        }
    }
}

#[test]
fn a_budget_too_small_for_one_band_is_refused_and_a_bad_store_named() {
    let dir = tempfile::tempdir().unwrap();
    let lp = write_png_capture(dir.path(), 16, 12, 9);
    let out = dir.path().join("out.ptm");
    let fit_with = |extra: &[&str]| {
        let mut args: Vec<std::ffi::OsString> = vec!["fit".into(), lp.clone().into(), "-o".into(), out.clone().into()];
        args.extend(extra.iter().map(Into::into));
        run_ptm(args)
    };
    let output = fit_with(&["--memory", "300"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "{stderr}");
    assert!(
        stderr.contains("the 9 photographs of 16 × 12 need")
            && stderr.contains("band by band from a store on disk")
            && stderr.contains("--memory"),
        "{stderr}"
    );
    assert!(!out.exists());
    // A store directory that does not exist is named, with the option to choose another.
    let output = fit_with(&["--memory", "3000", "--store-dir", "/nonexistent/ptm-store"]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "{stderr}");
    assert!(stderr.contains("/nonexistent/ptm-store") && stderr.contains("--store-dir"), "{stderr}");
    assert!(!out.exists());
}
