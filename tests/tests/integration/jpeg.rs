//! JPEG-compressed PTMs (issue 3): the fixtures against their raw twins, files built here with
//! prediction, inversion and side information against an independent rebuild, write → read of
//! both formats, refusals, bad input and robustness.

use std::io::Cursor;

use image::ExtendedColorType;
use image::codecs::jpeg::JpegEncoder;
use ptm_core::synthetic::SeededRng;
use ptm_core::{Basis, Layout, Light, MapParts, Quantisation, ReflectanceMap, SourceInfo};
use ptm_io::ptm::parse_header;
use ptm_io::{Limits, ReadContext, ReadErrorKind, Registry, WriteOptions};
use ptm_tests::{fixture, max_abs_diff};

fn registry() -> Registry {
    Registry::with_builtins()
}

fn read(bytes: &[u8]) -> Result<ptm_io::Loaded, ptm_io::ReadError> {
    registry().read_bytes(bytes, "built.ptm")
}

/// The uncompressed LRGB/RGB twin of a fixture, parsed here from docs/formats.md §1.4 alone so
/// that the comparison does not depend on the raw reader: PTM_1.2 LRGB is 6 bytes a pixel then
/// 3 bytes a pixel, RGB is three planes of 6 bytes a pixel, rows bottom-up.
fn raw_twin(name: &str) -> ReflectanceMap {
    let bytes = std::fs::read(fixture(name)).unwrap();
    let mut input = Cursor::new(&bytes[..]);
    let header = parse_header(&mut input, &mut ReadContext::new(name, Limits::default())).unwrap();
    let body = &bytes[header.body_offset as usize..];
    let (w, h) = (header.width as usize, header.height as usize);
    let n = w * h;
    let top_down = |pixel_to_byte: &dyn Fn(usize) -> u8| -> Vec<u8> {
        (0..n)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                pixel_to_byte((h - 1 - y) * w + x)
            })
            .collect()
    };
    let (layout, coefficients, albedo) = if header.format == "PTM_FORMAT_LRGB" {
        let coefficients = (0..6).map(|k| top_down(&|p| body[p * 6 + k])).collect();
        let albedo = (0..3).map(|c| top_down(&|p| body[6 * n + p * 3 + c])).collect();
        (Layout::Lrgb, coefficients, albedo)
    } else {
        let coefficients = (0..18).map(|i| top_down(&|p| body[(i / 6) * 6 * n + p * 6 + i % 6])).collect();
        (Layout::Rgb, coefficients, Vec::new())
    };
    ReflectanceMap::new(MapParts {
        width: header.width,
        height: header.height,
        basis: Basis::Ptm,
        layout,
        quantisation: Quantisation::ptm(header.scale.to_vec(), header.bias.to_vec()),
        coefficients,
        albedo,
        source: SourceInfo::default(),
    })
    .unwrap()
}

/// Lights spread over the hemisphere, from grazing to overhead.
fn lights() -> Vec<Light> {
    let mut out = vec![Light::new(0.0, 0.0)];
    for ring in 1..=4 {
        let r = ring as f32 * 0.24;
        for step in 0..12 {
            let a = step as f32 * std::f32::consts::TAU / 12.0;
            out.push(Light::new(r * a.cos(), r * a.sin()));
        }
    }
    out
}

/// The largest and the mean difference of the relit colours (0..255 scale, clamped as a display
/// would) over every pixel, channel and light.
fn render_difference(a: &ReflectanceMap, b: &ReflectanceMap) -> (f32, f32) {
    let (mut worst, mut sum, mut count) = (0f32, 0f64, 0usize);
    for light in lights() {
        for y in 0..a.height() {
            for x in 0..a.width() {
                let (ca, cb) = (a.evaluate(x, y, light), b.evaluate(x, y, light));
                for (u, v) in ca.iter().zip(&cb) {
                    let d = (u.clamp(0.0, 255.0) - v.clamp(0.0, 255.0)).abs();
                    worst = worst.max(d);
                    sum += f64::from(d);
                    count += 1;
                }
            }
        }
    }
    (worst, (sum / count as f64) as f32)
}

