//! The RTI family and the Relight web format: files written here and read back, row order,
//! HSH renders against an independent formula, robustness, and the command line on every
//! format (docs/formats.md §3, §4).

use std::f64::consts::PI;
use std::path::Path;
use std::sync::Arc;

use ptm_core::synthetic::{self, SeededRng};
use ptm_core::{Basis, Layout, Light, MapParts, Quantisation, ReflectanceMap, SourceInfo};
use ptm_io::{Limits, ReadContext, ReadErrorKind, Registry, WriteOptions};
use ptm_tests::run_ptm;
use ptm_transforms::{EffectRegistry, Frame, Params, Region, Renderer};

fn hsh_noise(w: u32, h: u32, order: u8, seed: u64) -> ReflectanceMap {
    synthetic::noise(w, h, Basis::Hsh { order }, Layout::Rgb, seed).unwrap()
}

/// A smooth HSH map (JPEG-friendly): coefficients vary slowly across the image.
fn hsh_smooth(w: u32, h: u32, order: u8) -> ReflectanceMap {
    let terms = usize::from(order * order);
    let n = (w * h) as usize;
    let mut coefficients = Vec::new();
    for c in 0..3 {
        for k in 0..terms {
            coefficients.push(
                (0..n)
                    .map(|i| {
                        let (x, y) = ((i % w as usize) as f32, (i / w as usize) as f32);
                        (128.0 + 90.0 * ((x * 0.11 + k as f32) + (y * 0.07 + c as f32)).sin()) as u8
                    })
                    .collect(),
            );
        }
    }
    ReflectanceMap::new(MapParts {
        width: w,
        height: h,
        basis: Basis::Hsh { order },
        layout: Layout::Rgb,
        quantisation: Quantisation::unit(vec![0.8; terms], vec![-0.3; terms]),
        coefficients,
        albedo: Vec::new(),
        source: SourceInfo::default(),
    })
    .unwrap()
}

/// The HSH basis written out again here, in f64, from docs/formats.md §3.3 (θ clamped at
/// π/2 − 0.04 as RTIViewer does), independent of `ptm_core::Basis::weights`.
fn hsh_basis_f64(lu: f64, lv: f64, terms: usize) -> Vec<f64> {
    let lw = (1.0 - lu * lu - lv * lv).max(0.0).sqrt();
    let phi = lv.atan2(lu).rem_euclid(2.0 * PI);
    let theta = lw.acos().min(PI / 2.0 - 0.04);
    let c = theta.cos();
    let s = (c - c * c).sqrt();
    let all = [
        1.0 / (2.0 * PI).sqrt(),
        (6.0 / PI).sqrt() * phi.cos() * s,
        (3.0 / (2.0 * PI)).sqrt() * (2.0 * c - 1.0),
        (6.0 / PI).sqrt() * phi.sin() * s,
        (30.0 / PI).sqrt() * (2.0 * phi).cos() * (c * c - c),
        (30.0 / PI).sqrt() * phi.cos() * (2.0 * c - 1.0) * s,
        (5.0 / (2.0 * PI)).sqrt() * (6.0 * c * c - 6.0 * c + 1.0),
        (30.0 / PI).sqrt() * phi.sin() * (2.0 * c - 1.0) * s,
        (30.0 / PI).sqrt() * (2.0 * phi).sin() * (c * c - c),
        2.0 * (35.0 / PI).sqrt() * (3.0 * phi).cos() * (c - c * c).powf(1.5),
        (210.0 / PI).sqrt() * (2.0 * phi).cos() * (2.0 * c - 1.0) * (c * c - c),
        2.0 * (21.0 / PI).sqrt() * phi.cos() * s * (1.0 - 5.0 * c + 5.0 * c * c),
        (7.0 / (2.0 * PI)).sqrt() * (-1.0 + 12.0 * c - 30.0 * c * c + 20.0 * c * c * c),
        2.0 * (21.0 / PI).sqrt() * phi.sin() * s * (1.0 - 5.0 * c + 5.0 * c * c),
        (210.0 / PI).sqrt() * (2.0 * phi).sin() * (2.0 * c - 1.0) * (c * c - c),
        2.0 * (35.0 / PI).sqrt() * (3.0 * phi).sin() * (c - c * c).powf(1.5),
    ];
    all[..terms].to_vec()
}

