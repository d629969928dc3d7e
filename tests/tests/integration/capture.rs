//! From the camera to the map (issue 18): lights detected from the highlight on a glossy sphere
//! in generated captures, measured against the true lights, and the fit they give.

use ptm_core::Light;
use ptm_core::NormalMap;
use ptm_fit::lights::{Camera, DetectOptions, GreyPhoto, Sphere, angle_between, detect};
use ptm_fit::surface::HeightMap;
use ptm_fit::synthetic::{SphereCapture, SphereScene, spread_lights};
use ptm_fit::{Capture, FitError, FitOptions, LightFile, Photo, assess, fit};
use ptm_tests::run_ptm;

fn grey(capture: &Capture) -> Vec<GreyPhoto> {
    capture
        .photos()
        .iter()
        .map(|p| GreyPhoto::from_rgb(p.name.clone(), capture.width(), capture.height(), &p.pixels))
        .collect()
}

/// Mean and worst angle (degrees) between detected and true lights.
fn errors(detected: &[[f64; 3]], truth: &[Light]) -> (f64, f64) {
    let angles: Vec<f64> =
        detected.iter().zip(truth).map(|(d, t)| angle_between(*d, t.direction().map(f64::from))).collect();
    (angles.iter().sum::<f64>() / angles.len() as f64, angles.iter().copied().fold(0.0, f64::max))
}

/// The generated capture used throughout: 40 lights from 12° above the horizon to overhead.
fn scene() -> (SphereScene, SphereCapture) {
    let scene = SphereScene::new(384, 288);
    let capture = scene.render(&spread_lights(40, 0.21));
    (scene, capture)
}

#[test]
fn detected_lights_are_within_a_degree_of_the_true_ones() {
    let (scene, generated) = scene();
    let photos = grey(&generated.capture);
    let truth = &generated.lights;

    // The sphere found automatically.
    let found = detect(&photos, &DetectOptions::default()).expect("detection succeeds");
    assert_eq!(found.spheres.len(), 1, "{:?}", found.spheres);
    let (s, t) = (found.spheres[0], scene.spheres[0]);
    eprintln!("sphere found at ({:.3}, {:.3}) r {:.3}; true ({}, {}) r {}", s.cx, s.cy, s.radius, t.cx, t.cy, t.radius);
    assert!((s.cx - t.cx).abs() < 0.3 && (s.cy - t.cy).abs() < 0.3 && (s.radius - t.radius).abs() < 0.3, "{s:?}");
    let directions: Vec<_> = found.lights.iter().map(|l| l.direction).collect();
    let (mean, worst) = errors(&directions, truth);
    eprintln!("automatic sphere: mean error {mean:.3}°, worst {worst:.3}°");
    assert!(mean <= 1.0 && worst <= 2.0, "mean {mean}°, worst {worst}°");

    // The sphere given (slightly off, as a user would click it) and refined.
    let given = Sphere { cx: t.cx + 2.0, cy: t.cy - 1.5, radius: t.radius + 1.5 };
    let options = DetectOptions { spheres: vec![given], ..DetectOptions::default() };
    let refined = detect(&photos, &options).unwrap();
    let directions: Vec<_> = refined.lights.iter().map(|l| l.direction).collect();
    let (mean, worst) = errors(&directions, truth);
    eprintln!("given sphere, refined: mean error {mean:.3}°, worst {worst:.3}°");
    assert!(mean <= 1.0 && worst <= 2.0, "mean {mean}°, worst {worst}°");

    // Unrefined, the same offset makes the circle reach past the sphere, where the relief is
    // bright: detection refuses rather than guess.
    let raw = detect(&photos, &DetectOptions { refine: false, ..options });
    assert!(matches!(raw, Err(FitError::Highlights(_))), "{raw:?}");
}

