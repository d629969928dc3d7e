//! The Relight web format, every type and colour space (docs/rti-formats.md): directories made
//! here byte by byte are rendered and compared with the formulas written out again below from
//! the format's documentation (not from our kernels); every basis goes through our writer and
//! reader; PCA maps are fitted and compared with PTM and HSH fits on held-out lights.

use std::f64::consts::PI;
use std::path::Path;
use std::sync::Arc;

use ptm_core::{Basis, Layout, Light, MapParts, Quantisation, ReflectanceMap, SourceInfo};
use ptm_fit::{Capture, FitOptions, PcaKind, PcaOptions, assess, fit, fit_pca};
use ptm_io::{Registry, WriteOptions};
use ptm_tests::{fixture, run_ptm};
use ptm_transforms::{EffectRegistry, Frame, Params, Region, Renderer};

const W: u32 = 16;
const H: u32 = 12;
const LIGHTS: [(f64, f64); 5] = [(0.0, 0.0), (0.5, 0.3), (-0.6, 0.2), (0.1, -0.8), (-0.3, -0.4)];

/// Smooth plane bytes (JPEG-friendly), different for each plane.
fn plane(p: usize) -> Vec<u8> {
    (0..(W * H) as usize)
        .map(|i| {
            let (x, y) = ((i % W as usize) as f64, (i / W as usize) as f64);
            (128.0 + 70.0 * (x * 0.2 + p as f64 * 0.9).sin() * (y * 0.15 + p as f64 * 0.4).cos()) as u8
        })
        .collect()
}

/// Writes `planes` three to a JPEG (quality 100) and `info` beside them.
fn write_directory(dir: &Path, info: &serde_json::Value, planes: &[Vec<u8>]) {
    std::fs::create_dir_all(dir).unwrap();
    for (j, chunk) in planes.chunks(3).enumerate() {
        let mut rgb = vec![0u8; (W * H) as usize * 3];
        for (c, p) in chunk.iter().enumerate() {
            for (i, &b) in p.iter().enumerate() {
                rgb[i * 3 + c] = b;
            }
        }
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 100)
            .encode(&rgb, W, H, image::ExtendedColorType::Rgb8)
            .unwrap();
        std::fs::write(dir.join(format!("plane_{j}.jpg")), jpeg).unwrap();
    }
    std::fs::write(dir.join("info.json"), serde_json::to_vec_pretty(info).unwrap()).unwrap();
}

/// The plane bytes as any JPEG decoder gives them back (so JPEG loss does not count).
fn decoded_planes(dir: &Path, count: usize) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    for j in 0..count.div_ceil(3) {
        let img = image::open(dir.join(format!("plane_{j}.jpg"))).unwrap().into_rgb8();
        for c in 0..3 {
            if out.len() < count {
                out.push(img.as_raw().iter().skip(c).step_by(3).copied().collect());
            }
        }
    }
    out
}

fn render(map: &Arc<ReflectanceMap>, light: Light) -> Vec<u8> {
    let registry = EffectRegistry::with_builtins();
    let renderer =
        Renderer::new(registry.lookup("directional").unwrap().clone(), Arc::clone(map), &Params::default()).unwrap();
    renderer.render(&Frame { light, region: Region::full(map) }).unwrap()
}

fn open(dir: &Path) -> Arc<ReflectanceMap> {
    Arc::new(ptm_io::open(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())).map)
}

/// Relight's dequantisation on the 0..255 scale: 255 · (byte/255 − bias) · scale.
fn dequantise(byte: u8, scale: f64, bias: f64) -> f64 {
    255.0 * (f64::from(byte) / 255.0 - bias) * scale
}

/// The light direction (x, y, z) of (lu, lv).
fn direction(lu: f64, lv: f64) -> [f64; 3] {
    [lu, lv, (1.0 - lu * lu - lv * lv).max(0.0).sqrt()]
}

/// Relight's PTM weights, in its own term order: 1, x, y, x², xy, y².
fn ptm_weights(l: [f64; 3]) -> Vec<f64> {
    vec![1.0, l[0], l[1], l[0] * l[0], l[0] * l[1], l[1] * l[1]]
}

/// OpenLIME's SH weights (its `SH.lightWeights`, with π in full).
fn sh_weights(l: [f64; 3]) -> Vec<f64> {
    let [x, y, z] = l;
    let a = 0.5 * (3.0 / PI).sqrt();
    let b = 0.5 * (15.0 / PI).sqrt();
    vec![
        0.5 / PI.sqrt(),
        a * x,
        a * z,
        a * y,
        b * x * y,
        b * x * z,
        0.5 * (5.0 / PI).sqrt() * (3.0 * z * z - 1.0),
        b * y * z,
        0.5 * b * (y * y - x * x),
    ]
}

/// Relight's Gaussian blend of sample lights (`Rti::lightWeightsRbf`).
fn gaussian_blend(lights: &[[f64; 3]], sigma: f64, l: [f64; 3]) -> Vec<(usize, f64)> {
    let w: Vec<f64> = lights
        .iter()
        .map(|s| (-(s.iter().zip(l).map(|(a, b)| (a - b) * (a - b)).sum::<f64>()) / (sigma * sigma)).exp())
        .collect();
    let total: f64 = w.iter().sum();
    let kept: Vec<(usize, f64)> = w.iter().map(|w| w / total).enumerate().filter(|(_, w)| *w > 0.001).collect();
    let again: f64 = kept.iter().map(|(_, w)| w).sum();
    kept.into_iter().map(|(i, w)| (i, w / again)).collect()
}

/// Relight's bilinear blend over the octahedral grid (`Rti::lightWeightsBilinear`).
fn bilinear_blend(res: usize, l: [f64; 3]) -> Vec<(usize, f64)> {
    let s = l[0].abs() + l[1].abs() + l[2].abs();
    let x = ((l[0] + l[1]) / s + 1.0) / 2.0 * (res as f64 - 1.0);
    let y = ((l[1] - l[0]) / s + 1.0) / 2.0 * (res as f64 - 1.0);
    let sx = x.floor().clamp(0.0, res as f64 - 2.0);
    let sy = y.floor().clamp(0.0, res as f64 - 2.0);
    let (dx, dy) = (x - sx, y - sy);
    let (sx, sy) = (sx as usize, sy as usize);
    vec![
        (sx + sy * res, (1.0 - dx) * (1.0 - dy)),
        (sx + 1 + sy * res, dx * (1.0 - dy)),
        (sx + (sy + 1) * res, (1.0 - dx) * dy),
        (sx + 1 + (sy + 1) * res, dx * dy),
    ]
}