/// The expected byte of channel `c` at pixel `i`: clamp(255 · Σ (byte/255 · scale + bias) · w).
fn expected_hsh(map: &ReflectanceMap, c: usize, i: usize, weights: &[f64]) -> f64 {
    let q = map.quantisation();
    let v: f64 = weights
        .iter()
        .enumerate()
        .map(|(k, w)| {
            let byte = f64::from(map.plane(c, k)[i]);
            (byte / 255.0 * f64::from(q.scale(c)[k]) + f64::from(q.bias(c)[k])) * w
        })
        .sum();
    (255.0 * v).clamp(0.0, 255.0)
}

fn render(map: &Arc<ReflectanceMap>, effect: &str, light: Light) -> Vec<u8> {
    let registry = EffectRegistry::with_builtins();
    let renderer =
        Renderer::new(registry.lookup(effect).unwrap().clone(), Arc::clone(map), &Params::default()).unwrap();
    renderer.render(&Frame { light, region: Region::full(map) }).unwrap()
}

fn temp() -> tempfile::TempDir {
    tempfile::tempdir().unwrap()
}

fn read_png(path: &Path) -> image::RgbaImage {
    image::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())).into_rgba8()
}

#[test]
fn rti_and_hsh_files_are_written_and_read_back() {
    let dir = temp();
    let registry = Registry::with_builtins();
    for order in 2..=4u8 {
        let map = hsh_noise(13, 7, order, u64::from(order));
        for (format, name) in [("rti", "m.rti"), ("hsh", "m.hsh")] {
            let path = dir.path().join(format!("{order}{name}"));
            registry.save(&map, &path, format, &WriteOptions::default()).unwrap();
            let loaded = registry.open(&path).unwrap();
            assert_eq!(loaded.map.basis(), Basis::Hsh { order }, "{format}");
            assert_eq!(loaded.map.planes(), map.planes(), "{format} order {order}");
            let l = Light::new(0.35, -0.4);
            for (a, b) in map.evaluate(12, 6, l).iter().zip(loaded.map.evaluate(12, 6, l)) {
                assert!((a - b).abs() < 1e-3, "{format}: {a} vs {b}");
            }
        }
    }
}

#[test]
fn rti_header_is_the_one_rtiviewer_reads() {
    let map = hsh_noise(300, 2, 3, 5);
    let mut bytes = Vec::new();
    Registry::with_builtins().writer("rti").unwrap().write(&map, &mut bytes, &WriteOptions::default()).unwrap();
    let header = b"#HSH1.2\r\n3\r\n300 2 3\r\n9 2 1\r\n";
    assert!(bytes.starts_with(header));
    assert_eq!(bytes.len(), header.len() + 72 + 300 * 2 * 27);
    let scale0 = f32::from_le_bytes(bytes[header.len()..header.len() + 4].try_into().unwrap());
    assert_eq!(scale0, map.quantisation().scale(0)[0]);
}

