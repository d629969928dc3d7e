//! The fitter (issue 8): HP's own fit of the fixture, synthetic captures fitted back, held-out
//! prediction against the float least-squares ceiling, bad input, and `ptm fit`.

use std::path::Path;

use ptm_core::synthetic::{SeededRng, from_normals};
use ptm_core::{Basis, Layout, Light, MapParts, Quantisation, ReflectanceMap, SourceInfo};
use ptm_fit::synthetic::{render_capture, spread_lights};
use ptm_fit::{Capture, Design, FitError, FitOptions, Photo, Rounding, assess, fit, float_ceiling};
use ptm_tests::{fixture, run_ptm};

fn fixture_capture() -> Capture {
    Capture::load(&fixture("ptmfitter-8x5/reference_8x5.lp"), None).expect("the fixture capture loads")
}

/// The largest and the root-mean-square difference of two maps' renders under `lights`.
fn render_difference(a: &ReflectanceMap, b: &ReflectanceMap, lights: &[Light]) -> (f32, f32) {
    let (mut worst, mut sum, mut n) = (0f32, 0f64, 0usize);
    for &light in lights {
        for y in 0..a.height() {
            for x in 0..a.width() {
                let (p, q) = (a.evaluate(x, y, light), b.evaluate(x, y, light));
                for (u, v) in p.iter().zip(q) {
                    let d = u.clamp(0.0, 255.0) - v.clamp(0.0, 255.0);
                    worst = worst.max(d.abs());
                    sum += f64::from(d * d);
                    n += 1;
                }
            }
        }
    }
    (worst, (sum / n as f64).sqrt() as f32)
}

/// Lights at the capture's elevations but between its azimuths: (lu, lv) on rings of radius
/// 0.96..0.996, where the 12 fixture lights lie.
fn lights_between_the_fixture_lights() -> Vec<Light> {
    (0..24).map(|i| Light::from_angles(0.13 + i as f32 * 0.2618, 0.09 + 0.008 * (i % 24) as f32)).collect()
}

#[test]
fn fixture_fit_renders_like_hps_own_fit() {
    let capture = fixture_capture();
    let ours = fit(&capture, &FitOptions::default(), None).unwrap().map;
    let hp = ptm_io::open(fixture("ptmfitter-8x5/reference_8x5.ptm")).expect("HP's reference PTM reads").map;
    let capture_lights: Vec<Light> = capture.photos().iter().map(|p| p.light).collect();
    let (worst, rms) = render_difference(&ours, &hp, &capture_lights);
    eprintln!("ours vs HP at the 12 capture lights: worst {worst:.2}, rms {rms:.3}");
    // Measured: worst 1.35, RMS 0.43 grey levels (of 255), at the capture's lights and between them.
    assert!(worst <= 2.0 && rms <= 0.6, "at the capture lights: worst {worst}, rms {rms}");
    let (worst, rms) = render_difference(&ours, &hp, &lights_between_the_fixture_lights());
    eprintln!("ours vs HP between the capture lights: worst {worst:.2}, rms {rms:.3}");
    assert!(worst <= 2.0 && rms <= 0.6, "between the capture lights: worst {worst}, rms {rms}");
    // Far from every light of the capture (all within 16° of the horizon) both fits
    // extrapolate; they still agree to a few grey levels.
    let overhead: Vec<Light> = (0..8).map(|i| Light::from_angles(i as f32 * 0.785, 1.2)).collect();
    let (worst, rms) = render_difference(&ours, &hp, &overhead);
    eprintln!("ours vs HP at high lights: worst {worst:.2}, rms {rms:.3}");
    // Measured: worst 4.77, RMS 1.41.
    assert!(worst <= 6.0 && rms <= 2.0, "at high lights: worst {worst}, rms {rms}");
    // HP's split: the colour block holds the source colour (the brightest photograph).
    let brightest = &capture.photos()[0].pixels;
    for i in 0..ours.pixel_count() {
        for c in 0..3 {
            let d = i32::from(ours.albedo()[c][i]) - i32::from(brightest[i * 3 + c]);
            assert!(
                d.abs() <= 4,
                "pixel {i} channel {c}: colour {} vs photograph {}",
                ours.albedo()[c][i],
                brightest[i * 3 + c]
            );
        }
    }
}