/// Compares our renders with `expected(pixel, light) -> rgb` (0..255, unclamped) at every
/// pixel and light: within one level of the clamped value.
fn assert_renders(map: &Arc<ReflectanceMap>, what: &str, expected: impl Fn(usize, [f64; 3]) -> [f64; 3]) {
    for (lu, lv) in LIGHTS {
        let rgba = render(map, Light::new(lu as f32, lv as f32));
        let l = direction(lu, lv);
        for i in 0..(W * H) as usize {
            let want = expected(i, l);
            for c in 0..3 {
                let got = f64::from(rgba[i * 4 + c]);
                let want = want[c].clamp(0.0, 255.0);
                assert!(
                    (got - want).abs() <= 1.0,
                    "{what} at light ({lu}, {lv}), pixel {i}, channel {c}: {got} vs {want}"
                );
            }
        }
    }
}

fn material(n: usize, scale: impl Fn(usize) -> f64, bias: impl Fn(usize) -> f64) -> serde_json::Value {
    serde_json::json!({
        "scale": (0..n).map(&scale).collect::<Vec<_>>(),
        "bias": (0..n).map(&bias).collect::<Vec<_>>(),
    })
}

#[test]
fn ptm_rgb_and_lrgb_render_as_relight_computes_them() {
    let dir = tempfile::tempdir().unwrap();
    // rgb: plane 3k + c is term k of colour c, each plane with its own scale and bias (the
    // reading keeps them: no second quantisation).
    let (scale, bias) = (|p: usize| 1.5 + 0.1 * p as f64, |p: usize| 0.3 + 0.02 * p as f64);
    let rgb = dir.path().join("rgb");
    let info = serde_json::json!({"width": W, "height": H, "format": "jpg", "type": "ptm", "colorspace": "rgb",
        "nplanes": 18, "materials": [material(18, scale, bias)]});
    write_directory(&rgb, &info, &(0..18).map(plane).collect::<Vec<_>>());
    let planes = decoded_planes(&rgb, 18);
    let map = open(&rgb);
    assert!(!map.quantisation().is_shared(), "each plane keeps its own scale and bias");
    assert_renders(&map, "ptm/rgb", |i, l| {
        let w = ptm_weights(l);
        std::array::from_fn(|c| {
            (0..6).map(|k| w[k] * dequantise(planes[3 * k + c][i], scale(3 * k + c), bias(3 * k + c))).sum()
        })
    });
    // lrgb: L = Σ w_k · plane(3 + k), colour = L / 255 · the raw base-colour bytes (Relight's
    // `Rti::render`), whatever scale and bias the colour planes have.
    let lrgb = dir.path().join("lrgb");
    let (scale, bias) = (|p: usize| if p < 3 { 2.0 } else { 1.2 }, |p: usize| if p < 3 { 0.1 } else { 0.25 });
    let info = serde_json::json!({"width": W, "height": H, "format": "jpg", "type": "ptm", "colorspace": "lrgb",
        "nplanes": 9, "materials": [material(9, scale, bias)]});
    write_directory(&lrgb, &info, &(0..9).map(plane).collect::<Vec<_>>());
    let planes = decoded_planes(&lrgb, 9);
    let map = open(&lrgb);
    assert_renders(&map, "ptm/lrgb", |i, l| {
        let w = ptm_weights(l);
        let lum: f64 = (0..6).map(|k| w[k] * dequantise(planes[3 + k][i], scale(3 + k), bias(3 + k))).sum();
        std::array::from_fn(|c| lum / 255.0 * f64::from(planes[c][i]))
    });
}

#[test]
fn sh_renders_as_openlime_computes_it() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("sh");
    let (scale, bias) = (|p: usize| 1.0 + 0.05 * p as f64, |p: usize| 0.4 + 0.01 * p as f64);
    let info = serde_json::json!({"width": W, "height": H, "format": "jpg", "type": "sh", "colorspace": "rgb",
        "nplanes": 27, "materials": [material(27, scale, bias)]});
    write_directory(&path, &info, &(0..27).map(plane).collect::<Vec<_>>());
    let planes = decoded_planes(&path, 27);
    let map = open(&path);
    assert_eq!(map.basis(), Basis::Sh { order: 3 });
    assert_renders(&map, "sh/rgb", |i, l| {
        let w = sh_weights(l);
        std::array::from_fn(|c| {
            (0..9).map(|k| w[k] * dequantise(planes[3 * k + c][i], scale(3 * k + c), bias(3 * k + c))).sum()
        })
    });
}

/// The sample lights of the PCA tests: a ring and the pole.
fn sample_lights() -> Vec<[f64; 3]> {
    let mut lights: Vec<[f64; 3]> = (0..10)
        .map(|i| {
            let a = i as f64 * 2.0 * PI / 10.0;
            let e: f64 = if i % 2 == 0 { 0.5 } else { 0.9 };
            [e.cos() * a.cos(), e.cos() * a.sin(), e.sin()]
        })
        .collect();
    lights.push([0.0, 0.0, 1.0]);
    lights
}

/// Basis bytes for `samples` lights and `planes` planes: mean bytes near 120, plane bytes around 127.
fn basis_bytes(samples: usize, planes: usize) -> Vec<u8> {
    (0..(planes + 1) * samples * 3)
        .map(|o| {
            let (p, rest) = (o / (samples * 3), o % (samples * 3));
            if p == 0 { (90 + (rest * 7) % 80) as u8 } else { (127 + ((o * 37) % 61) as i32 - 30) as u8 }
        })
        .collect()
}