#[test]
fn relight_directories_are_written_and_read_back() {
    let dir = temp();
    let registry = Registry::with_builtins();
    let sphere = synthetic::from_normals(
        40,
        24,
        |x, y| {
            let (u, v) = ((x as f32 - 20.0) / 50.0, (12.0 - y as f32) / 50.0);
            [u, v, (1.0 - u * u - v * v).sqrt()]
        },
        |x, y| [90 + x as u8 * 3, 200 - y as u8 * 4, 140],
    )
    .unwrap();
    let rgb_ptm = ptm_io::convert::to_ptm_layout(&sphere, Layout::Rgb).unwrap().into_owned();
    let hsh = hsh_smooth(40, 24, 3);
    for (map, kind, colorspace, nplanes) in
        [(&sphere, "ptm", "lrgb", 9), (&rgb_ptm, "ptm", "rgb", 18), (&hsh, "hsh", "rgb", 27)]
    {
        let out = dir.path().join(format!("{kind}-{colorspace}"));
        registry.save(map, &out, "relight", &WriteOptions { jpeg_quality: 95, ..WriteOptions::default() }).unwrap();
        let json = std::fs::read_to_string(out.join("info.json")).unwrap();
        for key in [
            "\"width\": 40",
            "\"height\": 24",
            "\"format\": \"jpg\"",
            "\"quality\": 95",
            "\"materials\"",
            "\"scale\"",
            "\"bias\"",
        ] {
            assert!(json.contains(key), "{key} missing from {json}");
        }
        assert!(
            json.contains(&format!("\"type\": \"{kind}\""))
                && json.contains(&format!("\"colorspace\": \"{colorspace}\""))
        );
        assert!(json.contains(&format!("\"nplanes\": {nplanes}")), "{json}");
        for j in 0..nplanes / 3 {
            let plane = image::open(out.join(format!("plane_{j}.jpg"))).unwrap();
            assert_eq!((plane.width(), plane.height()), (40, 24));
        }
        let back = registry.open(&out).unwrap().map;
        assert_eq!((back.basis(), back.layout()), (map.basis(), map.layout()));
        // JPEG is lossy: compare the relit images, which is what a viewer shows.
        for light in [Light::OVERHEAD, Light::new(0.6, 0.3), Light::new(-0.2, -0.7)] {
            let (a, b) = (
                render(&Arc::new(map.clone()), "directional", light),
                render(&Arc::new(back.clone()), "directional", light),
            );
            let diff: Vec<u32> = a.iter().zip(&b).map(|(x, y)| u32::from(x.abs_diff(*y))).collect();
            let mean = diff.iter().sum::<u32>() as f64 / diff.len() as f64;
            assert!(mean < 2.0, "{kind}/{colorspace}: mean difference {mean} levels at {light:?}");
        }
    }
}