/// The largest and the mean difference of all planes, in stored levels.
fn plane_difference(a: &ReflectanceMap, b: &ReflectanceMap) -> (u8, f32) {
    let pairs: Vec<(&Vec<u8>, &Vec<u8>)> =
        a.planes().iter().chain(a.albedo()).zip(b.planes().iter().chain(b.albedo())).collect();
    let worst = pairs.iter().map(|(p, q)| max_abs_diff(p, q)).max().unwrap();
    let (sum, count) = pairs.iter().fold((0u64, 0usize), |(s, c), (p, q)| {
        (s + p.iter().zip(q.iter()).map(|(x, y)| u64::from(x.abs_diff(*y))).sum::<u64>(), c + p.len())
    });
    (worst, sum as f32 / count as f32)
}

#[test]
fn fixtures_render_like_their_raw_twins() {
    for (jpeg, raw, layout) in [
        ("encoded-8x5/JPEG_LRGB.ptm", "encoded-8x5/LRGB.ptm", Layout::Lrgb),
        ("encoded-8x5/JPEG_RGB.ptm", "encoded-8x5/RGB.ptm", Layout::Rgb),
    ] {
        let loaded = registry().open(fixture(jpeg)).unwrap();
        let (map, twin) = (loaded.map, raw_twin(raw));
        assert_eq!(loaded.reader, "PTM (JPEG-compressed)");
        assert_eq!((map.width(), map.height(), map.layout()), (8, 5, layout));
        assert_eq!(map.quantisation(), twin.quantisation());
        let (plane_max, plane_mean) = plane_difference(&map, &twin);
        let (render_max, render_mean) = render_difference(&map, &twin);
        println!(
            "{jpeg}: planes differ by at most {plane_max} levels (mean {plane_mean:.2}), renders by at most \
             {render_max:.2} levels (mean {render_mean:.2})"
        );
        // Not within 1 level: the encoder wrote these JPEGs at quality 90 from 8 × 5 planes of
        // fitting noise, the worst case for JPEG. The decode itself matches libjpeg-turbo within
        // 1 level (docs/jpeg-ptm.md), so the bounds below are the encoder's measured loss rounded
        // up. A flipped or mis-mapped plane gives mean errors above 15 and fails them.
        assert!(plane_max <= 16 && plane_mean <= 4.0, "{jpeg}: planes {plane_max} / {plane_mean}");
        assert!(render_max <= 32.0 && render_mean <= 4.0, "{jpeg}: renders {render_max} / {render_mean}");
    }
}

/// Encodes one bottom-up plane as a grayscale JPEG.
fn encode(plane: &[u8], width: u32, height: u32, quality: u8) -> Vec<u8> {
    let mut out = Vec::new();
    JpegEncoder::new_with_quality(&mut out, quality).encode(plane, width, height, ExtendedColorType::L8).unwrap();
    out
}

/// A JPEG PTM assembled field by field, so tests can set every header value.
#[derive(Clone)]
struct Built {
    format: &'static str,
    width: u32,
    height: u32,
    transforms: Vec<i64>,
    motion: Vec<i64>,
    order: Vec<i64>,
    reference: Vec<i64>,
    streams: Vec<Vec<u8>>,
    side_info: Vec<Vec<u8>>,
    /// Replaces the line of JPEG sizes.
    size_line: Option<String>,
}

impl Built {
    fn new(format: &'static str, width: u32, height: u32, streams: Vec<Vec<u8>>) -> Self {
        let n = streams.len();
        Self {
            format,
            width,
            height,
            transforms: vec![0; n],
            motion: vec![0; 2 * n],
            order: (0..n as i64).collect(),
            reference: vec![-1; n],
            side_info: vec![Vec::new(); n],
            size_line: None,
            streams,
        }
    }