/// The colour of a PCA pixel: base[0] + Σ_p value_p · base[p + 1], base[p][c] = Σ_i λ_i ·
/// basis(p, i, c), with the mean as the raw byte and the planes as (byte − 127) / range.
fn pca_colour(
    blend: &[(usize, f64)],
    basis: &[u8],
    samples: usize,
    range: &[f64],
    values: &[f64],
    weight_of: impl Fn(usize, usize) -> Option<usize>,
) -> [f64; 3] {
    let b = |p: usize, i: usize, c: usize| {
        let byte = f64::from(basis[(p * samples + i) * 3 + c]);
        if p == 0 { byte } else { (byte - 127.0) / range[p - 1] }
    };
    let mut out = [0.0; 3];
    for (c, o) in out.iter_mut().enumerate() {
        *o = blend.iter().map(|&(i, w)| w * b(0, i, c)).sum();
    }
    for (p, v) in values.iter().enumerate() {
        for (c, o) in out.iter_mut().enumerate() {
            if let Some(k) = weight_of(p, c) {
                *o += v * blend.iter().map(|&(i, w)| w * b(p + 1, i, k)).sum::<f64>();
            }
        }
    }
    out
}

#[test]
fn rbf_and_bilinear_mrgb_render_as_relight_computes_them() {
    let dir = tempfile::tempdir().unwrap();
    let np = 6;
    let (scale, bias) = (|p: usize| 3.0 + 0.5 * p as f64, |p: usize| 0.5 - 0.01 * p as f64);
    let range: Vec<f64> = (0..np).map(|p| 200.0 + 50.0 * p as f64).collect();
    let lights = sample_lights();
    let sigma = 0.4;
    for (kind, samples) in [("rbf", lights.len()), ("bilinear", 16)] {
        let path = dir.path().join(kind);
        let basis = basis_bytes(samples, np);
        let mut info = serde_json::json!({"width": W, "height": H, "format": "jpg", "type": kind,
            "colorspace": "mrgb", "nplanes": np, "basis": basis,
            "materials": [{"range": range, "scale": (0..np).map(scale).collect::<Vec<_>>(),
                "bias": (0..np).map(bias).collect::<Vec<_>>()}]});
        if kind == "rbf" {
            info["lights"] = serde_json::json!(lights.concat());
            info["sigma"] = serde_json::json!(sigma);
        } else {
            info["resolution"] = serde_json::json!(4);
        }
        write_directory(&path, &info, &(0..np).map(plane).collect::<Vec<_>>());
        let planes = decoded_planes(&path, np);
        let map = open(&path);
        assert_eq!(map.basis(), Basis::Sampled { terms: np as u8 + 1 }, "{kind}");
        assert_renders(&map, kind, |i, l| {
            let blend = if kind == "rbf" { gaussian_blend(&lights, sigma, l) } else { bilinear_blend(4, l) };
            let values: Vec<f64> = (0..np).map(|p| dequantise(planes[p][i], scale(p), bias(p))).collect();
            pca_colour(&blend, &basis, samples, &range, &values, |_, c| Some(c))
        });
        // The normals come from photometric stereo under three synthetic lights: they exist
        // and point out of the surface.
        let normals = map.normals();
        assert!(normals.planes()[2].iter().all(|&z| z >= 0), "{kind}");
    }
}

#[test]
fn mycc_renders_as_relight_computes_it() {
    // yccplanes [Y, Co, Cg] = [4, 2, 2]: planes 0..5 are (Y, Co, Cg) twice, planes 6, 7 are Y.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("mycc");
    let np = 8;
    let (scale, bias) = (|p: usize| 2.0 + 0.2 * p as f64, |p: usize| 0.45 + 0.01 * p as f64);
    let range: Vec<f64> = (0..np).map(|p| 300.0 + 20.0 * p as f64).collect();
    let lights = sample_lights();
    let sigma = 0.5;
    let basis = basis_bytes(lights.len(), np);
    let info = serde_json::json!({"width": W, "height": H, "format": "jpg", "type": "rbf", "colorspace": "mycc",
        "yccplanes": [4, 2, 2], "lights": lights.concat(), "sigma": sigma, "basis": basis,
        "materials": [{"range": range, "scale": (0..np).map(scale).collect::<Vec<_>>(),
            "bias": (0..np).map(bias).collect::<Vec<_>>()}]});
    write_directory(&path, &info, &(0..np).map(plane).collect::<Vec<_>>());
    let planes = decoded_planes(&path, np);
    let map = open(&path);
    assert_renders(&map, "rbf/mycc", |i, l| {
        let blend = gaussian_blend(&lights, sigma, l);
        let values: Vec<f64> = (0..np).map(|p| dequantise(planes[p][i], scale(p), bias(p))).collect();
        // Relight's `Rti::render` for MYCC: interleaved planes feed their own channel with that
        // channel's weight, the rest feed Y; then YCoCg to RGB as OpenLIME's `toRgb`.
        let [y, co, cg] = pca_colour(&blend, &basis, lights.len(), &range, &values, |p, c| {
            if p < 6 { (p % 3 == c).then_some(c) } else { (c == 0).then_some(0) }
        });
        [y + co / 2.0 - cg / 2.0, y + cg / 2.0, y - co / 2.0 - cg / 2.0]
    });
}

/// Relight's `Color3::YCbCrToRgb` on the 0..255 scale (Cb, Cr offset by 127.5).
fn ycc_to_rgb(y: f64, cb: f64, cr: f64) -> [f64; 3] {
    let (cb, cr) = (cb - 127.5, cr - 127.5);
    [y + 1.402 * cr, y - 0.344136 * cb - 0.714136 * cr, y + 1.772 * cb]
}

/// Planes for a ycc directory: Y planes as [`plane`], chroma planes 1 and 2 near 128 (a real
/// capture's chroma is small), the unused planes 128.
fn ycc_planes(n: usize) -> Vec<Vec<u8>> {
    (0..n)
        .map(|p| match p {
            1 | 2 => plane(p).iter().map(|&b| (128 + (i32::from(b) - 128) / 3) as u8).collect(),
            p if p % 3 != 0 => vec![128; (W * H) as usize],
            p => plane(p),
        })
        .collect()
}

