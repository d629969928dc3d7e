//! Headers that claim huge sizes are refused before anything big is allocated. A counting
//! global allocator (this test binary's own) records the largest single allocation made
//! while reading, so the proof does not depend on the machine running out of memory.
//!
//! One test function only: the allocator's record is global to the process, and parallel
//! tests would mix their allocations.

// The allocator trait is unsafe to implement; this file only forwards to the system allocator
// and keeps a maximum, and it is not part of any shipped crate.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Write;
use std::sync::atomic::{AtomicUsize, Ordering};

use ptm_io::{ReadErrorKind, Registry};

struct Counting;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call forwards to `System` with the caller's arguments unchanged, so it upholds
// the same contract as `System`; the extra work is an atomic maximum, which cannot fail.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: same layout as given to us, which the caller guarantees is valid.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        // SAFETY: as in `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System` through this allocator with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        // SAFETY: `ptr` came from `System` with `layout`; the caller guarantees `new_size`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// More than the read buffers (1 MiB each), far less than any of the claimed bodies.
const SMALL: usize = 4 << 20;

fn header(width: u32, height: u32) -> Vec<u8> {
    format!("PTM_1.2\nPTM_FORMAT_LRGB\n{width}\n{height}\n1 1 1 1 1 1\n0 0 0 0 0 0\n").into_bytes()
}

/// Runs `read` and returns the largest allocation it made.
fn largest_allocation_of(read: impl FnOnce()) -> usize {
    LARGEST.store(0, Ordering::SeqCst);
    read();
    LARGEST.load(Ordering::SeqCst)
}

#[test]
fn huge_claims_are_refused_without_allocating() {
    let registry = Registry::with_builtins();

    // 100000 × 100000 exceeds the pixel limit: refused by the header parser, from a stream that
    // holds nothing but the header (so there is no body it could have read).
    let only_header = header(100_000, 100_000);
    let mut kind = None;
    let largest = largest_allocation_of(|| {
        kind = Some(registry.read(&only_header[..], "huge.ptm").map(|_| ()).unwrap_err().kind);
    });
    assert!(matches!(kind, Some(ReadErrorKind::TooLarge { width: 100_000, height: 100_000, .. })), "{kind:?}");
    assert!(largest < SMALL, "largest allocation {largest} bytes");

    // 16384 × 16384 is within the limit (2.4 GB of planes), but the file holds 100 body bytes:
    // refused before the planes are allocated, from memory and from a file.
    let mut short = header(16_384, 16_384);
    short.extend([0u8; 100]);
    let largest = largest_allocation_of(|| {
        kind = Some(registry.read_bytes(&short, "short.ptm").map(|_| ()).unwrap_err().kind);
    });
    assert!(matches!(kind, Some(ReadErrorKind::Truncated { found: 100, .. })), "{kind:?}");
    assert!(largest < SMALL, "largest allocation {largest} bytes");

    let mut file = tempfile::NamedTempFile::new().unwrap();
    file.write_all(&short).unwrap();
    file.flush().unwrap();
    let largest = largest_allocation_of(|| {
        kind = Some(registry.open(file.path()).map(|_| ()).unwrap_err().kind);
    });
    assert!(matches!(kind, Some(ReadErrorKind::Truncated { found: 100, .. })), "{kind:?}");
    assert!(largest < SMALL, "largest allocation {largest} bytes");

    // The counter works: a real read of a 512 × 512 file allocates its 256 KiB planes.
    let mut real = header(512, 512);
    real.extend(vec![7u8; 9 * 512 * 512]);
    let largest = largest_allocation_of(|| {
        registry.read_bytes(&real, "real.ptm").unwrap();
    });
    assert!(largest >= 512 * 512, "largest allocation {largest} bytes");
}
