//! Checks a file before the dynamic loader maps it: it must be a regular file, and on ELF
//! platforms an ELF shared library of this machine whose headers and loadable segments lie
//! inside the file.
//!
//! Why: `dlopen` maps the segments the program headers name. A library truncated by an
//! interrupted copy or a build still writing it points past the end of the file, and touching
//! such a mapping raises SIGBUS inside the loader, killing the process before any error can be
//! reported. A foreign file (a text file, a PNG) gets only the loader's terse message. This
//! module reads the headers itself (safe code, bounded reads) and refuses with a reason.
//!
//! The layout follows the System V ABI's ELF header and program header tables (the `Elf32_Ehdr`,
//! `Elf64_Ehdr`, `Elf32_Phdr` and `Elf64_Phdr` records of the ELF specification, as `elf(5)`
//! describes them).

use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// Why a file is not a loadable library; the text is shown after the file's name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(crate) enum FileProblem {
    /// The file could not be opened or read (the system's reason).
    Unreadable(String),
    /// A directory, FIFO, device…: never handed to the loader (a FIFO would block it).
    NotARegularFile,
    /// The bytes do not start an ELF shared library of this machine.
    NotElf(String),
    /// Headers or segments end past the end of the file.
    Truncated(String),
}

impl std::fmt::Display for FileProblem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            FileProblem::Unreadable(reason) => write!(f, "{reason}"),
            FileProblem::NotARegularFile => write!(f, "not a regular file"),
            FileProblem::NotElf(detail) => write!(f, "not an ELF shared library ({detail})"),
            FileProblem::Truncated(detail) => write!(f, "truncated: headers point past the end ({detail})"),
        }
    }
}

/// ELF identification: magic, class (32/64 bit) and data encoding (byte order).
const MAGIC: [u8; 4] = [0x7f, b'E', b'L', b'F'];
const CLASS_32: u8 = 1;
const CLASS_64: u8 = 2;
const DATA_LE: u8 = 1;
const DATA_BE: u8 = 2;
/// `e_type` of a shared object (also position-independent executables).
const TYPE_DYN: u16 = 3;
/// `p_type` of a segment the loader maps.
const SEGMENT_LOAD: u32 = 1;
/// The program header table is read in full; real libraries have about ten entries.
const MAX_PROGRAM_HEADERS: u64 = 4096;

/// The `e_machine` value of the machine this host runs on, when known.
fn host_machine() -> Option<u16> {
    match std::env::consts::ARCH {
        "x86" => Some(3),
        "x86_64" => Some(62),
        "arm" => Some(40),
        "aarch64" => Some(183),
        "riscv64" | "riscv32" => Some(243),
        "powerpc64" => Some(21),
        "s390x" => Some(22),
        "loongarch64" => Some(258),
        _ => None,
    }
}

/// Reads little- or big-endian unsigned fields out of a header.
struct Fields<'a> {
    bytes: &'a [u8],
    little: bool,
}

impl Fields<'_> {
    fn u16(&self, at: usize) -> u16 {
        let b = [self.bytes[at], self.bytes[at + 1]];
        if self.little { u16::from_le_bytes(b) } else { u16::from_be_bytes(b) }
    }
    fn u32(&self, at: usize) -> u32 {
        let b: [u8; 4] = self.bytes[at..at + 4].try_into().expect("4 bytes");
        if self.little { u32::from_le_bytes(b) } else { u32::from_be_bytes(b) }
    }
    fn u64(&self, at: usize) -> u64 {
        let b: [u8; 8] = self.bytes[at..at + 8].try_into().expect("8 bytes");
        if self.little { u64::from_le_bytes(b) } else { u64::from_be_bytes(b) }
    }
    /// A word of the file's class: 4 bytes in ELF32, 8 in ELF64.
    fn word(&self, at: usize, wide: bool) -> u64 {
        if wide { self.u64(at) } else { u64::from(self.u32(at)) }
    }
}

/// Checks that `path` is a regular file the loader can map without reading past its end.
/// On platforms whose libraries are not ELF (macOS, Windows) only the file type is checked.
pub(crate) fn check_library_file(path: &Path) -> Result<(), FileProblem> {
    let metadata = std::fs::metadata(path).map_err(|e| FileProblem::Unreadable(io_reason(&e)))?;
    if !metadata.is_file() {
        return Err(FileProblem::NotARegularFile);
    }
    if cfg!(any(target_vendor = "apple", windows)) {
        return Ok(());
    }
    let mut file = std::fs::File::open(path).map_err(|e| FileProblem::Unreadable(io_reason(&e)))?;
    // The metadata of the open file, so that the size belongs to the bytes being read.
    let size = file.metadata().map_err(|e| FileProblem::Unreadable(io_reason(&e)))?.len();
    let mut header = Vec::with_capacity(64);
    (&mut file).take(64).read_to_end(&mut header).map_err(|e| FileProblem::Unreadable(io_reason(&e)))?;
    let (phoff, phentsize, phnum, little, wide) = check_header(&header, size)?;
    let table_len = u64::from(phentsize) * u64::from(phnum);
    let mut table = Vec::with_capacity(table_len as usize);
    file.seek(SeekFrom::Start(phoff)).map_err(|e| FileProblem::Unreadable(io_reason(&e)))?;
    file.take(table_len).read_to_end(&mut table).map_err(|e| FileProblem::Unreadable(io_reason(&e)))?;
    if (table.len() as u64) < table_len {
        // The file shrank since its size was read (a build still writing it).
        return Err(FileProblem::Truncated("the file ended while its program headers were read".into()));
    }
    check_segments(&table, phentsize, size, little, wide)
}