#[test]
fn ycc_renders_as_relight_computes_it() {
    let dir = tempfile::tempdir().unwrap();
    let (scale, bias) = (|p: usize| 1.2 + 0.05 * p as f64, |p: usize| 0.2 + 0.01 * p as f64);
    for (kind, n) in [("ptm", 18), ("sh", 27)] {
        let path = dir.path().join(kind);
        let info = serde_json::json!({"width": W, "height": H, "format": "jpg", "type": kind, "colorspace": "ycc",
            "nplanes": n, "materials": [material(n, scale, bias)]});
        write_directory(&path, &info, &ycc_planes(n));
        let planes = decoded_planes(&path, n);
        let map = open(&path);
        assert_eq!(map.layout(), Layout::Rgb, "{kind}");
        // Relight's `Rti::render`, case YCC: Y = Σ_k w_k · plane(3k), chroma from planes 1 and 2
        // under every light. The constant term takes the chroma and is quantised again: half
        // of its step (times the term's weight) is allowed on top of the level.
        let constant = if kind == "ptm" { 5 } else { 0 };
        let w0 = if kind == "ptm" { 1.0 } else { 0.5 / PI.sqrt() };
        let step = (0..3).map(|c| f64::from(map.quantisation().affine(c, constant).mul)).fold(0.0, f64::max);
        assert!(step * w0 / 2.0 < 0.5, "{kind}: the constant term's step {step} is coarse");
        for (lu, lv) in LIGHTS {
            let rgba = render(&map, Light::new(lu as f32, lv as f32));
            let l = direction(lu, lv);
            let w = if kind == "ptm" { ptm_weights(l) } else { sh_weights(l) };
            for i in 0..(W * H) as usize {
                let y: f64 = (0..n / 3).map(|k| w[k] * dequantise(planes[3 * k][i], scale(3 * k), bias(3 * k))).sum();
                let cb = dequantise(planes[1][i], scale(1), bias(1));
                let cr = dequantise(planes[2][i], scale(2), bias(2));
                let want = ycc_to_rgb(y, cb, cr);
                for c in 0..3 {
                    let (got, want) = (f64::from(rgba[i * 4 + c]), want[c].clamp(0.0, 255.0));
                    assert!(
                        (got - want).abs() <= 1.0 + step * w0 / 2.0,
                        "{kind}/ycc at ({lu}, {lv}), pixel {i}, channel {c}: {got} vs {want}"
                    );
                }
            }
        }
    }
}

#[test]
fn ycc_round_trips_through_our_writer_and_reader() {
    let dir = tempfile::tempdir().unwrap();
    let registry = Registry::with_builtins();
    let options = WriteOptions { jpeg_quality: 95, ..WriteOptions::default() };
    // A ycc directory read and written again as ycc renders the same within JPEG error.
    let first = dir.path().join("first");
    let info = serde_json::json!({"width": W, "height": H, "format": "jpg", "type": "ptm", "colorspace": "ycc",
        "nplanes": 18, "materials": [material(18, |_| 1.3, |_| 0.25)]});
    write_directory(&first, &info, &ycc_planes(18));
    let read = open(&first);
    let again = dir.path().join("again");
    registry.save(&read, &again, "relight-ycc", &options).unwrap();
    let text = std::fs::read_to_string(again.join("info.json")).unwrap();
    assert!(text.contains("\"ycc\""), "{text}");
    let back = open(&again);
    let (worst, mean) = render_difference(&read, &back);
    assert!(mean < 1.0 && worst <= 6, "ycc → ycc: mean {mean:.2}, worst {worst}");
    // An RGB map written as ycc keeps its luma under every light (luma is linear in the terms)
    // and takes its chroma from the overhead light.
    let capture = generated_capture(30);
    for (name, fitted) in [
        ("ptm", fit(&capture, &FitOptions { layout: Layout::Rgb, ..FitOptions::default() }, None).unwrap().map),
        ("hsh", {
            let o = FitOptions { basis: Basis::Hsh { order: 3 }, layout: Layout::Rgb, ..FitOptions::default() };
            fit(&capture, &o, None).unwrap().map
        }),
    ] {
        let out = dir.path().join(name);
        registry.save(&fitted, &out, "relight-ycc", &options).unwrap();
        let back = open(&out);
        let fitted = Arc::new(fitted);
        let luma = |p: &[u8]| 0.299 * f64::from(p[0]) + 0.587 * f64::from(p[1]) + 0.114 * f64::from(p[2]);
        for (lu, lv) in LIGHTS {
            let light = Light::new(lu as f32, lv as f32);
            let (a, b) = (render(&fitted, light), render(&back, light));
            let worst = a.chunks(4).zip(b.chunks(4)).map(|(x, y)| (luma(x) - luma(y)).abs()).fold(0.0, f64::max);
            assert!(worst < 4.0, "{name} at ({lu}, {lv}): luma moved by {worst:.1}");
        }
        let (a, b) = (render(&fitted, Light::OVERHEAD), render(&back, Light::OVERHEAD));
        let worst = a.iter().zip(&b).map(|(x, y)| x.abs_diff(*y)).max().unwrap_or(0);
        assert!(worst <= 4, "{name}: overhead colour moved by {worst}");
    }
    // PCA maps have their own colour spaces: ycc refuses them with the reason.
    let rbf = fit_pca(&capture, &PcaOptions { planes: 4, ..PcaOptions::default() }).unwrap().map;
    let e = registry.save(&rbf, dir.path().join("rbf"), "relight-ycc", &options).unwrap_err().to_string();
    assert!(e.contains("mrgb"), "{e}");
}