#[test]
fn two_spheres_agree_and_average() {
    let mut scene = SphereScene::new(384, 288);
    let r = scene.spheres[0].radius;
    scene.spheres.push(Sphere { cx: 1.35 * r, cy: 288.0 - 1.35 * r, radius: r * 0.8 });
    let generated = scene.render(&spread_lights(24, 0.25));
    let found = detect(&grey(&generated.capture), &DetectOptions::default()).unwrap();
    assert_eq!(found.spheres.len(), 2, "{:?}", found.spheres);
    let directions: Vec<_> = found.lights.iter().map(|l| l.direction).collect();
    let (mean, worst) = errors(&directions, &generated.lights);
    let spread = found.lights.iter().map(|l| l.disagreement).fold(0.0, f64::max);
    eprintln!("two spheres: mean error {mean:.3}°, worst {worst:.3}°, largest disagreement {spread:.3}°");
    assert!(mean <= 1.0 && worst <= 2.0 && spread <= 2.0, "mean {mean}, worst {worst}, spread {spread}");
}

#[test]
fn perspective_detection_matches_a_perspective_free_scene_with_a_long_lens() {
    // The generator's camera is orthographic; with a very long focal length the perspective
    // model must give the same lights.
    let (_, generated) = scene();
    let photos = grey(&generated.capture);
    let ortho = detect(&photos, &DetectOptions::default()).unwrap();
    let options = DetectOptions { camera: Camera::Perspective { focal: 1e7 }, ..DetectOptions::default() };
    let tele = detect(&photos, &options).unwrap();
    for (a, b) in ortho.lights.iter().zip(&tele.lights) {
        assert!(angle_between(a.direction, b.direction) < 0.01, "{a:?} {b:?}");
    }
}

#[test]
fn no_highlight_and_two_highlights_are_refused() {
    let (_, generated) = scene();
    let mut photos = grey(&generated.capture);
    let sphere = generated.spheres[0];
    let (cx, cy, r) = (sphere.cx as usize, sphere.cy as usize, sphere.radius);
    let w = photos[0].width as usize;
    // Photograph 3: the highlight painted over with the sphere's dark; photograph 5: a second
    // highlight painted in.
    for y in cy - r as usize..cy + r as usize {
        for x in cx - r as usize..cx + r as usize {
            if ((x as f64 - sphere.cx).powi(2) + (y as f64 - sphere.cy).powi(2)).sqrt() < r * 0.99 {
                photos[3].luma[y * w + x] = 10;
            }
        }
    }
    // The second highlight: the real one's 9 × 9 neighbourhood copied half a radius away,
    // towards the far side of the sphere.
    let real = detect(&photos[5..6], &DetectOptions { spheres: vec![sphere], ..DetectOptions::default() }).unwrap();
    let h = real.lights[0].highlights[0];
    let (dx, dy) = (sphere.cx - h.x, sphere.cy - h.y);
    let d = (dx * dx + dy * dy).sqrt().max(1.0);
    let (hx, hy) = (h.x as usize, h.y as usize);
    let (px, py) = ((h.x + dx / d * r * 0.5) as usize, (h.y + dy / d * r * 0.5) as usize);
    for j in 0..9 {
        for i in 0..9 {
            let v = photos[5].luma[(hy + j - 4) * w + hx + i - 4];
            photos[5].luma[(py + j - 4) * w + px + i - 4] = v;
        }
    }
    let given = DetectOptions { spheres: vec![sphere], ..DetectOptions::default() };
    let error = detect(&photos, &given).unwrap_err();
    let text = error.to_string();
    eprintln!("{text}");
    assert!(matches!(error, FitError::Highlights(ref p) if p.len() == 2), "{text}");
    assert!(text.contains("photo_003.jpg: no highlight on the sphere"), "{text}");
    assert!(text.contains("photo_005.jpg: two highlights on the sphere"), "{text}");
}

/// The photographs cropped to the columns 0..width (the relief left of the sphere).
fn crop(capture: &Capture, width: u32) -> Capture {
    let w = capture.width() as usize;
    let photos = capture
        .photos()
        .iter()
        .map(|p| {
            let pixels =
                p.pixels.chunks_exact(w * 3).flat_map(|row| row[..width as usize * 3].iter().copied()).collect();
            Photo { name: p.name.clone(), light: p.light, pixels }
        })
        .collect();
    Capture::new(width, capture.height(), photos).unwrap()
}