    fn bytes(&self) -> Vec<u8> {
        let line = |v: &mut dyn Iterator<Item = i64>| v.map(|x| x.to_string()).collect::<Vec<_>>().join(" ") + "\n";
        let n = self.streams.len();
        let mut out = format!(
            "PTM_1.2\n{}\n{}\n{}\n0.5 0.5 0.5 0.75 0.75 1\n128 128 128 128 128 0\n75\n",
            self.format, self.width, self.height
        );
        out += &line(&mut self.transforms.iter().copied());
        out += &line(&mut self.motion[..n].iter().copied());
        out += &line(&mut self.motion[n..].iter().copied());
        out += &line(&mut self.order.iter().copied());
        out += &line(&mut self.reference.iter().copied());
        match &self.size_line {
            Some(sizes) => out += &format!("{sizes}\n"),
            None => out += &line(&mut self.streams.iter().map(|s| s.len() as i64)),
        }
        out += &line(&mut self.side_info.iter().map(|s| s.len() as i64));
        let mut bytes = out.into_bytes();
        for (s, si) in self.streams.iter().zip(&self.side_info) {
            bytes.extend_from_slice(s);
            bytes.extend_from_slice(si);
        }
        bytes
    }
}

/// Smooth planes with some texture, as residuals of a predicted plane look.
fn smooth_planes(count: usize, width: u32, height: u32, seed: u64) -> Vec<Vec<u8>> {
    let mut rng = SeededRng::new(seed);
    (0..count)
        .map(|p| {
            let (fx, fy, phase) = (rng.unit() * 0.5, rng.unit() * 0.5, rng.unit() * 6.0);
            (0..width * height)
                .map(|i| {
                    let (x, y) = ((i % width) as f32, (i / width) as f32);
                    let v = 128.0 + 100.0 * ((x * fx + y * fy + phase + p as f32).sin());
                    v as u8
                })
                .collect()
        })
        .collect()
}

/// The rebuild of docs/formats.md §1.5 written out directly: decode every stream with the
/// `image` crate, then in rank order add the (inverted) reference and subtract 128 modulo 256,
/// then overwrite the side-information samples; finally flip to top-down.
fn independent_rebuild(built: &Built) -> Vec<Vec<u8>> {
    let (w, h) = (built.width as usize, built.height as usize);
    let decoded: Vec<Vec<u8>> = built
        .streams
        .iter()
        .map(|s| image::load_from_memory_with_format(s, image::ImageFormat::Jpeg).unwrap().to_luma8().into_raw())
        .collect();
    let n = decoded.len();
    let mut recon: Vec<Option<Vec<u8>>> = vec![None; n];
    for rank in 0..n as i64 {
        let i = built.order.iter().position(|&o| o == rank).unwrap();
        let mut plane = decoded[i].clone();
        if built.reference[i] >= 0 {
            let reference = recon[built.reference[i] as usize].as_ref().expect("reference rebuilt first");
            for (p, &r) in plane.iter_mut().zip(reference) {
                let r = if built.transforms[i] == 1 { 255 - i32::from(r) } else { i32::from(r) };
                *p = (i32::from(*p) + r - 128).rem_euclid(256) as u8;
            }
        }
        for record in built.side_info[i].chunks(5) {
            let index = u32::from_be_bytes(record[..4].try_into().unwrap()) as usize;
            if index < plane.len() {
                plane[index] = record[4];
            }
        }
        recon[i] = Some(plane);
    }
    recon
        .into_iter()
        .map(|p| {
            let p = p.unwrap();
            (0..h).rev().flat_map(|y| p[y * w..(y + 1) * w].to_vec()).collect()
        })
        .collect()
}