#[test]
fn several_materials_render_as_relight_computes_them() {
    // Two materials (Relight's `Rti::load` and `render`, case MRGB): each pixel's material comes
    // from segments.png, and that material's scale, bias, range and basis rows render it.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("segmented");
    let np = 4;
    let lights = sample_lights();
    let samples = lights.len();
    let sigma = 0.4;
    let scale = |m: usize, p: usize| 2.0 + 0.5 * p as f64 + m as f64;
    let bias = |m: usize, p: usize| 0.5 - 0.02 * p as f64 + 0.1 * m as f64;
    let range = |m: usize, p: usize| 150.0 + 40.0 * p as f64 + 100.0 * m as f64;
    let one = basis_bytes(samples, np);
    // Material 1's rows differ from material 0's.
    let basis: Vec<u8> = one.iter().copied().chain(one.iter().map(|b| b.wrapping_add(17))).collect();
    let materials: Vec<serde_json::Value> = (0..2)
        .map(|m| {
            serde_json::json!({"range": (0..np).map(|p| range(m, p)).collect::<Vec<_>>(),
                "scale": (0..np).map(|p| scale(m, p)).collect::<Vec<_>>(),
                "bias": (0..np).map(|p| bias(m, p)).collect::<Vec<_>>()})
        })
        .collect();
    let info = serde_json::json!({"width": W, "height": H, "format": "jpg", "type": "rbf", "colorspace": "mrgb",
        "nplanes": np, "lights": lights.concat(), "sigma": sigma, "basis": basis, "materials": materials});
    write_directory(&path, &info, &(0..np).map(plane).collect::<Vec<_>>());
    let segment = |i: usize| usize::from((i % W as usize) >= W as usize / 2 || i.is_multiple_of(7));
    let grey: Vec<u8> = (0..(W * H) as usize).map(|i| segment(i) as u8).collect();
    image::GrayImage::from_raw(W, H, grey).unwrap().save(path.join("segments.png")).unwrap();
    let planes = decoded_planes(&path, np);
    let map = open(&path);
    assert_renders(&map, "rbf/mrgb, 2 materials", |i, l| {
        let m = segment(i);
        let blend = gaussian_blend(&lights, sigma, l);
        let values: Vec<f64> = (0..np).map(|p| dequantise(planes[p][i], scale(m, p), bias(m, p))).collect();
        let rows = &basis[m * (np + 1) * samples * 3..][..(np + 1) * samples * 3];
        let ranges: Vec<f64> = (0..np).map(|p| range(m, p)).collect();
        pca_colour(&blend, rows, samples, &ranges, &values, |_, c| Some(c))
    });
    // Written back by our writer (merged planes, segments.png, a record per material) and read
    // again, it renders the same within JPEG error and the basis bytes.
    let again = dir.path().join("again");
    let options = WriteOptions { jpeg_quality: 95, ..WriteOptions::default() };
    Registry::with_builtins().save(&map, &again, "relight", &options).unwrap();
    let text = std::fs::read_to_string(again.join("info.json")).unwrap();
    assert_eq!(ptm_io::relight::RelightInfo::parse(text.as_bytes()).unwrap().materials.len(), 2, "{text}");
    let back = open(&again);
    let (worst, mean) = render_difference(&map, &back);
    assert!(mean < 2.0 && worst <= 16, "two materials round trip: mean {mean:.2}, worst {worst}");
    // A pixel naming a material that is not there, or no segments.png, is refused with the reason.
    let grey: Vec<u8> = (0..(W * H) as usize).map(|i| if i == 5 { 2 } else { 0 }).collect();
    image::GrayImage::from_raw(W, H, grey).unwrap().save(path.join("segments.png")).unwrap();
    let e = ptm_io::open(&path).map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("pixel (5, 0) is material 2") && e.contains("2 materials"), "{e}");
    std::fs::remove_file(path.join("segments.png")).unwrap();
    let e = ptm_io::open(&path).map(|_| ()).unwrap_err().to_string();
    assert!(e.contains("segments.png"), "{e}");
}

/// The largest and mean differences of two maps' renders over [`LIGHTS`].
fn render_difference(a: &Arc<ReflectanceMap>, b: &Arc<ReflectanceMap>) -> (u8, f64) {
    let (mut worst, mut sum, mut count) = (0u8, 0u64, 0u64);
    for (lu, lv) in LIGHTS {
        let light = Light::new(lu as f32, lv as f32);
        for (x, y) in render(a, light).iter().zip(render(b, light)) {
            worst = worst.max(x.abs_diff(y));
            sum += u64::from(x.abs_diff(y));
            count += 1;
        }
    }
    (worst, sum as f64 / count as f64)
}

/// A smooth generated capture of a glossy-ish sphere cap.
fn generated_capture(lights: usize) -> Capture {
    let map = ptm_core::synthetic::from_normals(
        24,
        16,
        |x, y| {
            let (u, v) = ((x as f32 - 12.0) / 22.0, (8.0 - y as f32) / 22.0);
            [u, v, (1.0 - u * u - v * v).sqrt()]
        },
        |x, y| [110 + x as u8 * 3, 100 + y as u8 * 5, 140],
    )
    .unwrap();
    ptm_fit::synthetic::render_capture(&map, &ptm_fit::synthetic::spread_lights(lights, 0.35))
}

fn sh_map() -> ReflectanceMap {
    let n = (W * H) as usize;
    ReflectanceMap::new(MapParts {
        width: W,
        height: H,
        basis: Basis::Sh { order: 3 },
        layout: Layout::Rgb,
        quantisation: Quantisation::unit(vec![0.9; 9], vec![-0.2; 9]),
        coefficients: (0..27).map(|p| plane(p)[..n].to_vec()).collect(),
        albedo: Vec::new(),
        source: SourceInfo::default(),
    })
    .unwrap()
}

#[test]
fn every_basis_round_trips_through_our_writer_and_reader() {
    let dir = tempfile::tempdir().unwrap();
    let registry = Registry::with_builtins();
    let capture = generated_capture(30);
    let rbf =
        fit_pca(&capture, &PcaOptions { kind: PcaKind::Rbf { sigma: Some(0.3) }, planes: 6, held_out: Vec::new() })
            .unwrap()
            .map;
    let bilinear =
        fit_pca(&capture, &PcaOptions { kind: PcaKind::Bilinear { resolution: 6 }, planes: 6, held_out: Vec::new() })
            .unwrap()
            .map;
    let ptm_lrgb = fit(&capture, &FitOptions::default(), None).unwrap().map;
    let ptm_rgb = fit(&capture, &FitOptions { layout: Layout::Rgb, ..FitOptions::default() }, None).unwrap().map;
    let hsh = fit(
        &capture,
        &FitOptions { basis: Basis::Hsh { order: 3 }, layout: Layout::Rgb, ..FitOptions::default() },
        None,
    )
    .unwrap()
    .map;
    let cases = [
        ("ptm-lrgb", ptm_lrgb, "\"lrgb\""),
        ("ptm-rgb", ptm_rgb, "\"rgb\""),
        ("hsh", hsh, "\"hsh\""),
        ("sh", sh_map(), "\"sh\""),
        ("rbf", rbf, "\"rbf\""),
        ("bilinear", bilinear, "\"bilinear\""),
    ];
    for (name, map, needle) in cases {
        let out = dir.path().join(name);
        registry.save(&map, &out, "relight", &WriteOptions { jpeg_quality: 95, ..WriteOptions::default() }).unwrap();
        let text = std::fs::read_to_string(out.join("info.json")).unwrap();
        assert!(text.contains(needle), "{name}: {text}");
        let back = open(&out);
        assert_eq!((back.basis(), back.layout()), (map.basis(), map.layout()), "{name}");
        let (worst, mean) = render_difference(&Arc::new(map), &back);
        // JPEG at quality 95 on smooth planes, plus the basis bytes of PCA maps.
        assert!(mean < 2.0 && worst <= 16, "{name}: mean {mean:.2}, worst {worst}");
    }
}

