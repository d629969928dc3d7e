//! Uncompressed PTM files: every fixture reads, LRGB and RGB round trips are byte-exact, the
//! first stored row is the bottom row, and the header variants real writers produce.

use ptm_core::Layout;
use ptm_io::ptm::{PtmHeader, parse_header};
use ptm_io::{Limits, ReadContext, ReadErrorKind, Registry, WriteOptions};

/// The uncompressed fixtures, with their layout.
const RAW: [(&str, Layout); 3] = [
    ("encoded-8x5/LRGB.ptm", Layout::Lrgb),
    ("encoded-8x5/RGB.ptm", Layout::Rgb),
    ("ptmfitter-8x5/reference_8x5.ptm", Layout::Lrgb),
];

fn fixture_bytes(name: &str) -> Vec<u8> {
    std::fs::read(ptm_tests::fixture(name)).expect("fixture")
}

fn header_of(bytes: &[u8]) -> PtmHeader {
    let mut ctx = ReadContext::new("header", Limits::default());
    parse_header(&mut &bytes[..], &mut ctx).expect("header")
}

/// The header values a writer must keep (everything but where the body starts).
fn values(h: &PtmHeader) -> (String, String, u32, u32, [f32; 6], [f32; 6]) {
    (h.version.clone(), h.format.clone(), h.width, h.height, h.scale, h.bias)
}

#[test]
fn every_fixture_reads() {
    let registry = Registry::with_builtins();
    for path in ptm_tests::ptm_fixtures() {
        let loaded = registry.open(&path).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((loaded.map.width(), loaded.map.height()), (8, 5), "{}", path.display());
        assert!(loaded.warnings.is_empty(), "{}: {:?}", path.display(), loaded.warnings);
    }
    for (name, layout) in RAW {
        let map = registry.open(ptm_tests::fixture(name)).unwrap().map;
        assert_eq!(map.layout(), layout, "{name}");
        assert_eq!(map.source().version, "PTM_1.2");
        assert_eq!(map.source().format, format!("PTM_FORMAT_{}", layout.name()));
    }
}

#[test]
fn lrgb_and_rgb_round_trips_are_byte_identical() {
    let registry = Registry::with_builtins();
    for (name, layout) in RAW {
        let original = fixture_bytes(name);
        let map = registry.read_bytes(&original, name).unwrap().map;
        let mut written = Vec::new();
        registry.writer(layout.name()).unwrap().write(&map, &mut written, &WriteOptions::default()).unwrap();

        let (before, after) = (header_of(&original), header_of(&written));
        assert_eq!(values(&before), values(&after), "{name}");
        let body_len = 40 * if layout == Layout::Rgb { 18 } else { 9 };
        let body = &original[before.body_offset as usize..];
        assert_eq!(body.len(), body_len, "{name}: the fixture has no trailing bytes");
        assert_eq!(&written[after.body_offset as usize..], body, "{name}");

        let again = registry.read_bytes(&written, "written.ptm").unwrap().map;
        assert_eq!(again.planes(), map.planes(), "{name}");
        assert_eq!(again.albedo(), map.albedo(), "{name}");
        assert_eq!(again.quantisation(), map.quantisation(), "{name}");
    }
}

#[test]
fn hp_header_layout_is_kept_for_strict_readers() {
    // RTIViewer wants one item a line and exactly six tokens on the scale and bias lines.
    let original = fixture_bytes("ptmfitter-8x5/reference_8x5.ptm");
    let registry = Registry::with_builtins();
    let map = registry.read_bytes(&original, "reference_8x5.ptm").unwrap().map;
    let mut written = Vec::new();
    registry.writer("LRGB").unwrap().write(&map, &mut written, &WriteOptions::default()).unwrap();
    let offset = header_of(&original).body_offset as usize;
    // HP's own header comes back byte for byte.
    assert_eq!(String::from_utf8_lossy(&written[..offset]), String::from_utf8_lossy(&original[..offset]));
}