/// A file with prediction chains, plane inversion, a permuted order and side information.
fn predicted_file(format: &'static str, n: usize, width: u32, height: u32) -> (Built, Vec<(usize, usize, u8)>) {
    let streams = smooth_planes(n, width, height, 7).iter().map(|p| encode(p, width, height, 80)).collect();
    let mut built = Built::new(format, width, height, streams);
    // Rebuild in reverse index order; every plane but the last predicts from the plane after it
    // (already rebuilt), every other one inverted.
    built.order = (0..n as i64).rev().collect();
    built.reference = (0..n as i64).map(|i| if i + 1 < n as i64 { i + 1 } else { -1 }).collect();
    built.transforms = (0..n as i64).map(|i| if i % 2 == 0 && i + 1 < n as i64 { 1 } else { 0 }).collect();
    // Side information on some planes, including a predicted one that is itself a reference, and
    // a record past the last pixel that must be ignored.
    let pixels = (width * height) as usize;
    let mut rng = SeededRng::new(99);
    let mut corrections = Vec::new();
    for plane in [0, 1, n / 2, n - 1] {
        for _ in 0..6 {
            let index = (rng.next_u64() % pixels as u64) as usize;
            let value = (rng.next_u64() & 0xff) as u8;
            built.side_info[plane].extend_from_slice(&(index as u32).to_be_bytes());
            built.side_info[plane].push(value);
            corrections.push((plane, index, value));
        }
    }
    built.side_info[2].extend_from_slice(&(pixels as u32 + 3).to_be_bytes());
    built.side_info[2].push(1);
    (built, corrections)
}

#[test]
fn prediction_inversion_and_side_info_match_an_independent_rebuild() {
    for (format, n) in [("PTM_FORMAT_JPEG_LRGB", 9), ("PTM_FORMAT_JPEG_RGB", 18)] {
        let (width, height) = (21, 13);
        let (built, corrections) = predicted_file(format, n, width, height);
        let loaded = read(&built.bytes()).unwrap();
        let map = &loaded.map;
        assert!(
            loaded.warnings.iter().any(|w| w.contains("1 side-information records point past")),
            "{:?}",
            loaded.warnings
        );
        let ours: Vec<&Vec<u8>> = map.planes().iter().chain(map.albedo()).collect();
        let expected = independent_rebuild(&built);
        assert_eq!(ours.len(), n);
        for (i, (a, b)) in ours.iter().zip(&expected).enumerate() {
            assert_eq!(a.as_slice(), b.as_slice(), "{format}: plane {i}");
        }
        // Every side-information pixel carries its value (the last record of a pixel wins), at
        // the top-down position of its bottom-up index.
        let mut last = std::collections::HashMap::new();
        for &(plane, index, value) in &corrections {
            last.insert((plane, index), value);
        }
        for (&(plane, index), &value) in &last {
            let (x, y) = (index % width as usize, index / width as usize);
            let top_down = (height as usize - 1 - y) * width as usize + x;
            assert_eq!(ours[plane][top_down], value, "{format}: side info of plane {plane} at {index}");
        }
        // The prediction changed the planes: they are not the plain decoded streams.
        let plain = independent_rebuild(&Built { reference: vec![-1; n], transforms: vec![0; n], ..built.clone() });
        assert_ne!(ours[0].as_slice(), plain[0].as_slice());
    }
}

fn header_values(map: &ReflectanceMap) -> (String, String, u32, u32, Quantisation, Vec<(String, String)>) {
    let s = map.source();
    let details: Vec<_> = s.details.iter().filter(|(k, _)| k != "JPEG sizes").cloned().collect();
    (s.format.clone(), s.version.clone(), map.width(), map.height(), map.quantisation().clone(), details)
}

/// An RGB map with smooth planes (JPEG's case) and the file-like scale and bias.
fn smooth_rgb(width: u32, height: u32) -> ReflectanceMap {
    ReflectanceMap::new(MapParts {
        width,
        height,
        basis: Basis::Ptm,
        layout: Layout::Rgb,
        quantisation: Quantisation::ptm(
            vec![0.207193, 0.176028, 0.129022, 0.21195, 0.152786, 0.439216],
            vec![172.0, 111.0, -55.0, -55.0, -58.0, -7.0],
        ),
        coefficients: smooth_planes(18, width, height, 3),
        albedo: Vec::new(),
        source: SourceInfo::default(),
    })
    .unwrap()
}