#[test]
fn what_stays_unsupported_says_why() {
    let dir = tempfile::tempdir().unwrap();
    for (kind, colorspace, needle) in [
        ("dmd", "rgb", "Relight's own renderer leaves it unimplemented"),
        ("neural", "rgb", "not a weighted sum of planes"),
        ("rbf", "ycc", "Relight pairs rbf and bilinear with mrgb"),
        ("ptm", "mrgb", "Relight pairs rbf and bilinear with mrgb"),
    ] {
        let path = dir.path().join(format!("{kind}-{colorspace}"));
        let info = serde_json::json!({"width": W, "height": H, "type": kind, "colorspace": colorspace,
            "nplanes": 9, "materials": [material(9, |_| 1.0, |_| 0.0)]});
        write_directory(&path, &info, &(0..9).map(plane).collect::<Vec<_>>());
        let e = ptm_io::open(&path).map(|_| ()).unwrap_err().to_string();
        assert!(e.contains(needle), "{kind}/{colorspace}: {e}");
    }
}

#[test]
fn effects_on_pca_maps_work_or_say_why() {
    let capture = generated_capture(24);
    let map = Arc::new(
        fit_pca(&capture, &PcaOptions { kind: PcaKind::Rbf { sigma: Some(0.3) }, planes: 5, held_out: Vec::new() })
            .unwrap()
            .map,
    );
    let registry = EffectRegistry::with_builtins();
    let region = Region::full(&map);
    for effect in registry.iter() {
        let name = effect.info().name.clone();
        match Renderer::new(effect.clone(), Arc::clone(&map), &Params::default()) {
            Ok(r) => {
                let rgba = r.render(&Frame { light: Light::new(0.3, 0.2), region }).unwrap();
                assert_eq!(rgba.len(), region.output_len(), "{name}");
                // Something is drawn: not a black image.
                assert!(rgba.chunks(4).any(|p| p[0] > 10 || p[1] > 10 || p[2] > 10), "{name} drew black");
            }
            Err(e) => assert!(e.to_string().len() > 30, "{name} refuses without a reason: {e}"),
        }
    }
    for name in ["directional", "specular", "normals"] {
        assert!(
            Renderer::new(registry.lookup(name).unwrap().clone(), Arc::clone(&map), &Params::default()).is_ok(),
            "{name}"
        );
    }
}

/// A glossy generated capture: Lambert plus a Blinn–Phong highlight (exponent 40) on a bumpy
/// surface, under `lights` lights: what PTM and HSH cannot hold and PCA bases are chosen for.
fn glossy_capture(lights: usize) -> Capture {
    let (w, h) = (24u32, 16u32);
    let photos = ptm_fit::synthetic::spread_lights(lights, 0.3)
        .into_iter()
        .enumerate()
        .map(|(k, light)| {
            let [lx, ly, lz] = light.direction();
            let (hx, hy, hz) = (lx, ly, lz + 1.0);
            let hl = (hx * hx + hy * hy + hz * hz).sqrt();
            let mut pixels = Vec::with_capacity((w * h * 3) as usize);
            for y in 0..h {
                for x in 0..w {
                    let (u, v) = (0.3 * (x as f32 * 0.5).sin(), 0.3 * (y as f32 * 0.4).cos());
                    let n = [u, v, (1.0 - u * u - v * v).sqrt()];
                    let diffuse = (n[0] * lx + n[1] * ly + n[2] * lz).max(0.0);
                    let spec = ((n[0] * hx + n[1] * hy + n[2] * hz) / hl).max(0.0).powi(40);
                    for albedo in [160.0, 120.0, 90.0] {
                        pixels.push((albedo * diffuse + 90.0 * spec).round().clamp(0.0, 255.0) as u8);
                    }
                }
            }
            ptm_fit::Photo { name: format!("glossy_{k:03}.png"), light, pixels }
        })
        .collect();
    Capture::new(w, h, photos).unwrap()
}

/// Held-out PSNR of every basis on `capture` with every `step`-th photograph left out: PTM,
/// HSH3, rbf with RelightLab's σ = 0.125, with the σ of the previous default here (0.3) and
/// with σ chosen from the capture, and bilinear.
fn held_out_psnr(capture: &Capture, held: &[usize], planes: usize) -> Vec<(String, f64)> {
    let score = |map: &ReflectanceMap| assess(capture, map, held).held_out.unwrap().psnr;
    let ptm = fit(capture, &FitOptions { held_out: held.to_vec(), layout: Layout::Rgb, ..FitOptions::default() }, None)
        .unwrap();
    let hsh = fit(
        capture,
        &FitOptions {
            basis: Basis::Hsh { order: 3 },
            layout: Layout::Rgb,
            held_out: held.to_vec(),
            ..FitOptions::default()
        },
        None,
    )
    .unwrap();
    let pca = |kind| fit_pca(capture, &PcaOptions { kind, planes, held_out: held.to_vec() }).unwrap().map;
    let mut out = vec![("PTM".to_owned(), score(&ptm.map)), ("HSH3".to_owned(), score(&hsh.map))];
    for (name, sigma) in [("RBF σ 0.125", Some(0.125)), ("RBF σ 0.3", Some(0.3)), ("RBF σ auto", None)] {
        out.push((name.to_owned(), score(&pca(PcaKind::Rbf { sigma }))));
    }
    out.push(("bilinear 8²".to_owned(), score(&pca(PcaKind::Bilinear { resolution: 8 }))));
    // Interpolating rows, scored as fitted and after our writer and reader (the mean rows are
    // raw bytes in the file, so what does not fit 0..255 is lost there).
    let interpolating = pca(PcaKind::RbfInterpolating { sigma: None });
    out.push(("RBF interpolating".to_owned(), score(&interpolating)));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rbf");
    let options = WriteOptions { jpeg_quality: 95, ..WriteOptions::default() };
    Registry::with_builtins().save(&interpolating, &path, "relight", &options).unwrap();
    out.push(("  written, q95".to_owned(), score(&open(&path))));
    out
}