#[test]
fn hsh_rows_are_top_down_and_ptm_rows_bottom_up() {
    let dir = temp();
    // A 2 × 2 order-2 .rti written by hand: the first row in the file is bright, the second dark.
    let mut rti = b"#HSH1.2\r\n3\r\n2 2 3\r\n4 2 1\r\n".to_vec();
    for s in [1.0f32, 0.0, 0.0, 0.0] {
        rti.extend(s.to_le_bytes());
    }
    rti.extend([0u8; 16]);
    for byte in [250u8, 250, 20, 20] {
        // Two pixels per row, each R, G, B × 4 terms; only term 0 (the constant) is set.
        for _ in 0..3 {
            rti.extend([byte, 0, 0, 0]);
        }
    }
    let rti_path = dir.path().join("rows.rti");
    std::fs::write(&rti_path, &rti).unwrap();
    // The same bright-first body as an uncompressed RGB PTM (docs/formats.md §1.4): blocks R,
    // G, B, each six bytes a pixel in file row order.
    let mut ptm = b"PTM_1.2\nPTM_FORMAT_RGB\n2\n2\n1 1 1 1 1 1\n0 0 0 0 0 0\n".to_vec();
    for _ in 0..3 {
        for byte in [250u8, 250, 20, 20] {
            ptm.extend([0, 0, 0, 0, 0, byte]);
        }
    }
    let ptm_path = dir.path().join("rows.ptm");
    std::fs::write(&ptm_path, &ptm).unwrap();

    let rti_map = ptm_io::open(&rti_path).unwrap().map;
    assert!(rti_map.evaluate(0, 0, Light::OVERHEAD)[0] > rti_map.evaluate(0, 1, Light::OVERHEAD)[0]);
    let ptm_map = ptm_io::open(&ptm_path).unwrap().map;
    assert!(ptm_map.evaluate(0, 0, Light::OVERHEAD)[0] < ptm_map.evaluate(0, 1, Light::OVERHEAD)[0]);
    // And through the binary: the PNG's top row is the file's first row for .rti, its last for .ptm.
    for (input, top_bright) in [(&rti_path, true), (&ptm_path, false)] {
        let png = dir.path().join("rows.png");
        let out = run_ptm([Path::new("render"), input, Path::new("-o"), &png]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let img = read_png(&png);
        let (top, bottom) = (img.get_pixel(0, 0)[0], img.get_pixel(0, 1)[0]);
        assert_eq!(top > bottom, top_bright, "{}: top {top}, bottom {bottom}", input.display());
    }
}

#[test]
fn hsh_renders_match_an_independent_float_formula_within_one_level() {
    let mut rng = SeededRng::new(11);
    for order in 1..=4u8 {
        let map = Arc::new(hsh_noise(37, 19, order, u64::from(order) + 40));
        let terms = usize::from(order * order);
        let mut lights = vec![Light::OVERHEAD, Light::new(1.0, 0.0), Light::new(0.0, -1.0)];
        lights.extend((0..6).map(|_| Light::new(rng.unit() * 2.0 - 1.0, rng.unit() * 2.0 - 1.0)));
        for light in lights {
            let rgba = render(&map, "directional", light);
            let w = hsh_basis_f64(f64::from(light.lu()), f64::from(light.lv()), terms);
            for i in 0..map.pixel_count() {
                for c in 0..3 {
                    let want = expected_hsh(&map, c, i, &w);
                    let got = f64::from(rgba[4 * i + c]);
                    assert!(
                        (got - want).abs() <= 1.0,
                        "order {order} {light:?} pixel {i} channel {c}: {got} vs {want}"
                    );
                }
            }
        }
    }
}

#[test]
fn rendered_rti_file_matches_the_formula_through_the_binary() {
    let dir = temp();
    let map = hsh_noise(21, 9, 3, 77);
    let path = dir.path().join("noise.rti");
    Registry::with_builtins().save(&map, &path, "rti", &WriteOptions::default()).unwrap();
    let png = dir.path().join("lit.png");
    let out = run_ptm(["render", path.to_str().unwrap(), "--light", "-0.5,0.3", "-o", png.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let img = read_png(&png);
    let light = Light::new(-0.5, 0.3);
    let w = hsh_basis_f64(f64::from(light.lu()), f64::from(light.lv()), 9);
    for (i, px) in img.pixels().enumerate() {
        for c in 0..3 {
            let want = expected_hsh(&map, c, i, &w);
            assert!((f64::from(px[c]) - want).abs() <= 1.0, "pixel {i} channel {c}: {} vs {want}", px[c]);
        }
    }
}

fn read_all(bytes: &[u8]) -> Result<ReflectanceMap, ptm_io::ReadError> {
    Registry::with_builtins().read_bytes(bytes, "mutated").map(|l| l.map)
}

#[test]
fn truncated_and_mutated_rti_and_hsh_files_never_panic() {
    let map = hsh_noise(5, 3, 2, 9);
    let registry = Registry::with_builtins();
    for format in ["rti", "hsh"] {
        let mut bytes = Vec::new();
        registry.writer(format).unwrap().write(&map, &mut bytes, &WriteOptions::default()).unwrap();
        assert!(read_all(&bytes).is_ok());
        for len in 0..bytes.len() {
            assert!(read_all(&bytes[..len]).is_err(), "{format} cut at {len} was accepted");
        }
        let mut rng = SeededRng::new(3);
        for round in 0..3000 {
            let mut m = bytes.clone();
            // Mostly the header and scale/bias region, where the interesting failures are.
            let span = if round % 3 == 0 { m.len() } else { 120.min(m.len()) };
            for _ in 0..1 + round % 4 {
                let at = (rng.next_u64() % span as u64) as usize;
                m[at] = match rng.next_u64() % 4 {
                    0 => 0,
                    1 => 0xff,
                    2 => b"0123456789 -#\n\r"[(rng.next_u64() % 15) as usize],
                    _ => rng.next_u64() as u8,
                };
            }
            let _ = read_all(&m);
        }
    }
}

#[test]
fn truncated_and_mutated_relight_files_never_panic() {
    let files = ptm_io::relight::encode(&hsh_smooth(16, 8, 2), &WriteOptions::default()).unwrap();
    let get = |name: &str| files.iter().find(|(n, _)| n == name).map(|(_, b)| b.clone()).unwrap_or_default();
    let info = get("info.json");
    let read = |info: &[u8], planes: &dyn Fn(&str) -> Vec<u8>| {
        let mut ctx = ReadContext::new("dir", Limits::default());
        ptm_io::relight::read_with(info, &mut |name| Ok(planes(name)), &mut ctx)
    };
    assert!(read(&info, &|n| get(n)).is_ok());
    // Any cut before the closing brace is invalid JSON (the trailing newline may go).
    let closing = info.iter().rposition(|&b| b == b'}').unwrap();
    for len in 0..info.len() {
        assert_eq!(read(&info[..len], &|n| get(n)).is_ok(), len > closing, "info.json cut at {len}");
    }
    let plane = get("plane_1.jpg");
    for len in (0..plane.len()).step_by(7) {
        let _ = read(&info, &|n| if n == "plane_1.jpg" { plane[..len].to_vec() } else { get(n) });
    }
    let mut rng = SeededRng::new(8);
    for _ in 0..500 {
        let mut m = info.clone();
        let at = (rng.next_u64() % m.len() as u64) as usize;
        m[at] = b"0123456789-.e\",:{}[] "[(rng.next_u64() % 21) as usize];
        let _ = read(&m, &|n| get(n));
        let mut p = plane.clone();
        let at = (rng.next_u64() % p.len() as u64) as usize;
        p[at] = rng.next_u64() as u8;
        let _ = read(&info, &|n| if n == "plane_1.jpg" { p.clone() } else { get(n) });
    }
}

#[test]
fn absurd_sizes_are_refused_before_allocating() {
    // Over the pixel limit: refused from the header alone.
    let e = read_all(b"#HSH1.2\r\n3\r\n100000 100000 3\r\n9 2 1\r\n").unwrap_err();
    assert!(matches!(e.kind, ReadErrorKind::TooLarge { .. }), "{e}");
    let mut hsh = b"#\n".to_vec();
    for v in [100_000i32, 100_000, 3, 3] {
        hsh.extend(v.to_le_bytes());
    }
    assert!(matches!(read_all(&hsh).unwrap_err().kind, ReadErrorKind::TooLarge { .. }));
    // Under the limit but far more than the file holds (10⁸ pixels × 27 bytes): refused from
    // the file's length, before the 2.7 GB of planes would be allocated.
    let mut small = b"#HSH1.2\r\n3\r\n10000 10000 3\r\n9 2 1\r\n".to_vec();
    small.extend([0u8; 72 + 100]);
    let e = read_all(&small).unwrap_err();
    assert!(matches!(e.kind, ReadErrorKind::Truncated { expected: 2_700_000_000, found: 100, .. }), "{e}");
    // A Relight info.json claiming a huge image.
    let json = br#"{"width": 100000, "height": 100000, "type": "ptm", "colorspace": "lrgb", "nplanes": 9,
        "materials": [{"scale": [1,1,1,1,1,1,1,1,1], "bias": [0,0,0,0,0,0,0,0,0]}]}"#;
    let mut ctx = ReadContext::new("big", Limits::default());
    let e = ptm_io::relight::read_with(json, &mut |_| panic!("no plane may be loaded"), &mut ctx).unwrap_err();
    assert!(matches!(e.kind, ReadErrorKind::TooLarge { .. }), "{e}");
}

#[test]
fn cli_info_render_and_normals_work_on_every_format_read() {
    let dir = temp();
    let registry = Registry::with_builtins();
    let map = hsh_smooth(24, 16, 3);
    let rti = dir.path().join("m.rti");
    let hsh = dir.path().join("m.hsh");
    let web = dir.path().join("web");
    registry.save(&map, &rti, "rti", &WriteOptions::default()).unwrap();
    registry.save(&map, &hsh, "hsh", &WriteOptions::default()).unwrap();
    registry.save(&map, &web, "relight", &WriteOptions::default()).unwrap();
    // The PTM → Relight conversion the issue asks for, through the binary.
    let lptm = dir.path().join("lptm");
    let ptm = dir.path().join("sphere.ptm");
    let sphere = synthetic::from_normals(16, 16, |_, _| [0.0, 0.0, 1.0], |_, _| [200, 100, 50]).unwrap();
    registry.save(&sphere, &ptm, "lrgb", &WriteOptions::default()).unwrap();
    let out = run_ptm(["convert", ptm.to_str().unwrap(), lptm.to_str().unwrap(), "--format", "relight"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(std::fs::read_to_string(lptm.join("info.json")).unwrap().contains("\"colorspace\": \"lrgb\""));
    for (input, label) in [(&rti, "HSH order 3"), (&hsh, "HSH order 3"), (&web, "HSH order 3"), (&lptm, "PTM")] {
        let name = input.to_str().unwrap();
        let out = run_ptm(["info", name]);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success() && text.contains(label),
            "{name}: {text} {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let png = dir.path().join("out.png");
        for args in [vec!["render", name, "--light", "0.3,0.4", "-o"], vec!["normals", name, "-o"]] {
            let mut args: Vec<&str> = args;
            args.push(png.to_str().unwrap());
            let out = run_ptm(&args);
            assert!(out.status.success(), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
            let img = read_png(&png);
            let side = if input == &lptm { (16, 16) } else { (24, 16) };
            assert_eq!(img.dimensions(), side, "{args:?}");
        }
    }
    // The info.json itself, opened as a file, reads its directory.
    let out = run_ptm(["info", web.join("info.json").to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn hsh_normals_point_where_the_surface_faces() {
    // An order-2 HSH map lit like a Lambertian surface with normal n: fit the first-order terms
    // from clamp-free samples, then check that the recovered normal tilts the same way.
    for (nx, ny) in [(0.5f64, 0.0f64), (-0.3, 0.4), (0.0, -0.6)] {
        let nz = (1.0 - nx * nx - ny * ny).sqrt();
        // Least squares over lights in the upper hemisphere of L(l) = 0.8 · n·l, on the HSH basis.
        let mut lights = Vec::new();
        for a in 0..24 {
            for e in 1..6 {
                let (az, el) = (f64::from(a) / 24.0 * 2.0 * PI, f64::from(e) / 6.0 * PI / 2.0);
                lights.push((el.cos() * az.cos(), el.cos() * az.sin()));
            }
        }
        let terms = 4;
        let mut ata = [[0.0f64; 4]; 4];
        let mut atb = [0.0f64; 4];
        for &(lu, lv) in &lights {
            let lw = (1.0 - lu * lu - lv * lv).max(0.0).sqrt();
            let value = 0.8 * (nx * lu + ny * lv + nz * lw);
            let w = hsh_basis_f64(lu, lv, terms);
            for i in 0..4 {
                atb[i] += w[i] * value;
                for j in 0..4 {
                    ata[i][j] += w[i] * w[j];
                }
            }
        }
        let coef = solve4(ata, atb);
        let (lo, hi) = coef.iter().fold((f64::MAX, f64::MIN), |(l, h), &c| (l.min(c), h.max(c)));
        let scale = ((hi - lo) as f32).max(1e-6);
        let bytes: Vec<Vec<u8>> = (0..3)
            .flat_map(|_| coef.iter().map(|&c| vec![((c - lo) / f64::from(scale) * 255.0).round() as u8]))
            .collect();
        let map = ReflectanceMap::new(MapParts {
            width: 1,
            height: 1,
            basis: Basis::Hsh { order: 2 },
            layout: Layout::Rgb,
            quantisation: Quantisation::unit(vec![scale; 4], vec![lo as f32; 4]),
            coefficients: bytes,
            albedo: Vec::new(),
            source: SourceInfo::default(),
        })
        .unwrap();
        let n = map.normals().at(0, 0);
        let cos = f64::from(n[0]) * nx + f64::from(n[1]) * ny + f64::from(n[2]) * nz;
        assert!(cos > 0.95, "normal {n:?} for true ({nx}, {ny}, {nz})");
    }
}

/// Gaussian elimination for the 4 × 4 normal equations above.
fn solve4(mut a: [[f64; 4]; 4], mut b: [f64; 4]) -> [f64; 4] {
    for i in 0..4 {
        let p = (i..4).max_by(|&r, &s| a[r][i].abs().total_cmp(&a[s][i].abs())).unwrap();
        a.swap(i, p);
        b.swap(i, p);
        for r in i + 1..4 {
            let f = a[r][i] / a[i][i];
            let pivot = a[i];
            for (dst, src) in a[r][i..].iter_mut().zip(&pivot[i..]) {
                *dst -= f * src;
            }
            b[r] -= f * b[i];
        }
    }
    let mut x = [0.0; 4];
    for i in (0..4).rev() {
        x[i] = (b[i] - (i + 1..4).map(|c| a[i][c] * x[c]).sum::<f64>()) / a[i][i];
    }
    x
}

#[test]
fn effects_on_hsh_maps() {
    let map = Arc::new(hsh_smooth(32, 20, 3));
    let registry = EffectRegistry::with_builtins();
    let region = Region::full(&map);
    let mut works = Vec::new();
    let mut refused = Vec::new();
    for effect in registry.iter() {
        let name = effect.info().name.clone();
        match Renderer::new(effect.clone(), Arc::clone(&map), &Params::default()) {
            Ok(r) => {
                let rgba = r.render(&Frame { light: Light::new(0.4, 0.2), region }).unwrap();
                assert_eq!(rgba.len(), region.output_len(), "{name}");
                works.push(name);
            }
            Err(e) => refused.push((name, e.to_string())),
        }
    }
    // The effects that need only "evaluate under a light" and normals work on HSH.
    for name in ["directional", "specular", "point-light", "environment", "normals"] {
        assert!(works.contains(&name.to_owned()), "{name} should work on HSH: refused {refused:?}");
    }
    // PTM-only effects say so.
    let diffuse = refused.iter().find(|(n, _)| n == "diffuse-gain").expect("diffuse gain refuses HSH");
    assert!(diffuse.1.contains("PTM"), "{}", diffuse.1);
    let coefficient = refused.iter().find(|(n, _)| n == "coefficient-usm").expect("coefficient USM refuses HSH");
    assert!(coefficient.1.contains("PTM"), "{}", coefficient.1);
    // The point light on HSH: each pixel is the map's own evaluation under the direction from
    // that pixel to the light (placed as docs/effects.md says, 0.5 × the longer side high).
    let light = Light::new(0.2, -0.4);
    let point = render(&map, "point-light", light);
    let (w, h) = (32.0f32, 20.0f32);
    let (lx, ly, d) = (w * (1.0 + light.lu()) / 2.0, h * (1.0 + light.lv()) / 2.0, 0.5 * w);
    for (x, y) in [(0u32, 0u32), (7, 3), (31, 19), (16, 10)] {
        let (dx, dy) = (lx - (x as f32 + 0.5), ly - (h - (y as f32 + 0.5)));
        let len = (dx * dx + dy * dy + d * d).sqrt();
        let want = map.evaluate(x, y, Light::new(dx / len, dy / len));
        let i = 4 * (y as usize * 32 + x as usize);
        for c in 0..3 {
            assert!((f32::from(point[i + c]) - want[c].clamp(0.0, 255.0)).abs() <= 1.0, "point light at ({x},{y})");
        }
    }
    // Directional on HSH is the map's own evaluation.
    let rgba = render(&map, "directional", Light::new(-0.3, 0.5));
    let want = map.evaluate(7, 3, Light::new(-0.3, 0.5));
    let i = 4 * (3 * 32 + 7);
    for c in 0..3 {
        assert!((f32::from(rgba[i + c]) - want[c].clamp(0.0, 255.0)).abs() <= 1.0);
    }
}