fn sphere(width: u32, height: u32) -> ReflectanceMap {
    let (cx, cy, r) = (width as f32 / 2.0, height as f32 / 2.0, width.min(height) as f32 / 2.0);
    ptm_core::synthetic::from_normals(
        width,
        height,
        |x, y| {
            let (u, v) = ((x as f32 - cx) / r * 0.9, (cy - y as f32) / r * 0.9);
            let z = (1.0 - u * u - v * v).max(0.05).sqrt();
            let l = (u * u + v * v + z * z).sqrt();
            [u / l, v / l, z / l]
        },
        |x, y| [(x * 4 % 256) as u8, (y * 4 % 256) as u8, 150],
    )
    .unwrap()
}

#[test]
fn write_then_read_keeps_the_header_and_the_planes_within_jpeg_error() {
    let dir = tempfile::tempdir().unwrap();
    for (format, map) in [("JPEG_LRGB", sphere(64, 48)), ("JPEG_RGB", smooth_rgb(64, 48))] {
        for quality in [95u8, 75] {
            let path = dir.path().join(format!("{format}-{quality}.ptm"));
            let options = WriteOptions { jpeg_quality: quality, crop_width_to_multiple_of_8: false };
            registry().save(&map, &path, format, &options).unwrap();
            let back = registry().open(&path).unwrap().map;
            let first = header_values(&back);
            assert_eq!(first.0, format!("PTM_FORMAT_{format}"));
            assert_eq!(first.1, "PTM_1.2");
            assert_eq!((first.2, first.3), (64, 48));
            assert_eq!(&first.4, map.quantisation());
            assert!(first.5.contains(&("JPEG quality".to_owned(), quality.to_string())), "{:?}", first.5);
            let error = map
                .planes()
                .iter()
                .chain(map.albedo())
                .zip(back.planes().iter().chain(back.albedo()))
                .map(|(a, b)| max_abs_diff(a, b))
                .max()
                .unwrap();
            println!("{format} at quality {quality}: planes within {error} levels");
            // Measured on these maps: see docs/jpeg-ptm.md; the bound is the measurement rounded up.
            let bound = if quality == 95 { 4 } else { 12 };
            assert!(error <= bound, "{format} q{quality}: {error}");
            // Writing what was read keeps every header value (the sizes may differ: JPEG again).
            let again = dir.path().join(format!("{format}-{quality}-again.ptm"));
            registry().save(&back, &again, format, &options).unwrap();
            assert_eq!(header_values(&registry().open(&again).unwrap().map), first);
        }
    }
}

#[test]
fn crop_to_multiple_of_8_keeps_the_left_columns() {
    let map = sphere(21, 10);
    let mut out = Vec::new();
    let registry = registry();
    let writer = registry.writer("JPEG_LRGB").unwrap();
    writer.write(&map, &mut out, &WriteOptions { jpeg_quality: 100, crop_width_to_multiple_of_8: true }).unwrap();
    let back = read(&out).unwrap().map;
    assert_eq!((back.width(), back.height()), (16, 10));
    // Quality 100 still rounds in the DCT: 3 levels at the sharp rim of this sphere (measured).
    let left: Vec<u8> = map.plane(0, 5).chunks(21).flat_map(|row| row[..16].to_vec()).collect();
    let right: Vec<u8> = map.plane(0, 5).chunks(21).flat_map(|row| row[5..].to_vec()).collect();
    assert!(max_abs_diff(&left, back.plane(0, 5)) <= 3);
    assert!(max_abs_diff(&right, back.plane(0, 5)) > 20);
    let e = writer.write(
        &sphere(7, 7),
        &mut Vec::new(),
        &WriteOptions { jpeg_quality: 90, crop_width_to_multiple_of_8: true },
    );
    assert!(e.unwrap_err().to_string().contains("leaves none"));
    // An LRGB map written as JPEG_RGB goes through the layout conversion of ptm_io::convert.
    let mut rgb = Vec::new();
    registry.writer("JPEG_RGB").unwrap().write(&map, &mut rgb, &WriteOptions::default()).unwrap();
    assert_eq!(read(&rgb).unwrap().map.layout(), Layout::Rgb);
}