/// The same photographs under other lights.
fn with_lights(capture: &Capture, lights: &[[f64; 3]]) -> Capture {
    let photos = capture
        .photos()
        .iter()
        .zip(lights)
        .map(|(p, l)| Photo { light: Light::from_direction(l[0] as f32, l[1] as f32, l[2] as f32), ..p.clone() })
        .collect();
    Capture::new(capture.width(), capture.height(), photos).unwrap()
}

#[test]
fn fit_with_detected_lights_is_within_0_2_db_of_the_fit_with_true_lights() {
    let (scene, generated) = scene();
    let found = detect(&grey(&generated.capture), &DetectOptions::default()).unwrap();
    let detected: Vec<_> = found.lights.iter().map(|l| l.direction).collect();
    // The relief left of the sphere; every fifth photograph held out.
    let relief = crop(&generated.capture, (scene.spheres[0].cx - scene.spheres[0].radius * 1.3) as u32);
    let held_out: Vec<usize> = (0..relief.photos().len()).step_by(5).collect();
    let options = FitOptions { held_out: held_out.clone(), ..FitOptions::default() };
    let true_map = fit(&relief, &options, None).unwrap().map;
    let detected_map = fit(&with_lights(&relief, &detected), &options, None).unwrap().map;
    // Both scored against the photographs under their true lights.
    let true_psnr = assess(&relief, &true_map, &held_out).held_out.unwrap().psnr;
    let detected_psnr = assess(&relief, &detected_map, &held_out).held_out.unwrap().psnr;
    eprintln!("held-out PSNR: true lights {true_psnr:.3} dB, detected lights {detected_psnr:.3} dB");
    assert!(true_psnr - detected_psnr <= 0.2, "true {true_psnr}, detected {detected_psnr}");
}

