//! The `ptm` command run as a real process: `render` agrees with an independent float
//! evaluation of the PTM formula, `info`, `normals` and `convert` work, and errors exit non-zero
//! with a message naming the file.

use std::path::Path;

use ptm_tests::{fixture, run_ptm};

/// A PTM parsed here, independently of ptm-io: header tokens and body bytes.
struct Parsed {
    width: usize,
    height: usize,
    scale: [f64; 6],
    bias: [f64; 6],
    rgb_layout: bool,
    body: Vec<u8>,
}

/// Parses a fixture whose header has the six lines version, format, width, height, scales,
/// biases (true of every uncompressed fixture).
fn parse(path: &Path) -> Parsed {
    let bytes = std::fs::read(path).unwrap();
    let mut lines = Vec::new();
    let mut start = 0;
    while lines.len() < 6 {
        let end = start + bytes[start..].iter().position(|&b| b == b'\n').unwrap();
        lines.push(String::from_utf8(bytes[start..end].to_vec()).unwrap());
        start = end + 1;
    }
    let numbers = |line: &str| -> [f64; 6] {
        let v: Vec<f64> = line.split_whitespace().map(|t| t.parse().unwrap()).collect();
        v.try_into().unwrap()
    };
    Parsed {
        width: lines[2].trim().parse().unwrap(),
        height: lines[3].trim().parse().unwrap(),
        scale: numbers(&lines[4]),
        bias: numbers(&lines[5]),
        rgb_layout: lines[1].trim() == "PTM_FORMAT_RGB",
        body: bytes[start..].to_vec(),
    }
}

impl Parsed {
    /// L = a0·lu² + a1·lv² + a2·lu·lv + a3·lu + a4·lv + a5, a_k = (byte − bias_k) · scale_k,
    /// for the 6 bytes at `at` (docs/formats.md §1.3 and §2.2).
    fn polynomial(&self, at: usize, lu: f64, lv: f64) -> f64 {
        let monomials = [lu * lu, lv * lv, lu * lv, lu, lv, 1.0];
        (0..6).map(|k| (f64::from(self.body[at + k]) - self.bias[k]) * self.scale[k] * monomials[k]).sum()
    }

    /// The relit colour of image pixel (x, y), y counted from the top; rows are stored
    /// bottom-up.
    fn colour(&self, x: usize, y: usize, lu: f64, lv: f64) -> [f64; 3] {
        let pixel = (self.height - 1 - y) * self.width + x;
        let n = self.width * self.height;
        if self.rgb_layout {
            std::array::from_fn(|c| self.polynomial(c * 6 * n + pixel * 6, lu, lv))
        } else {
            let l = self.polynomial(pixel * 6, lu, lv);
            std::array::from_fn(|c| f64::from(self.body[6 * n + pixel * 3 + c]) * l / 255.0)
        }
    }
}

#[test]
fn render_matches_an_independent_evaluation_within_one_level() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["encoded-8x5/LRGB.ptm", "encoded-8x5/RGB.ptm", "ptmfitter-8x5/reference_8x5.ptm"] {
        let parsed = parse(&fixture(name));
        for (lu, lv) in [(0.0, 0.0), (0.5, -0.3), (-0.7, 0.6), (0.0, 1.0), (0.3, 0.3)] {
            let out = dir.path().join("render.png");
            let result = run_ptm([
                "render".as_ref(),
                fixture(name).as_os_str(),
                "--light".as_ref(),
                format!("{lu},{lv}").as_ref(),
                "-o".as_ref(),
                out.as_os_str(),
            ]);
            assert!(result.status.success(), "{name}: {}", String::from_utf8_lossy(&result.stderr));
            let png = image::open(&out).unwrap().to_rgba8();
            assert_eq!(png.dimensions(), (parsed.width as u32, parsed.height as u32));
            let mut worst = 0.0f64;
            for (x, y, pixel) in png.enumerate_pixels() {
                let expected = parsed.colour(x as usize, y as usize, lu, lv).map(|v| v.clamp(0.0, 255.0));
                for c in 0..3 {
                    worst = worst.max((f64::from(pixel[c]) - expected[c]).abs());
                }
                assert_eq!(pixel[3], 255);
            }
            assert!(worst <= 1.0, "{name} at ({lu}, {lv}): off by {worst}");
        }
    }
}