/// What any map that blends the photographs by Relight's Gaussian of width `sigma` can reach
/// on the held-out lights: the blend of the raw photographs themselves (no PCA, no bytes),
/// written out from the formula of docs/rti-formats.md.
fn gaussian_blend_psnr(capture: &Capture, held: &[usize], sigma: f64) -> f64 {
    let used: Vec<usize> = (0..capture.photos().len()).filter(|i| !held.contains(i)).collect();
    let (mut sse, mut count) = (0.0f64, 0usize);
    for &h in held {
        let l = capture.photos()[h].light.direction().map(f64::from);
        let w: Vec<f64> = used
            .iter()
            .map(|&i| {
                let d = capture.photos()[i].light.direction().map(f64::from);
                (-((d[0] - l[0]).powi(2) + (d[1] - l[1]).powi(2) + (d[2] - l[2]).powi(2)) / (sigma * sigma)).exp()
            })
            .collect();
        let total: f64 = w.iter().sum();
        let kept: Vec<f64> = w.iter().map(|w| if w / total > 0.001 { w / total } else { 0.0 }).collect();
        let again: f64 = kept.iter().sum();
        for p in 0..capture.photos()[h].pixels.len() {
            let predicted: f64 =
                used.iter().zip(&kept).map(|(&i, w)| w / again * f64::from(capture.photos()[i].pixels[p])).sum();
            sse += (predicted.round().clamp(0.0, 255.0) - f64::from(capture.photos()[h].pixels[p])).powi(2);
            count += 1;
        }
    }
    10.0 * (255.0f64 * 255.0 / (sse / count as f64)).log10()
}

/// What rows that are not photographs could reach (an experiment for docs/rti-formats.md, not
/// what ptm writes): sample rows T solved so that Relight's Gaussian blend of them reproduces
/// the used photographs F (ridge k towards F: (ΛᵀΛ + kI) T = (Λᵀ + kI) F), then the held-out
/// lights blended from T.
fn interpolating_rows_psnr(capture: &Capture, held: &[usize], sigma: f64, k: f64) -> f64 {
    let used: Vec<usize> = (0..capture.photos().len()).filter(|i| !held.contains(i)).collect();
    let lights: Vec<[f64; 3]> = used.iter().map(|&i| capture.photos()[i].light.direction().map(f64::from)).collect();
    let n = used.len();
    let mut lambda = vec![0.0f64; n * n];
    for (j, l) in lights.iter().enumerate() {
        for (i, w) in gaussian_blend(&lights, sigma, *l) {
            lambda[j * n + i] = w;
        }
    }
    // The normal matrix and its right-hand side's operator, then Gauss–Jordan elimination.
    let mut a = vec![0.0f64; n * n];
    let mut rhs = vec![0.0f64; n * n];
    for r in 0..n {
        for c in 0..n {
            a[r * n + c] =
                (0..n).map(|j| lambda[j * n + r] * lambda[j * n + c]).sum::<f64>() + if r == c { k } else { 0.0 };
            rhs[r * n + c] = lambda[c * n + r] + if r == c { k } else { 0.0 };
        }
    }
    for col in 0..n {
        let pivot = (col..n).max_by(|&x, &y| a[x * n + col].abs().total_cmp(&a[y * n + col].abs())).unwrap();
        for c in 0..n {
            a.swap(col * n + c, pivot * n + c);
            rhs.swap(col * n + c, pivot * n + c);
        }
        let d = a[col * n + col];
        for c in 0..n {
            a[col * n + c] /= d;
            rhs[col * n + c] /= d;
        }
        for r in (0..n).filter(|&r| r != col) {
            let f = a[r * n + col];
            for c in 0..n {
                a[r * n + c] -= f * a[col * n + c];
                rhs[r * n + c] -= f * rhs[col * n + c];
            }
        }
    }
    // rhs now maps photographs to rows: T_r = Σ_c rhs[r][c] · F_c, formed once for every row
    // (each held-out light blends many of them, and this test crate is not optimised).
    let samples = capture.photos()[0].pixels.len();
    let mut rows = vec![0.0f64; n * samples];
    for (r, row) in rows.chunks_exact_mut(samples).enumerate() {
        for (p, t) in row.iter_mut().enumerate() {
            *t = (0..n).map(|c| rhs[r * n + c] * f64::from(capture.photos()[used[c]].pixels[p])).sum::<f64>();
        }
    }
    let (mut sse, mut count) = (0.0f64, 0usize);
    for &h in held {
        let l = capture.photos()[h].light.direction().map(f64::from);
        let blend = gaussian_blend(&lights, sigma, l);
        for p in 0..capture.photos()[h].pixels.len() {
            let predicted: f64 = blend.iter().map(|&(r, w)| w * rows[r * samples + p]).sum();
            sse += (predicted.round().clamp(0.0, 255.0) - f64::from(capture.photos()[h].pixels[p])).powi(2);
            count += 1;
        }
    }
    10.0 * (255.0f64 * 255.0 / (sse / count as f64)).log10()
}

/// The captures the held-out comparisons run on: the real one (12 photographs) and generated
/// ones (48 and 150 diffuse, 80 and 150 glossy), each with the photographs held out (every
/// how-many-th) and the fewest planes tried.
fn held_out_captures() -> Vec<(&'static str, Capture, Vec<usize>, usize)> {
    let real = Capture::load(&fixture("ptmfitter-8x5/reference_8x5.lp"), None).unwrap();
    [
        ("ptmfitter-8x5", real, 4, 6),
        ("generated", generated_capture(48), 6, 6),
        ("glossy", glossy_capture(80), 8, 6),
        // Denser light sets, as RelightLab's σ = 0.125 is meant for (about 100 lights).
        ("generated, 150 lights", generated_capture(150), 10, 9),
        ("glossy, 150 lights", glossy_capture(150), 10, 9),
    ]
    .into_iter()
    .map(|(name, capture, step, first)| {
        let held = (0..capture.photos().len()).step_by(step).collect();
        (name, capture, held, first)
    })
    .collect()
}