#[test]
fn ptm_lights_detect_then_ptm_fit() {
    let (_, generated) = scene();
    let dir = tempfile::tempdir().unwrap();
    let true_lp = generated.write(dir.path()).unwrap();
    let lp = dir.path().join("detected.lp");
    // Outside the photographs' directory, which is read as the list of photographs.
    let elsewhere = tempfile::tempdir().unwrap();
    let sheet = elsewhere.path().join("check.png");
    let out = run_ptm([
        "lights".as_ref(),
        "detect".as_ref(),
        dir.path().as_os_str(),
        "-o".as_ref(),
        lp.as_os_str(),
        "--check".as_ref(),
        sheet.as_os_str(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(stderr.contains("sphere at ("), "{stderr}");
    let detected = LightFile::read(&lp).unwrap();
    let truth = LightFile::read(&true_lp).unwrap();
    assert_eq!(detected.entries.len(), 40);
    // Names are relative to the light file, so the fit finds the photographs.
    assert_eq!(detected.entries[0].name, "photo_000.jpg");
    let directions: Vec<_> = detected.entries.iter().map(|e| e.direction).collect();
    let true_lights: Vec<Light> = truth
        .entries
        .iter()
        .map(|e| Light::from_direction(e.direction[0] as f32, e.direction[1] as f32, e.direction[2] as f32))
        .collect();
    let (mean, worst) = errors(&directions, &true_lights);
    assert!(mean <= 1.0 && worst <= 2.0, "mean {mean}, worst {worst}");
    // PTM_CAPTURE_SHEET=PATH keeps the sheet (docs/capture.md shows it).
    if let Some(keep) = std::env::var_os("PTM_CAPTURE_SHEET") {
        std::fs::copy(&sheet, keep).unwrap();
    }
    let sheet = image::open(&sheet).expect("the contact sheet is a PNG").into_rgb8();
    // 40 tiles of 96 in rows of 8, with red crosses.
    assert_eq!(sheet.dimensions(), (8 * 98 + 2, 5 * 98 + 2));
    assert!(sheet.pixels().any(|p| p.0 == [255, 40, 40]));

    let ptm = dir.path().join("out.ptm");
    let out = run_ptm(["fit".as_ref(), lp.as_os_str(), "-o".as_ref(), ptm.as_os_str(), "--no-report".as_ref()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(ptm_io::open(&ptm).is_ok());

    // The output may not be a photograph; a dome's light file is reused in order.
    let photo = dir.path().join("photo_000.jpg");
    let before = std::fs::read(&photo).unwrap();
    let out = run_ptm(["lights".as_ref(), "detect".as_ref(), dir.path().as_os_str(), "-o".as_ref(), photo.as_os_str()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("the output is the photograph"));
    assert_eq!(std::fs::read(&photo).unwrap(), before);
    let reused = dir.path().join("reused.lp");
    let out = run_ptm([
        "lights".as_ref(),
        "detect".as_ref(),
        dir.path().as_os_str(),
        "--dome".as_ref(),
        true_lp.as_os_str(),
        "-o".as_ref(),
        reused.as_os_str(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let reused = LightFile::read(&reused).unwrap();
    assert_eq!(reused.entries.len(), 40);
    for (a, b) in reused.entries.iter().zip(&truth.entries) {
        assert_eq!(a.name, b.name);
        assert!(angle_between(a.direction, b.direction) < 1e-4);
    }
}

/// The relief left of the sphere, cropped from a per-pixel buffer of `width` columns.
fn crop_values<T: Copy>(values: &[T], width: usize, keep: usize) -> Vec<T> {
    values.chunks_exact(width).flat_map(|row| row[..keep].iter().copied()).collect()
}

fn rms_after_planes(a: &HeightMap, b: &HeightMap) -> f32 {
    let (mut a, mut b) = (a.clone(), b.clone());
    a.remove_plane();
    b.remove_plane();
    (a.values.iter().zip(&b.values).map(|(x, y)| (x - y).powi(2)).sum::<f32>() / a.values.len() as f32).sqrt()
}

#[test]
fn height_from_the_fitted_map_matches_the_generated_relief() {
    let (scene, generated) = scene();
    let keep = (scene.spheres[0].cx - scene.spheres[0].radius * 1.3) as u32;
    let relief = crop(&generated.capture, keep);
    let map = fit(&relief, &FitOptions::default(), None).unwrap().map;
    let truth = HeightMap {
        width: keep,
        height: relief.height(),
        values: crop_values(&generated.height, scene.width as usize, keep as usize),
    };
    let (lo, hi) = truth.range();
    // The method alone: the true normals integrated.
    let true_normals = NormalMap::from_vectors(
        keep,
        relief.height(),
        crop_values(&generated.normals, scene.width as usize, keep as usize),
    );
    let method = rms_after_planes(&HeightMap::integrate(&true_normals), &truth);
    // The whole chain: photographs → fitted PTM → its normals → height.
    let chain = rms_after_planes(&HeightMap::integrate(map.normals()), &truth);
    eprintln!(
        "relief of {:.2} pixels: height RMS error {method:.3} px from the true normals, {chain:.3} px from the fitted map",
        hi - lo
    );
    assert!(method <= 0.01 * (hi - lo), "{method}");
    // Measured: 1.35 px RMS on a relief of 19.95 px (6.8%): the PTM's normals (the maximum of
    // the biquadratic) are biased where samples are in attached shadow.
    assert!(chain <= 0.08 * (hi - lo), "{chain}");
}

#[test]
fn ptm_normals_and_ptm_surface_write_what_they_say() {
    let (scene, generated) = scene();
    let keep = (scene.spheres[0].cx - scene.spheres[0].radius * 1.3) as u32;
    let relief = crop(&generated.capture, keep);
    let map = fit(&relief, &FitOptions::default(), None).unwrap().map;
    let dir = tempfile::tempdir().unwrap();
    let ptm = dir.path().join("relief.ptm");
    ptm_io::Registry::with_builtins().save(&map, &ptm, "LRGB", &ptm_io::WriteOptions::default()).unwrap();
    let reread = ptm_io::open(&ptm).unwrap().map;
    let normals = reread.normals();
    let path = |name: &str| dir.path().join(name);
    let run = |args: &[&std::path::Path]| {
        let out = run_ptm(args.iter().map(|a| a.as_os_str()));
        assert!(out.status.success(), "{:?}: {}", args, String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let p = std::path::Path::new;
    run(&[p("normals"), &ptm, p("-o"), &path("gl8.png")]);
    run(&[p("normals"), &ptm, p("-o"), &path("dx16.png"), p("--depth"), p("16"), p("--convention"), p("directx")]);
    run(&[p("normals"), &ptm, p("-o"), &path("float.tif")]);
    let gl8 = image::open(path("gl8.png")).unwrap().into_rgb8();
    let dx16 = image::open(path("dx16.png")).unwrap();
    assert!(matches!(dx16, image::DynamicImage::ImageRgb16(_)), "{:?}", dx16.color());
    let dx16 = dx16.into_rgb16();
    let float = image::open(path("float.tif")).unwrap();
    assert!(matches!(float, image::DynamicImage::ImageRgb32F(_)), "{:?}", float.color());
    let float = float.into_rgb32f();
    for (x, y) in [(10, 10), (100, 50), (200, 250)] {
        let n = normals.at(x, y);
        let g = gl8.get_pixel(x, y).0;
        let d = dx16.get_pixel(x, y).0;
        let f = float.get_pixel(x, y).0;
        for c in 0..3 {
            let expected_gl = (n[c] + 1.0) * 127.5;
            assert!((f32::from(g[c]) - expected_gl).abs() <= 0.51, "gl8 {c}: {g:?} vs {n:?}");
            let nd = if c == 1 { -n[c] } else { n[c] };
            assert!((f32::from(d[c]) - (nd + 1.0) * 32767.5).abs() <= 0.51, "dx16 {c}: {d:?} vs {n:?}");
            assert!((f[c] - n[c]).abs() < 1e-6, "float {c}: {f:?} vs {n:?}");
        }
    }
    // OpenEXR holds the same floats as the TIFF.
    run(&[p("normals"), &ptm, p("-o"), &path("float.exr")]);
    let exr = image::open(path("float.exr")).unwrap().into_rgb32f();
    assert_eq!((exr.width(), exr.height()), (float.width(), float.height()));
    assert!(exr.as_raw().iter().zip(float.as_raw()).all(|(a, b)| a == b), "the EXR's floats differ from the TIFF's");

    let said = run(&[
        p("surface"),
        &ptm,
        p("--albedo"),
        &path("albedo.png"),
        p("--height"),
        &path("height.png"),
        p("--mesh"),
        &path("mesh.ply"),
    ]);
    assert!(said.contains("wrote the height"), "{said}");
    let albedo = image::open(path("albedo.png")).unwrap().into_rgb8();
    assert_eq!(albedo.get_pixel(7, 9).0, reread.albedo_at(7, 9));
    let height = image::open(path("height.png")).unwrap();
    assert!(matches!(height, image::DynamicImage::ImageLuma16(_)));
    // The height PNG follows the relief: its levels correlate with the true height.
    let levels: Vec<f64> = height.into_luma16().pixels().map(|p| f64::from(p.0[0])).collect();
    let truth: Vec<f64> =
        crop_values(&generated.height, scene.width as usize, keep as usize).iter().map(|&v| f64::from(v)).collect();
    let correlation = pearson(&levels, &truth);
    eprintln!("height PNG vs the relief: correlation {correlation:.4}");
    assert!(correlation > 0.99, "{correlation}");
    let ply = std::fs::read(path("mesh.ply")).unwrap();
    let header = String::from_utf8_lossy(&ply[..300]);
    assert!(header.contains(&format!("element vertex {}", keep * relief.height())), "{header}");
    run(&[p("surface"), &ptm, p("--mesh"), &path("mesh.obj"), p("--mesh-step"), p("4")]);
    let obj = std::fs::read_to_string(path("mesh.obj")).unwrap();
    assert_eq!(
        obj.lines().filter(|l| l.starts_with("v ")).count(),
        keep.div_ceil(4) as usize * relief.height().div_ceil(4) as usize
    );
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}
