//! Bad input never panics: every truncation and 10,000 seeded random mutations of each fixture
//! give `Ok` or a clean `Err`, and a header claiming 100000 × 100000 is refused from a stream
//! holding nothing else. (The proof that no large allocation happens is the counting-allocator
//! test in `ptm-io/tests/allocation.rs`, a binary of its own.)

use std::panic::{AssertUnwindSafe, catch_unwind};

use ptm_core::synthetic::SeededRng;
use ptm_io::{ReadErrorKind, Registry};

const MUTATIONS: usize = 10_000;

/// Bytes a mutation likes to put into headers: digits, signs, separators, line ends.
const INTERESTING: &[u8] = b"0123456789-+. \t\r\n\0\xff";

fn is_raw(name: &str) -> bool {
    !name.contains("JPEG")
}

/// Reads `bytes`, turning a panic into a test failure that names the case.
fn read_without_panic(registry: &Registry, bytes: &[u8], case: &str) -> Result<(), ReadErrorKind> {
    match catch_unwind(AssertUnwindSafe(|| registry.read_bytes(bytes, "mutated.ptm"))) {
        Ok(result) => result.map(|_| ()).map_err(|e| e.kind),
        Err(_) => panic!("the reader panicked on {case}"),
    }
}

#[test]
fn every_truncation_is_a_clean_error() {
    let registry = Registry::with_builtins();
    for path in ptm_tests::ptm_fixtures() {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let bytes = std::fs::read(&path).unwrap();
        let mut truncated_kinds = 0;
        for len in 0..bytes.len() {
            let result = read_without_panic(&registry, &bytes[..len], &format!("{name} cut to {len} bytes"));
            if is_raw(&name) {
                // A raw body is fixed-size, so no strict prefix can be a whole file.
                let kind = result.expect_err(&format!("{name} cut to {len} bytes was accepted"));
                truncated_kinds += usize::from(matches!(kind, ReadErrorKind::Truncated { .. }));
            }
        }
        if is_raw(&name) {
            // Every prefix that ends inside the body says so: 9 or 18 bytes × 40 pixels of them.
            assert!(truncated_kinds >= 360, "{name}: only {truncated_kinds} truncations reported as such");
        }
        read_without_panic(&registry, &bytes, &name).unwrap_or_else(|e| panic!("{name}: {e}"));
    }
}

#[test]
fn random_mutations_never_panic() {
    let registry = Registry::with_builtins();
    for (index, path) in ptm_tests::ptm_fixtures().into_iter().enumerate() {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let original = std::fs::read(&path).unwrap();
        let mut rng = SeededRng::new(0x5EED + index as u64);
        let (mut ok, mut err) = (0, 0);
        for case in 0..MUTATIONS {
            let bytes = mutate(&original, &mut rng);
            match read_without_panic(&registry, &bytes, &format!("{name} mutation {case}")) {
                Ok(()) => ok += 1,
                Err(_) => err += 1,
            }
        }
        // The mutations hit both the header (errors) and the data (still valid files).
        assert!(ok > 0 && err > 0, "{name}: {ok} accepted, {err} refused");
    }
}

/// One to four edits: overwrite a byte (random or "interesting"), insert, delete, or cut.
fn mutate(original: &[u8], rng: &mut SeededRng) -> Vec<u8> {
    let mut bytes = original.to_vec();
    let edits = 1 + rng.next_u64() % 4;
    for _ in 0..edits {
        let len = bytes.len().max(1) as u64;
        // Half of the edits go into the first 128 bytes, where the header is.
        let at = if rng.next_u64().is_multiple_of(2) { rng.next_u64() % len.min(128) } else { rng.next_u64() % len }
            as usize;
        let interesting = INTERESTING[(rng.next_u64() % INTERESTING.len() as u64) as usize];
        let random = rng.next_u64() as u8;
        match rng.next_u64() % 6 {
            0 | 1 if at < bytes.len() => bytes[at] = random,
            2 if at < bytes.len() => bytes[at] = interesting,
            3 => bytes.insert(at.min(bytes.len()), interesting),
            4 if at < bytes.len() => {
                bytes.remove(at);
            }
            _ => bytes.truncate(at),
        }
    }
    bytes
}

#[test]
fn absurd_size_is_refused_from_a_stream_holding_only_the_header() {
    let header = b"PTM_1.2\nPTM_FORMAT_LRGB\n100000\n100000\n1 1 1 1 1 1\n0 0 0 0 0 0\n";
    let e = Registry::with_builtins().read(&header[..], "huge.ptm").unwrap_err();
    assert!(matches!(e.kind, ReadErrorKind::TooLarge { width: 100_000, height: 100_000, .. }), "{e}");
    assert!(e.to_string().contains("exceed the limit"), "{e}");
    // A lower configured limit is obeyed too.
    let mut registry = Registry::with_builtins();
    registry.limits.max_pixels = 39;
    let fixture = std::fs::read(ptm_tests::fixture("encoded-8x5/LRGB.ptm")).unwrap();
    let e = registry.read_bytes(&fixture, "LRGB.ptm").unwrap_err();
    assert!(matches!(e.kind, ReadErrorKind::TooLarge { width: 8, height: 5, limit: 39 }), "{e}");
}