#[test]
fn held_out_psnr_of_pca_fits_against_ptm_and_hsh() {
    // The figures are printed for docs/rti-formats.md (run with --nocapture).
    for (name, capture, held, first) in held_out_captures() {
        for planes in [first, 9].into_iter().filter(|&p| p >= first).collect::<std::collections::BTreeSet<_>>() {
            let scores = held_out_psnr(&capture, &held, planes);
            eprintln!("held-out PSNR on {name}, {planes} planes: {scores:.1?}");
            for (basis, psnr) in &scores {
                assert!(psnr.is_finite() && *psnr > 15.0, "{name} {basis}: {psnr} dB");
            }
            // A PCA rbf map is the Gaussian blend of its photographs' projections: it stays
            // within 1.5 dB of blending the raw photographs (so PCA and bytes lose little) ...
            let ceiling = gaussian_blend_psnr(&capture, &held, 0.3);
            let rbf = scores[3].1;
            eprintln!("  raw photographs blended with σ 0.3: {ceiling:.1} dB");
            assert!(rbf > ceiling - 1.5, "{name}: rbf {rbf:.1} dB, its blend of photographs {ceiling:.1} dB");
            // ... and choosing σ from the capture does no worse than RelightLab's fixed widths.
            let auto = scores[4].1;
            assert!(auto > scores[2].1.max(scores[3].1) - 1.0, "{name}: σ auto {auto:.1} dB, {scores:?}");
            // Interpolating rows beat the photographs as rows, in memory and as written.
            let (interpolating, written) = (scores[6].1, scores[7].1);
            assert!(interpolating > auto + 2.0 && written > auto + 2.0, "{name}: {scores:?}");
        }
    }
}

/// The experiment behind `PcaKind::RbfInterpolating`, by hand at three fixed widths: rows that
/// make the Gaussian blend pass through the photographs must predict the held-out ones better
/// than blending the raw photographs at the same width. Its solves are slow in this unoptimised
/// crate, so it runs only when asked (`-- --ignored --nocapture` also prints the figures).
#[test]
#[ignore]
fn interpolating_rows_by_hand_at_three_widths() {
    for (name, capture, held, _) in held_out_captures() {
        let mut rows = Vec::new();
        for sigma in [0.2, 0.3, 0.5] {
            let (interpolating, blended) =
                (interpolating_rows_psnr(&capture, &held, sigma, 1e-3), gaussian_blend_psnr(&capture, &held, sigma));
            rows.push(format!("σ {sigma}: {interpolating:.1} (raw blend {blended:.1})"));
            assert!(
                interpolating > blended,
                "{name}, σ {sigma}: interpolating rows {interpolating:.1} dB, raw blend {blended:.1} dB"
            );
        }
        eprintln!("interpolating rows by hand on {name}: {}", rows.join(", "));
    }
}

#[test]
fn fit_rbf_through_the_binary_writes_a_relight_directory() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rbf");
    let lp = fixture("ptmfitter-8x5/reference_8x5.lp");
    let run = run_ptm(["fit", lp.to_str().unwrap(), "-o", out.to_str().unwrap(), "--basis", "rbf", "--planes", "4"]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let info = std::fs::read_to_string(out.join("info.json")).unwrap();
    assert!(info.contains("\"rbf\"") && info.contains("\"mrgb\"") && info.contains("\"lights\""), "{info}");
    let shown = run_ptm(["info", out.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&shown.stdout).contains("sampled PCA (4 planes + mean)"));
    let wrong =
        run_ptm(["fit", lp.to_str().unwrap(), "-o", out.to_str().unwrap(), "--basis", "bilinear", "--format", "rti"]);
    assert!(!wrong.status.success());
    assert!(String::from_utf8_lossy(&wrong.stderr).contains("--format relight"));
}

/// Writes 4096² maps for `ptm bench` (RGB PTM, RBF and bilinear Relight directories) into
/// `$PTM_BENCH_DIR` (default /tmp): `cargo test -p ptm-tests --release --test integration
/// write_bench_maps -- --ignored`, then `ptm bench DIR/rbf-4096 --only directional`.
#[test]
#[ignore]
fn write_bench_maps() {
    let dir = std::path::PathBuf::from(std::env::var("PTM_BENCH_DIR").unwrap_or_else(|_| "/tmp".into()));
    let side = 4096;
    let registry = Registry::with_builtins();
    let rgb = ptm_core::synthetic::noise(side, side, Basis::Ptm, Layout::Rgb, 5).unwrap();
    registry.save(&rgb, dir.join("rgb-4096.ptm"), "rgb", &WriteOptions::default()).unwrap();
    // PCA maps of 9 planes over 50 sample lights (rbf) or an 8 × 8 grid (bilinear), from a small
    // fitted map's weights: the render cost depends on the plane count, not on the weights.
    let capture = generated_capture(50);
    for (name, kind) in
        [("rbf", PcaKind::Rbf { sigma: Some(0.125) }), ("bilinear", PcaKind::Bilinear { resolution: 8 })]
    {
        let small = fit_pca(&capture, &PcaOptions { kind, planes: 9, held_out: Vec::new() }).unwrap().map;
        let n = side as usize * side as usize;
        let mut rng = ptm_core::synthetic::SeededRng::new(9);
        let coefficients: Vec<Vec<u8>> = (0..10)
            .map(|t| {
                let mut p = vec![0u8; n];
                if t > 0 {
                    rng.fill(&mut p);
                }
                p
            })
            .collect();
        let parts = MapParts {
            width: side,
            height: side,
            basis: small.basis(),
            layout: Layout::Rgb,
            quantisation: small.quantisation().clone(),
            coefficients,
            albedo: Vec::new(),
            source: SourceInfo::default(),
        };
        let map = ReflectanceMap::new_sampled(parts, small.sampled().unwrap().clone()).unwrap();
        registry.save(&map, dir.join(format!("{name}-4096")), "relight", &WriteOptions::default()).unwrap();
    }
}