#[test]
fn info_prints_the_header_facts() {
    let result = run_ptm(["info".as_ref(), fixture("encoded-8x5/LRGB.ptm").as_os_str()]);
    assert!(result.status.success(), "{}", String::from_utf8_lossy(&result.stderr));
    let text = String::from_utf8(result.stdout).unwrap();
    for expected in [
        "format:    PTM_FORMAT_LRGB",
        "version:   PTM_1.2",
        "size:      8 × 5",
        "scale:     0.563815 0.540825 0.029537 0.018707 0.020056 0.544917",
        "bias:      218 114 -3044 -8127 -5508 -370",
        "memory:    360 bytes",
    ] {
        assert!(text.contains(expected), "missing \"{expected}\" in:\n{text}");
    }
}

#[test]
fn normals_are_written_as_colour() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("normals.png");
    let result = run_ptm([
        "normals".as_ref(),
        fixture("ptmfitter-8x5/reference_8x5.ptm").as_os_str(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert!(result.status.success(), "{}", String::from_utf8_lossy(&result.stderr));
    let png = image::open(&out).unwrap().to_rgba8();
    assert_eq!(png.dimensions(), (8, 5));
    // Normals point out of the surface: z ≥ 0, so blue = (z + 1) / 2 ≥ 127.5.
    assert!(png.pixels().all(|p| p[2] >= 127), "a normal points into the surface");
    // And they are unit vectors.
    for p in png.pixels() {
        let n: Vec<f64> = (0..3).map(|c| f64::from(p[c]) / 127.5 - 1.0).collect();
        let length = n.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((length - 1.0).abs() < 0.02, "{n:?}");
    }
}

#[test]
fn convert_round_trips_and_converts_layouts() {
    let dir = tempfile::tempdir().unwrap();
    let input = fixture("encoded-8x5/RGB.ptm");
    let same = dir.path().join("same.ptm");
    let result =
        run_ptm(["convert".as_ref(), input.as_os_str(), same.as_os_str(), "--format".as_ref(), "rgb".as_ref()]);
    assert!(result.status.success(), "{}", String::from_utf8_lossy(&result.stderr));
    let (a, b) = (parse(&input), parse(&same));
    assert_eq!(a.body, b.body);
    assert_eq!((a.scale, a.bias), (b.scale, b.bias));

    // RGB → LRGB (luminance split) is lossy but close: compare the relit images.
    let lrgb = dir.path().join("lrgb.ptm");
    let result =
        run_ptm(["convert".as_ref(), input.as_os_str(), lrgb.as_os_str(), "--format".as_ref(), "LRGB".as_ref()]);
    assert!(result.status.success(), "{}", String::from_utf8_lossy(&result.stderr));
    let converted = parse(&lrgb);
    assert!(!converted.rgb_layout);
    let mut total = 0.0;
    for y in 0..5 {
        for x in 0..8 {
            let (p, q) = (a.colour(x, y, 0.0, 0.0), converted.colour(x, y, 0.0, 0.0));
            for c in 0..3 {
                total += (p[c].clamp(0.0, 255.0) - q[c].clamp(0.0, 255.0)).abs();
            }
        }
    }
    // Overhead the split is exact up to quantisation.
    assert!(total / 120.0 < 3.0, "mean difference {}", total / 120.0);
}

#[test]
fn errors_exit_non_zero_with_a_message_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.ptm");
    let result = run_ptm(["info".as_ref(), missing.as_os_str()]);
    assert!(!result.status.success());
    let message = String::from_utf8_lossy(&result.stderr);
    assert!(message.contains("ptm: error:") && message.contains("missing.ptm"), "{message}");

    let not_ptm = dir.path().join("notes.ptm");
    std::fs::write(&not_ptm, "just some text\n").unwrap();
    let out = dir.path().join("out.png");
    let result = run_ptm(["render".as_ref(), not_ptm.as_os_str(), "-o".as_ref(), out.as_os_str()]);
    assert!(!result.status.success());
    let message = String::from_utf8_lossy(&result.stderr);
    assert!(message.contains("notes.ptm") && message.contains("PTM_FORMAT_LRGB"), "{message}");
    assert!(!out.exists());

    let result = run_ptm([
        "convert".as_ref(),
        fixture("encoded-8x5/LRGB.ptm").as_os_str(),
        dir.path().join("x.ptm").as_os_str(),
        "--format".as_ref(),
        "TIFF".as_ref(),
    ]);
    assert!(!result.status.success());
    let message = String::from_utf8_lossy(&result.stderr);
    assert!(message.contains("LRGB") && message.contains("RGB"), "{message}");

    let result = run_ptm([
        "render".as_ref(),
        fixture("encoded-8x5/LRGB.ptm").as_os_str(),
        "--light".as_ref(),
        "2,2".as_ref(),
        "-o".as_ref(),
        out.as_os_str(),
    ]);
    assert!(!result.status.success());
    assert!(String::from_utf8_lossy(&result.stderr).contains("unit circle"));
}