fn error_of(bytes: &[u8]) -> String {
    read(bytes).map(|_| ()).unwrap_err().to_string()
}

#[test]
fn bad_files_are_clean_errors_naming_the_problem() {
    let (w, h) = (16, 8);
    let good = Built::new(
        "PTM_FORMAT_JPEG_LRGB",
        w,
        h,
        smooth_planes(9, w, h, 1).iter().map(|p| encode(p, w, h, 90)).collect(),
    );
    assert!(read(&good.bytes()).is_ok());

    let mut b = good.clone();
    b.streams[3] = b"\xff\xd8 this is no JPEG".to_vec();
    let e = error_of(&b.bytes());
    assert!(e.starts_with("built.ptm: at byte offset") && e.contains("JPEG stream of plane 3 (a3)"), "{e}");

    let mut b = good.clone();
    let mut rgb = Vec::new();
    JpegEncoder::new_with_quality(&mut rgb, 90)
        .encode(&vec![90; (w * h * 3) as usize], w, h, ExtendedColorType::Rgb8)
        .unwrap();
    b.streams[7] = rgb;
    assert!(error_of(&b.bytes()).contains("plane 7 (G): it has 3 colour components"));

    let mut b = good.clone();
    b.streams[0] = encode(&vec![3; (w * (h + 1)) as usize], w, h + 1, 90);
    assert!(error_of(&b.bytes()).contains("16 × 9 pixels, but the header says 16 × 8"));

    // Entropy data cut short inside a stream (the sizes stay consistent).
    let mut b = good.clone();
    let len = b.streams[5].len();
    b.streams[5].truncate(len - 40);
    assert!(error_of(&b.bytes()).contains("plane 5"));

    let mut b = good.clone();
    b.side_info[4] = vec![0; 7];
    assert!(error_of(&b.bytes()).contains("side-information size of plane 4 is 7, not a multiple of 5"));

    let mut b = good.clone();
    b.order[8] = 0;
    assert!(error_of(&b.bytes()).contains("not a permutation"));

    let mut b = good.clone();
    b.reference[1] = 2;
    assert!(error_of(&b.bytes()).contains("predicted from plane 2, which is not rebuilt yet"));

    let mut b = good.clone();
    b.reference[6] = 6;
    assert!(error_of(&b.bytes()).contains("plane 6 is predicted from itself"));

    let mut b = good.clone();
    b.transforms[2] = 2;
    let e = read(&b.bytes()).unwrap_err();
    assert!(matches!(e.kind, ReadErrorKind::Unsupported { .. }), "{e}");
    assert!(e.to_string().contains("PTM_FORMAT_JPEG_LRGB is not supported: plane 2 uses motion compensation"));

    let mut b = good.clone();
    b.motion[9 + 4] = -3;
    assert!(error_of(&b.bytes()).contains("motion vector (0, -3)"));

    // Sizes past the end of the file, absurd and negative sizes: refused without allocating.
    let mut bytes = good.bytes();
    bytes.truncate(bytes.len() - 10);
    let e = read(&bytes).unwrap_err();
    assert!(matches!(e.kind, ReadErrorKind::Truncated { .. }), "{e}");
    assert!(e.to_string().contains("the JPEG stream of plane 8 needs"), "{e}");
    for (first_sizes, expect) in [
        ("9223372036854775807 9223372036854775807", "makes the body larger than memory"),
        ("-5 300", "is -5, not a byte count"),
        ("900000000000 300", "needs 900000000000 bytes"),
    ] {
        let mut b = good.clone();
        let rest: Vec<String> = good.streams[2..].iter().map(|s| s.len().to_string()).collect();
        b.size_line = Some(format!("{first_sizes} {}", rest.join(" ")));
        let e = error_of(&b.bytes());
        assert!(e.contains(expect), "{first_sizes}: {e}");
    }
}