/// An RGB PTM whose three channels are the luminance of `from_normals` tinted per pixel, with
/// the true float coefficients of every pixel.
fn tinted_sphere(size: u32) -> (ReflectanceMap, Vec<[[f32; 6]; 3]>) {
    let normal = |x: u32, y: u32| {
        let u = (x as f32 - size as f32 / 2.0) / size as f32 * 0.8;
        let v = (size as f32 / 2.0 - y as f32) / size as f32 * 0.8;
        let z = (1.0 - u * u - v * v).sqrt();
        [u, v, z]
    };
    let tint = |x: u32, y: u32| [200 - (x * 3 % 90) as u8, 120 + (y * 5 % 100) as u8, 160];
    let lum = from_normals(size, size, normal, tint).unwrap();
    let terms = 6;
    let mut truth = Vec::new();
    let mut values = vec![vec![0f32; lum.pixel_count()]; 18];
    for y in 0..size {
        for x in 0..size {
            let mut a = [0f32; 6];
            lum.coefficients_at(0, x, y, &mut a);
            let rgb = lum.albedo_at(x, y);
            let per_channel = rgb.map(|c| a.map(|v| v * f32::from(c) / 255.0));
            let i = lum.index(x, y);
            for (c, coefs) in per_channel.iter().enumerate() {
                for (j, v) in coefs.iter().enumerate() {
                    values[c * terms + j][i] = *v;
                }
            }
            truth.push(per_channel);
        }
    }
    // Store the truth at a fine quantisation (bytes are what a map holds).
    let ranges: Vec<(f32, f32)> = (0..terms)
        .map(|j| {
            let all = (0..3).flat_map(|c| values[c * terms + j].iter().copied());
            all.fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)))
        })
        .collect();
    let q = ptm_fit::choose_quantisation(Basis::Ptm, &ranges);
    let coefficients = values
        .iter()
        .enumerate()
        .map(|(p, plane)| {
            let a = q.affine(0, p % terms);
            plane.iter().map(|v| ((v - a.add) / a.mul).round().clamp(0.0, 255.0) as u8).collect()
        })
        .collect();
    let map = ReflectanceMap::new(MapParts {
        width: size,
        height: size,
        basis: Basis::Ptm,
        layout: Layout::Rgb,
        quantisation: q.clone(),
        coefficients,
        albedo: Vec::new(),
        source: SourceInfo::default(),
    })
    .unwrap();
    // The truth is what the stored bytes mean.
    let truth = (0..map.pixel_count())
        .map(|i| {
            let (x, y) = ((i % size as usize) as u32, (i / size as usize) as u32);
            let mut t = [[0f32; 6]; 3];
            for (c, tc) in t.iter_mut().enumerate() {
                map.coefficients_at(c, x, y, tc);
            }
            t
        })
        .collect();
    (map, truth)
}

/// The largest change of coefficient j caused by rounding every photograph to bytes: at most
/// half a grey level per photograph, weighted by column j of the pseudo-inverse.
fn rounding_bound(design: &Design, term: usize) -> f32 {
    (0..design.lights()).map(|k| 0.5 * design.column(k)[term].abs()).sum()
}

#[test]
fn synthetic_rgb_capture_fits_back_to_its_coefficients() {
    let (truth_map, truth) = tinted_sphere(24);
    // Lights above 45°, where the sphere's luminance stays inside 0..255 (nothing clips).
    let lights = spread_lights(30, 0.8);
    let capture = render_capture(&truth_map, &lights);
    // Nearest rounding keeps every coefficient within half a step (lattice rounding trades that
    // for smaller render errors, checked below).
    let options = FitOptions { layout: Layout::Rgb, rounding: Rounding::Nearest, ..FitOptions::default() };
    let fitted = fit(&capture, &options, None).unwrap().map;
    let lattice = fit(&capture, &FitOptions { rounding: Rounding::Lattice, ..options.clone() }, None).unwrap().map;
    let (nearest_rmse, lattice_rmse) =
        (assess(&capture, &fitted, &[]).fitted.unwrap().rmse, assess(&capture, &lattice, &[]).fitted.unwrap().rmse);
    eprintln!("RGB synthetic render RMSE: nearest rounding {nearest_rmse:.4}, lattice rounding {lattice_rmse:.4}");
    assert!(lattice_rmse <= nearest_rmse, "lattice {lattice_rmse} vs nearest {nearest_rmse}");
    let design = Design::new(Basis::Ptm, &lights).unwrap();
    let mut worst_ratio = 0f32;
    for (i, t) in truth.iter().enumerate() {
        let (x, y) = ((i % 24) as u32, (i / 24) as u32);
        for (c, tc) in t.iter().enumerate() {
            let mut got = [0f32; 6];
            fitted.coefficients_at(c, x, y, &mut got);
            for j in 0..6 {
                let step = fitted.quantisation().affine(0, j).mul;
                let bound = step / 2.0 + rounding_bound(&design, j) + 1e-3;
                let error = (got[j] - tc[j]).abs();
                worst_ratio = worst_ratio.max(error / bound);
                assert!(error <= bound, "pixel {i} channel {c} term {j}: {} vs {} (bound {bound})", got[j], tc[j]);
            }
        }
    }
    eprintln!("worst coefficient error / bound: {worst_ratio:.3}");
}