/// The system's reason without Rust's " (os error N)" suffix.
fn io_reason(error: &std::io::Error) -> String {
    match error.kind() {
        std::io::ErrorKind::NotFound => "no such file".into(),
        std::io::ErrorKind::PermissionDenied => "permission denied".into(),
        _ => error.to_string(),
    }
}

/// Checks the ELF header (`header` holds up to the first 64 bytes of a file of `size` bytes);
/// returns where the program header table is, its entry size and count, the byte order and
/// whether the file is 64-bit.
fn check_header(header: &[u8], size: u64) -> Result<(u64, u16, u16, bool, bool), FileProblem> {
    if header.len() >= MAGIC.len() && header[..4] == MAGIC && header.len() < 16 {
        return Err(FileProblem::Truncated(format!(
            "the file ends inside the ELF identification, at byte {}",
            header.len()
        )));
    }
    if header.len() < 16 || header[..4] != MAGIC {
        return Err(FileProblem::NotElf(if header.is_empty() {
            "the file is empty".into()
        } else {
            "no ELF signature at the start".into()
        }));
    }
    let wide = match header[4] {
        CLASS_32 => false,
        CLASS_64 => true,
        other => return Err(FileProblem::NotElf(format!("unknown ELF class {other}"))),
    };
    let little = match header[5] {
        DATA_LE => true,
        DATA_BE => false,
        other => return Err(FileProblem::NotElf(format!("unknown ELF byte order {other}"))),
    };
    if wide != cfg!(target_pointer_width = "64") {
        return Err(FileProblem::NotElf(format!(
            "a {}-bit library, this program is {}-bit",
            if wide { 64 } else { 32 },
            usize::BITS
        )));
    }
    if little != cfg!(target_endian = "little") {
        return Err(FileProblem::NotElf("a library of the other byte order".into()));
    }
    let header_len = if wide { 64 } else { 52 };
    if header.len() < header_len {
        return Err(FileProblem::Truncated(format!("the file ends inside the ELF header, at byte {}", header.len())));
    }
    let f = Fields { bytes: header, little };
    let kind = f.u16(16);
    if kind != TYPE_DYN {
        let what = match kind {
            1 => "a relocatable object (.o)".to_string(),
            2 => "an executable".to_string(),
            4 => "a core dump".to_string(),
            other => format!("ELF type {other}"),
        };
        return Err(FileProblem::NotElf(what));
    }
    let machine = f.u16(18);
    if let Some(host) = host_machine()
        && machine != host
    {
        return Err(FileProblem::NotElf(format!(
            "built for machine type {machine}, this is {} (type {host})",
            std::env::consts::ARCH
        )));
    }
    // e_phoff after e_entry; e_phentsize and e_phnum after e_flags and e_ehsize.
    let (phoff, phentsize, phnum) =
        if wide { (f.u64(32), f.u16(54), f.u16(56)) } else { (u64::from(f.u32(28)), f.u16(42), f.u16(44)) };
    let min_entry = if wide { 56 } else { 32 };
    if phnum == 0 || u64::from(phnum) > MAX_PROGRAM_HEADERS || usize::from(phentsize) < min_entry {
        return Err(FileProblem::NotElf(format!(
            "{phnum} program headers of {phentsize} bytes: not a loadable library"
        )));
    }
    let table_end = phoff.checked_add(u64::from(phentsize) * u64::from(phnum));
    if table_end.is_none_or(|end| end > size) {
        return Err(FileProblem::Truncated(format!(
            "the program header table ends at byte {}, the file has {size} bytes",
            table_end.map_or_else(|| "beyond 2⁶⁴".into(), |e| e.to_string())
        )));
    }
    // The section header table is not mapped, but it is the last thing a linker or a copy
    // writes: a file cut short anywhere lacks it, even when its segments are whole.
    let (shoff, shentsize, shnum) =
        if wide { (f.u64(40), f.u16(58), f.u16(60)) } else { (u64::from(f.u32(32)), f.u16(46), f.u16(48)) };
    let sections_end = shoff.checked_add(u64::from(shentsize) * u64::from(shnum));
    if shoff != 0 && sections_end.is_none_or(|end| end > size) {
        return Err(FileProblem::Truncated(format!(
            "the section header table ends at byte {}, the file has {size} bytes",
            sections_end.map_or_else(|| "beyond 2⁶⁴".into(), |e| e.to_string())
        )));
    }
    Ok((phoff, phentsize, phnum, little, wide))
}