#[test]
fn first_stored_row_is_the_bottom_row() {
    // 3 × 2 LRGB written by hand: file row 0 has constant terms 10, 11, 12 and red 1, 2, 3;
    // file row 1 has 20, 21, 22 and red 4, 5, 6.
    let mut file = b"PTM_1.2\nPTM_FORMAT_LRGB\n3\n2\n1 1 1 1 1 1\n0 0 0 0 0 0\n".to_vec();
    for a5 in [10u8, 11, 12, 20, 21, 22] {
        file.extend([0, 0, 0, 0, 0, a5]);
    }
    for red in 1..=6u8 {
        file.extend([red, 0, 0]);
    }
    let map = Registry::with_builtins().read_bytes(&file, "rows.ptm").unwrap().map;
    // The model is top-down: its top row (y = 0) is the file's second row.
    assert_eq!(map.plane(0, 5), &[20, 21, 22, 10, 11, 12]);
    assert_eq!(map.albedo()[0], [4, 5, 6, 1, 2, 3]);
    // Overhead the luminance is a5, so the top-left pixel is red 4 · 20 / 255 and the
    // bottom-left red 1 · 10 / 255.
    let light = ptm_core::Light::OVERHEAD;
    assert_eq!(map.evaluate(0, 0, light)[0], 4.0 * 20.0 / 255.0);
    assert_eq!(map.evaluate(0, 1, light)[0], 10.0 / 255.0);
}

#[test]
fn crlf_shared_lines_and_float_biases_read_the_same_body() {
    let original = fixture_bytes("encoded-8x5/LRGB.ptm");
    let registry = Registry::with_builtins();
    let reference = registry.read_bytes(&original, "LRGB.ptm").unwrap().map;
    let h = header_of(&original);
    let scales: Vec<String> = h.scale.iter().map(f32::to_string).collect();
    // Width and height on one line, scale and bias on one line, CR LF endings, trailing
    // spaces, and a bias given as a float.
    let text =
        format!("PTM_1.2 \r\nPTM_FORMAT_LRGB\r\n8 5\r\n{} 218.5 114 -3044 -8127 -5508 -370 \r\n", scales.join(" "));
    let mut file = text.into_bytes();
    file.extend_from_slice(&original[h.body_offset as usize..]);
    let map = registry.read_bytes(&file, "crlf.ptm").unwrap().map;
    assert_eq!(map.planes(), reference.planes());
    assert_eq!(map.albedo(), reference.albedo());
    assert_eq!(map.quantisation().scale(0), reference.quantisation().scale(0));
    assert_eq!(map.quantisation().bias(0), [218.5, 114.0, -3044.0, -8127.0, -5508.0, -370.0]);
    // The fixture's own negative biases.
    assert_eq!(reference.quantisation().bias(0), [218.0, 114.0, -3044.0, -8127.0, -5508.0, -370.0]);
}

#[test]
fn wrong_headers_list_the_supported_formats() {
    let registry = Registry::with_builtins();
    let cases: [(&str, &[u8]); 4] = [
        ("empty", b""),
        ("png", b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR"),
        ("text", b"hello\nworld\n"),
        ("unknown format string", b"PTM_1.2\nPTM_FORMAT_FOO\n8\n5\n1 1 1 1 1 1\n0 0 0 0 0 0\n"),
    ];
    for (what, bytes) in cases {
        let e = registry.read_bytes(bytes, "bad.ptm").unwrap_err();
        assert!(matches!(e.kind, ReadErrorKind::UnknownFormat { .. }), "{what}: {e}");
        let message = e.to_string();
        assert!(message.starts_with("bad.ptm: not a supported format"), "{what}: {message}");
        for format in ["PTM_FORMAT_LRGB", "PTM_FORMAT_RGB", "PTM_FORMAT_LUM"] {
            assert!(message.contains(format), "{what}: {message}");
        }
    }
    let e = registry.read_bytes(cases[3].1, "bad.ptm").unwrap_err();
    assert!(e.to_string().contains("it starts with \"PTM_1.2\" then \"PTM_FORMAT_FOO\""), "{e}");
}

#[test]
fn header_errors_name_the_line() {
    let registry = Registry::with_builtins();
    let e = registry.read_bytes(b"PTM_1.2\nPTM_FORMAT_RGB\n8\n5\n1 1 x 1 1 1\n", "bad.ptm").unwrap_err();
    assert!(matches!(e.kind, ReadErrorKind::Header { line: 5, .. }), "{e}");
    assert!(e.to_string().contains("scale 2 must be a finite number, found \"x\""), "{e}");
}