#[test]
fn synthetic_lrgb_capture_relights_like_its_source() {
    let normal = |x: u32, y: u32| {
        let (u, v) = ((x as f32 - 16.0) / 40.0, (16.0 - y as f32) / 40.0);
        [u, v, (1.0 - u * u - v * v).sqrt()]
    };
    let truth = from_normals(32, 32, normal, |x, y| [(100 + x * 4) as u8, (200 - y * 3) as u8, 90]).unwrap();
    let lights = spread_lights(25, 0.8);
    let capture = render_capture(&truth, &lights);
    let fitted = fit(&capture, &FitOptions::default(), None).unwrap().map;
    let (worst, rms) = render_difference(&fitted, &truth, &lights);
    eprintln!("LRGB synthetic at the capture lights: worst {worst:.2}, rms {rms:.3}");
    // Photographs are rounded to bytes, colour bytes and the luminance are quantised: together
    // about a grey level.
    assert!(worst <= 2.5 && rms <= 0.8, "at the capture's lights: worst {worst}, rms {rms}");
    let (worst, rms) = render_difference(&fitted, &truth, &spread_lights(7, 0.9));
    eprintln!("LRGB synthetic at other lights: worst {worst:.2}, rms {rms:.3}");
    assert!(worst <= 2.5 && rms <= 0.8, "at other lights: worst {worst}, rms {rms}");
}

#[test]
fn synthetic_hsh_capture_fits_back_to_its_coefficients() {
    for order in [2u8, 3] {
        let basis = Basis::Hsh { order };
        let terms = basis.term_count();
        let (w, h) = (16u32, 12u32);
        let mut rng = SeededRng::new(u64::from(order));
        // Term 0 carries the mean brightness; the others vary it by a few tens of grey levels.
        let scale: Vec<f32> = (0..terms).map(|j| if j == 0 { 0.5 } else { 0.15 / j as f32 }).collect();
        let bias: Vec<f32> = (0..terms).map(|j| if j == 0 { 0.6 } else { -0.075 / j as f32 }).collect();
        let coefficients =
            (0..3 * terms).map(|_| (0..w * h).map(|_| (rng.next_u64() >> 56) as u8).collect::<Vec<u8>>()).collect();
        let truth = ReflectanceMap::new(MapParts {
            width: w,
            height: h,
            basis,
            layout: Layout::Rgb,
            quantisation: Quantisation::unit(scale, bias),
            coefficients,
            albedo: Vec::new(),
            source: SourceInfo::default(),
        })
        .unwrap();
        let lights = spread_lights(40, 0.35);
        let capture = render_capture(&truth, &lights);
        let clipped = capture.photos().iter().flat_map(|p| &p.pixels).filter(|&&v| v == 0 || v == 255).count();
        assert_eq!(clipped, 0, "the truth must not clip, or least squares cannot recover it");
        let fitted = fit(
            &capture,
            &FitOptions { basis, layout: Layout::Rgb, rounding: Rounding::Nearest, ..FitOptions::default() },
            None,
        )
        .unwrap()
        .map;
        let design = Design::new(basis, &lights).unwrap();
        for y in 0..h {
            for x in 0..w {
                for c in 0..3 {
                    let (mut got, mut want) = ([0f32; 16], [0f32; 16]);
                    fitted.coefficients_at(c, x, y, &mut got);
                    truth.coefficients_at(c, x, y, &mut want);
                    for j in 0..terms {
                        let bound = fitted.quantisation().affine(0, j).mul / 2.0 + rounding_bound(&design, j) + 1e-3;
                        assert!(
                            (got[j] - want[j]).abs() <= bound,
                            "HSH {order} ({x},{y}) c{c} term {j}: {} vs {} (bound {bound})",
                            got[j],
                            want[j]
                        );
                    }
                }
            }
        }
    }
}