/// Checks that every loadable segment's file bytes lie inside the file.
fn check_segments(table: &[u8], phentsize: u16, size: u64, little: bool, wide: bool) -> Result<(), FileProblem> {
    let mut loads = 0;
    for (i, entry) in table.chunks_exact(usize::from(phentsize)).enumerate() {
        let f = Fields { bytes: entry, little };
        if f.u32(0) != SEGMENT_LOAD {
            continue;
        }
        loads += 1;
        // Elf64_Phdr: type, flags, offset, vaddr, paddr, filesz; Elf32_Phdr: type, offset,
        // vaddr, paddr, filesz.
        let (offset, file_size) =
            if wide { (f.word(8, true), f.word(32, true)) } else { (f.word(4, false), f.word(16, false)) };
        let end = offset.checked_add(file_size);
        if end.is_none_or(|end| end > size) {
            return Err(FileProblem::Truncated(format!(
                "loadable segment {i} ends at byte {}, the file has {size} bytes",
                end.map_or_else(|| "beyond 2⁶⁴".into(), |e| e.to_string())
            )));
        }
    }
    if loads == 0 {
        return Err(FileProblem::NotElf("it has no loadable segment".into()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A minimal 64-bit little-endian shared-object header with one program header.
    fn header_64(phoff: u64, phnum: u16) -> Vec<u8> {
        let mut h = vec![0u8; 64];
        h[..4].copy_from_slice(&MAGIC);
        h[4] = CLASS_64;
        h[5] = DATA_LE;
        h[16..18].copy_from_slice(&TYPE_DYN.to_le_bytes());
        h[18..20].copy_from_slice(&host_machine().unwrap_or(0).to_le_bytes());
        h[32..40].copy_from_slice(&phoff.to_le_bytes());
        h[54..56].copy_from_slice(&56u16.to_le_bytes());
        h[56..58].copy_from_slice(&phnum.to_le_bytes());
        h
    }

    fn load_segment(offset: u64, file_size: u64) -> Vec<u8> {
        let mut p = vec![0u8; 56];
        p[..4].copy_from_slice(&SEGMENT_LOAD.to_le_bytes());
        p[8..16].copy_from_slice(&offset.to_le_bytes());
        p[32..40].copy_from_slice(&file_size.to_le_bytes());
        p
    }

    #[cfg(all(target_pointer_width = "64", target_endian = "little"))]
    #[test]
    fn headers_and_segments_are_checked_against_the_size() {
        let header = header_64(64, 1);
        assert!(check_header(&header, 120).is_ok());
        assert!(matches!(check_header(&header, 100), Err(FileProblem::Truncated(_))));
        assert!(matches!(check_header(&header[..40], 120), Err(FileProblem::Truncated(_))));
        assert!(check_segments(&load_segment(0, 4096), 56, 4096, true, true).is_ok());
        let err = check_segments(&load_segment(4000, 200), 56, 4096, true, true).unwrap_err();
        assert_eq!(
            err.to_string(),
            "truncated: headers point past the end (loadable segment 0 ends at byte 4200, the file has 4096 bytes)"
        );
        assert!(matches!(
            check_segments(&load_segment(u64::MAX, 2), 56, 4096, true, true),
            Err(FileProblem::Truncated(_))
        ));
        let mut none = load_segment(0, 10);
        none[0] = 2;
        assert!(matches!(check_segments(&none, 56, 4096, true, true), Err(FileProblem::NotElf(_))));
    }

    #[cfg(all(target_pointer_width = "64", target_endian = "little"))]
    #[test]
    fn foreign_files_are_named_as_such() {
        assert!(
            check_header(b"\x89PNG\r\n\x1a\n........", 100)
                .unwrap_err()
                .to_string()
                .starts_with("not an ELF shared library")
        );
        assert!(check_header(b"", 0).unwrap_err().to_string().contains("empty"));
        let mut executable = header_64(64, 1);
        executable[16] = 2;
        assert!(check_header(&executable, 200).unwrap_err().to_string().contains("an executable"));
        let mut thirty_two = header_64(64, 1);
        thirty_two[4] = CLASS_32;
        assert!(check_header(&thirty_two, 200).unwrap_err().to_string().contains("32-bit"));
        let mut foreign_machine = header_64(64, 1);
        foreign_machine[18..20].copy_from_slice(&9999u16.to_le_bytes());
        assert!(check_header(&foreign_machine, 200).unwrap_err().to_string().contains("machine type 9999"));
    }
}