#[test]
fn formats_without_a_reader_are_refused_with_the_reason() {
    for (format, reason) in [
        ("PTM_FORMAT_JPEGLS_RGB", "JPEG-LS"),
        ("PTM_FORMAT_JPEGLS_LRGB", "JPEG-LS"),
        ("PTM_FORMAT_PTM_LUT", "lookup table"),
        ("PTM_FORMAT_PTM_C_LUT", "lookup table"),
    ] {
        let e = read(format!("PTM_1.2\n{format}\n8\n5\n").as_bytes()).unwrap_err();
        assert!(matches!(e.kind, ReadErrorKind::Unsupported { .. }), "{e}");
        let text = e.to_string();
        assert!(text.contains(&format!("{format} is not supported")) && text.contains(reason), "{text}");
    }
}

#[test]
fn every_truncation_and_seeded_mutation_is_ok_or_a_clean_error() {
    for name in ["encoded-8x5/JPEG_LRGB.ptm", "encoded-8x5/JPEG_RGB.ptm"] {
        let bytes = std::fs::read(fixture(name)).unwrap();
        assert!(read(&bytes).is_ok());
        for len in 0..bytes.len() {
            // Every byte of the file is needed: each strict prefix is an error, not a map.
            assert!(read(&bytes[..len]).is_err(), "{name} cut at {len} was accepted");
        }
        let mut rng = SeededRng::new(2026);
        let (mut ok, mut err) = (0, 0);
        for _ in 0..1500 {
            let mut mutated = bytes.clone();
            for _ in 0..1 + rng.next_u64() % 4 {
                let at = (rng.next_u64() % mutated.len() as u64) as usize;
                mutated[at] = (rng.next_u64() & 0xff) as u8;
            }
            match read(&mutated) {
                Ok(_) => ok += 1,
                Err(e) => {
                    assert!(e.to_string().starts_with("built.ptm: "), "{e}");
                    err += 1;
                }
            }
        }
        println!("{name}: 1500 mutations → {ok} read, {err} refused");
        assert!(err > 0 && ok > 0);
    }
}

#[test]
fn cli_info_shows_the_compression_fields_and_convert_writes_jpeg() {
    let jpeg = fixture("encoded-8x5/JPEG_LRGB.ptm");
    let out = ptm_tests::run_ptm([std::ffi::OsStr::new("info"), jpeg.as_os_str()]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(text.contains("PTM_FORMAT_JPEG_LRGB"), "{text}");
    assert!(text.contains("order:") && text.contains("0 1 2 3 4 5 6 7 8"), "{text}");
    assert!(text.contains("JPEG sizes:") && text.contains("374 373 378"), "{text}");

    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("again.ptm");
    let out = ptm_tests::run_ptm([
        std::ffi::OsStr::new("convert"),
        jpeg.as_os_str(),
        target.as_os_str(),
        std::ffi::OsStr::new("--format"),
        std::ffi::OsStr::new("JPEG_RGB"),
    ]);
    // LRGB to RGB goes through the layout conversion.
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(registry().open(&target).unwrap().map.source().format, "PTM_FORMAT_JPEG_RGB");
    let out = ptm_tests::run_ptm([
        std::ffi::OsStr::new("convert"),
        jpeg.as_os_str(),
        target.as_os_str(),
        std::ffi::OsStr::new("--format"),
        std::ffi::OsStr::new("JPEG_LRGB"),
        std::ffi::OsStr::new("--quality"),
        std::ffi::OsStr::new("80"),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let back = registry().open(&target).unwrap().map;
    assert_eq!(back.source().format, "PTM_FORMAT_JPEG_LRGB");
    assert!(back.source().details.contains(&("JPEG quality".to_owned(), "80".to_owned())));
}