/// The held-out PSNR of the written map and of the float least-squares fit of the same model.
fn held_out_gap(capture: &Capture, layout: Layout, held_out: &[usize]) -> (f64, f64) {
    let options = FitOptions { basis: Basis::Ptm, layout, held_out: held_out.to_vec(), ..FitOptions::default() };
    let map = fit(capture, &options, None).unwrap().map;
    let ours = assess(capture, &map, held_out).held_out.unwrap().psnr;
    let ceiling = float_ceiling(capture, &options).unwrap().held_out.unwrap().psnr;
    (ours, ceiling)
}

/// A glossy, bumpy, textured surface: not a polynomial, so the fit has a real residual.
fn glossy_capture(size: u32, lights: &[Light]) -> Capture {
    let photos = lights
        .iter()
        .enumerate()
        .map(|(k, &light)| {
            let [lx, ly, lz] = light.direction();
            let mut pixels = Vec::with_capacity((size * size * 3) as usize);
            for y in 0..size {
                for x in 0..size {
                    let (u, v) = (x as f32 / size as f32, y as f32 / size as f32);
                    let (nx, ny) = (0.4 * (u * 17.0).sin() * (v * 5.0).cos(), 0.4 * (v * 13.0).sin());
                    let nz = (1.0 - nx * nx - ny * ny).sqrt();
                    let diffuse = (nx * lx + ny * ly + nz * lz).max(0.0);
                    let hz = lz + 1.0;
                    let hl = (lx * lx + ly * ly + hz * hz).sqrt();
                    let gloss = ((nx * lx + ny * ly + nz * hz) / hl).max(0.0).powi(12);
                    for a in [0.55 + 0.4 * (u * 9.0).sin(), 0.5 + 0.3 * (v * 5.0).cos(), 0.35] {
                        pixels
                            .push((255.0 * (0.05 + 0.8 * a * diffuse + 0.15 * gloss)).round().clamp(0.0, 255.0) as u8);
                    }
                }
            }
            Photo { name: format!("glossy_{k:02}.png"), light, pixels }
        })
        .collect();
    Capture::new(size, size, photos).unwrap()
}

#[test]
fn held_out_photographs_are_predicted_within_the_c_fitters_gap_of_the_float_ceiling() {
    // The best C fitter measured reaches within 0.06 dB (RGB) and 0.25 dB (LRGB) of the float
    // least-squares fit on held-out photographs.
    let fixture = fixture_capture();
    let synthetic = glossy_capture(48, &spread_lights(40, 0.25));
    for (name, capture, held_out) in
        [("fixture", &fixture, vec![3usize, 9]), ("synthetic", &synthetic, vec![4usize, 11, 19, 27, 35])]
    {
        for (layout, allowed) in [(Layout::Rgb, 0.06), (Layout::Lrgb, 0.25)] {
            let (ours, ceiling) = held_out_gap(capture, layout, &held_out);
            eprintln!(
                "{name} {}: held-out PSNR {ours:.3} dB, float ceiling {ceiling:.3} dB, gap {:.3} dB",
                layout.name(),
                ceiling - ours
            );
            assert!(ceiling - ours <= allowed, "{name} {}: {ours} dB vs ceiling {ceiling} dB", layout.name());
        }
    }
}

#[test]
fn quality_report_counts_every_photograph() {
    let capture = fixture_capture();
    let options = FitOptions { held_out: vec![0, 5], ..FitOptions::default() };
    let map = fit(&capture, &options, None).unwrap().map;
    let report = assess(&capture, &map, &options.held_out);
    assert_eq!(report.images.len(), 12);
    assert_eq!(report.images.iter().filter(|q| q.held_out).count(), 2);
    assert_eq!(report.held_out.unwrap().images, 2);
    assert_eq!(report.fitted.unwrap().images, 10);
    // The fit is the least-squares optimum on the fitted photographs, so they are predicted
    // better than the ones it never saw.
    assert!(report.fitted.unwrap().rmse < report.held_out.unwrap().rmse, "{}", report.to_text());
    let text = report.to_text();
    assert!(text.contains("IMG_0005.jpg") && text.contains("(held out)") && text.contains("all held out"), "{text}");
}

/// Writes a light file and copies of fixture photographs into `dir`.
fn write_capture(dir: &Path, lines: &[(&str, &str)]) -> std::path::PathBuf {
    let mut text = String::new();
    for (image, light) in lines {
        let source = fixture(&format!("ptmfitter-8x5/{image}"));
        if source.exists() {
            std::fs::copy(source, dir.join(image)).unwrap();
        }
        text += &format!("{image} {light}\n");
    }
    let path = dir.join("lights.lp");
    std::fs::write(&path, text).unwrap();
    path
}

fn as_refs(lines: &[(String, String)]) -> Vec<(&str, &str)> {
    lines.iter().map(|(a, b)| (a.as_str(), b.as_str())).collect()
}

fn fixture_lines() -> Vec<(String, String)> {
    let text = std::fs::read_to_string(fixture("ptmfitter-8x5/reference_8x5.lp")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let (name, light) = l.split_once(' ').unwrap();
            (name.to_owned(), light.to_owned())
        })
        .collect()
}

#[test]
fn bad_captures_are_refused_before_the_fit() {
    let dir = tempfile::tempdir().unwrap();
    let lines = fixture_lines();

    // A missing image names the image and the light-file line.
    let mut missing = lines.clone();
    missing[4].0 = "nowhere.jpg".into();
    let e = Capture::load(&write_capture(dir.path(), &as_refs(&missing)), None).unwrap_err();
    assert!(matches!(e, FitError::Image { line: 5, .. }) && e.to_string().contains("nowhere.jpg"), "{e}");

    // An unreadable image.
    std::fs::write(dir.path().join("broken.jpg"), b"not a JPEG at all").unwrap();
    let mut broken = lines.clone();
    broken[2].0 = "broken.jpg".into();
    let e = Capture::load(&write_capture(dir.path(), &as_refs(&broken)), None).unwrap_err();
    assert!(e.to_string().contains("broken.jpg") && e.to_string().contains("line 3"), "{e}");

    // Images of different sizes.
    image::RgbImage::new(9, 5).save(dir.path().join("wide.png")).unwrap();
    let mut sizes = lines.clone();
    sizes[7].0 = "wide.png".into();
    let e = Capture::load(&write_capture(dir.path(), &as_refs(&sizes)), None).unwrap_err();
    assert!(matches!(e, FitError::SizeMismatch { width: 9, first_width: 8, .. }), "{e}");

    // Fewer than six lights.
    let capture = Capture::load(&write_capture(dir.path(), &as_refs(&lines[..5])), None).unwrap();
    let e = fit(&capture, &FitOptions::default(), None).unwrap_err();
    assert!(matches!(e, FitError::TooFewLights { count: 5, needed: 6, .. }), "{e}");

    // Leaving images out counts too.
    let capture = fixture_capture();
    let options = FitOptions { held_out: (0..7).collect(), ..FitOptions::default() };
    assert!(matches!(fit(&capture, &options, None), Err(FitError::TooFewLights { count: 5, .. })));

    // Lights that do not span the basis: all photographs under one light.
    let same: Vec<(String, String)> = lines.iter().map(|(n, _)| (n.clone(), "0.6 0 0.8".to_owned())).collect();
    let capture = Capture::load(&write_capture(dir.path(), &as_refs(&same)), None).unwrap();
    let e = fit(&capture, &FitOptions::default(), None).unwrap_err();
    assert!(matches!(e, FitError::Degenerate { .. }) && e.to_string().contains("do not span"), "{e}");

    // Non-unit light vectors: a warning, and the fit uses the normalised direction.
    let doubled: Vec<(String, String)> = lines
        .iter()
        .map(|(n, l)| {
            (
                n.clone(),
                l.split(' ').map(|v| (2.0 * v.parse::<f64>().unwrap()).to_string()).collect::<Vec<_>>().join(" "),
            )
        })
        .collect();
    let capture = Capture::load(&write_capture(dir.path(), &as_refs(&doubled)), None).unwrap();
    assert_eq!(capture.warnings().len(), 12, "{:?}", capture.warnings());
    assert!(capture.warnings()[0].contains("not 1; it was normalised"));
    let reference = fixture_capture();
    for (a, b) in capture.photos().iter().zip(reference.photos()) {
        assert!((a.light.lu() - b.light.lu()).abs() < 1e-6 && (a.light.lv() - b.light.lv()).abs() < 1e-6);
    }

    // An unknown leave-out name.
    assert!(matches!(reference.indices_of(&["IMG_9999.jpg".into()]), Err(FitError::UnknownLeaveOut(..))));
    assert_eq!(reference.indices_of(&["IMG_0003.jpg".into(), "12".into()]).unwrap(), vec![3, 11]);
}

#[test]
fn ptm_fit_writes_a_ptm_and_reports_held_out_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("fitted.ptm");
    let lp = fixture("ptmfitter-8x5/reference_8x5.lp");
    let output = run_ptm([
        "fit".as_ref(),
        lp.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--leave-out".as_ref(),
        "IMG_0003.jpg,10".as_ref(),
        "--ceiling".as_ref(),
    ]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "stdout: {stdout}\nstderr: {stderr}");
    assert!(stdout.contains("all held out") && stdout.contains("float least-squares ceiling, held out"), "{stdout}");
    assert_eq!(stdout.lines().filter(|l| l.contains("(held out)")).count(), 2, "{stdout}");
    let written = ptm_io::open(&out).unwrap().map;
    assert_eq!((written.width(), written.height(), written.layout()), (8, 5, Layout::Lrgb));
    // The file holds the same map as the library fit with the same options.
    let capture = fixture_capture();
    let library = fit(&capture, &FitOptions { held_out: vec![3, 9], ..FitOptions::default() }, None).unwrap().map;
    assert_eq!(written.planes(), library.planes());
    assert_eq!(written.albedo(), library.albedo());
}

#[test]
fn ptm_fit_refuses_bad_input_with_the_place() {
    let dir = tempfile::tempdir().unwrap();
    let lp = dir.path().join("five.lp");
    std::fs::write(&lp, "7\nIMG_0000.jpg 0 0 1\n").unwrap();
    let output = run_ptm(["fit".as_ref(), lp.as_os_str(), "-o".as_ref(), dir.path().join("x.ptm").as_os_str()]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.contains("five.lp line 1: the count line says 7 lights, but 1 follow"), "{stderr}");
    let output = run_ptm([
        "fit".as_ref(),
        fixture("ptmfitter-8x5/reference_8x5.lp").as_os_str(),
        "-o".as_ref(),
        dir.path().join("x.ptm").as_os_str(),
        "--basis".as_ref(),
        "hsh3".as_ref(),
        "--format".as_ref(),
        "LRGB".as_ref(),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success() && stderr.contains("--format rti"), "{stderr}");
}

/// A copy of the fixture capture in a fresh directory, and its light file there.
fn capture_copy() -> (tempfile::TempDir, std::path::PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    for entry in std::fs::read_dir(fixture("ptmfitter-8x5")).unwrap() {
        let path = entry.unwrap().path();
        std::fs::copy(&path, dir.path().join(path.file_name().unwrap())).unwrap();
    }
    let lp = dir.path().join("reference_8x5.lp");
    (dir, lp)
}

#[test]
fn ptm_fit_never_overwrites_its_inputs() {
    let (dir, lp) = capture_copy();
    let photo = dir.path().join("IMG_0004.jpg");
    let link = dir.path().join("link.lp");
    std::os::unix::fs::symlink(&lp, &link).unwrap();
    for (target, expected) in [
        (&lp, "the output is the light file"),
        (&link, "the output is the light file"),
        (&photo, "the output is the photograph"),
    ] {
        let before = std::fs::read(target).unwrap();
        let output = run_ptm(["fit".as_ref(), lp.as_os_str(), "-o".as_ref(), target.as_os_str()]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success() && stderr.contains(expected), "{stderr}");
        assert_eq!(std::fs::read(target).unwrap(), before, "{} was changed", target.display());
    }
}

#[test]
fn ptm_fit_refuses_absurd_lights_caps_threads_and_checks_memory_first() {
    let (dir, lp) = capture_copy();
    let out = dir.path().join("out.ptm");
    // 1e308 is finite, but its length overflows: it must not become an overhead light.
    let text = std::fs::read_to_string(&lp).unwrap();
    let absurd = dir.path().join("absurd.lp");
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[3] = "IMG_0002.jpg 1e308 1e308 1e308".into();
    std::fs::write(&absurd, lines.join("\n")).unwrap();
    let output = run_ptm(["fit".as_ref(), absurd.as_os_str(), "-o".as_ref(), out.as_os_str()]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success() && stderr.contains("absurd.lp line 4: the light vector of IMG_0002.jpg"),
        "{stderr}"
    );

    // --threads 100000 is refused at once as a usage error naming the allowed range (it used to
    // hang); the cap is the one of every command (ptm-cli's ThreadArgs).
    let output = run_ptm([
        "fit".as_ref(),
        lp.as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
        "--threads".as_ref(),
        "100000".as_ref(),
        "--no-report".as_ref(),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--threads") && stderr.contains("256"), "{stderr}");

    // A budget below what 12 photographs of 8 × 5 need, in memory and band by band from a
    // store on disk, is refused before decoding, naming the figures and the option.
    assert!(!out.exists());
    let output =
        run_ptm(["fit".as_ref(), lp.as_os_str(), "-o".as_ref(), out.as_os_str(), "--memory".as_ref(), "500".as_ref()]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "{stderr}");
    assert!(
        stderr.contains("the 12 photographs of 8 × 5 need")
            && stderr.contains("band by band")
            && stderr.contains("--memory"),
        "{stderr}"
    );
    assert!(!out.exists());
    let needed = Capture::memory_needed(8, 5, 12);
    assert!(needed >= 12 * 8 * 5 * 3, "{needed}");
}

#[test]
fn rejecting_a_black_photograph_is_leaving_it_out() {
    // Photograph 4 is black everywhere: --reject-dark removes it from every pixel's fit, which
    // must give the fit without it (the per-pixel refit is exact, not an approximation).
    let capture = fixture_capture();
    let mut photos = capture.photos().to_vec();
    photos[4].pixels.iter_mut().for_each(|v| *v = 0);
    let darkened = Capture::new(capture.width(), capture.height(), photos.clone()).unwrap();
    let without: Vec<Photo> = photos.iter().enumerate().filter(|(i, _)| *i != 4).map(|(_, p)| p.clone()).collect();
    let without = Capture::new(capture.width(), capture.height(), without).unwrap();
    for layout in [Layout::Rgb, Layout::Lrgb] {
        let rejecting = FitOptions {
            layout,
            rejection: Some(ptm_fit::Rejection { dark: 1, bright: 255 }),
            ..FitOptions::default()
        };
        let fitted = fit(&darkened, &rejecting, None).unwrap();
        assert_eq!(fitted.rejected, [40, 40, 0], "{layout:?}: one sample of each of the 40 pixels");
        let left_out = fit(&without, &FitOptions { layout, ..FitOptions::default() }, None).unwrap().map;
        let worst = fitted
            .map
            .planes()
            .iter()
            .zip(left_out.planes())
            .map(|(a, b)| ptm_tests::max_abs_diff(a, b))
            .max()
            .unwrap();
        assert!(worst <= 1, "{layout:?}: coefficients differ by {worst} steps");
        if layout == Layout::Lrgb {
            assert!(ptm_tests::max_abs_diff(&fitted.map.albedo().concat(), &left_out.albedo().concat()) <= 1);
        }
    }
}

#[test]
fn rejection_effect_on_held_out_psnr() {
    // The real capture: 12 photographs at 5°–16° elevation, many pixels in shadow under some.
    let capture = fixture_capture();
    let held_out = vec![3, 9];
    for (dark, bright) in [(0u8, 255u8), (8, 255), (16, 255), (8, 250)] {
        let rejection = (dark, bright) != (0, 255);
        let options = FitOptions {
            held_out: held_out.clone(),
            rejection: rejection.then_some(ptm_fit::Rejection { dark, bright }),
            ..FitOptions::default()
        };
        let fitted = fit(&capture, &options, None).unwrap();
        let report = assess(&capture, &fitted.map, &held_out);
        let (f, h) = (report.fitted.unwrap().psnr, report.held_out.unwrap().psnr);
        eprintln!(
            "fixture, reject below {dark} / above {bright}: {:?} (samples, pixels refitted, too few); PSNR fitted {f:.3} dB, held out {h:.3} dB",
            fitted.rejected
        );
        // Rejection may cost a little on the samples it ignores, never the fit as a whole.
        assert!(h > 40.0 && f > 40.0, "{f} {h}");
    }
}
