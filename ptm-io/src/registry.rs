//! The registry of readers and writers. Readers are chosen by what the file's first bytes say,
//! never by its name (the name only appears in error messages), as image-rs does with its
//! table of signatures.

use std::fs::File;
use std::io::{BufRead, BufReader, Cursor, Read, Write};
use std::path::Path;

use ptm_core::ReflectanceMap;

use crate::{ReadError, ReadErrorKind, WriteError, WriteErrorKind};

/// How many leading bytes a reader sees to decide whether it takes a file.
pub const PROBE_LEN: usize = 4096;

/// Limits that protect against absurd or hostile headers; checked before anything is allocated.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// The most pixels (width · height) a map may have. Default 2^28 (16384 × 16384).
    pub max_pixels: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Self { max_pixels: 1 << 28 }
    }
}

pub use ptm_core::Progress;

/// What a reader gets besides the bytes: the file's name for messages, the limits, a place for
/// warnings, and an optional progress callback.
pub struct ReadContext<'a> {
    /// The file's path or name, for messages.
    pub file: String,
    /// Size limits.
    pub limits: Limits,
    /// Things worth telling the user that do not stop the read.
    pub warnings: Vec<String>,
    /// The length of the whole input in bytes, when known (files, memory), so that readers can
    /// refuse a body that cannot be there before allocating for it.
    pub input_len: Option<u64>,
    progress: Option<Progress<'a>>,
}

impl<'a> ReadContext<'a> {
    /// A context for reading `file`.
    pub fn new(file: impl Into<String>, limits: Limits) -> Self {
        Self { file: file.into(), limits, warnings: Vec::new(), input_len: None, progress: None }
    }

    /// Records the length of the whole input (see [`ReadContext::input_len`]).
    pub fn with_input_len(mut self, len: u64) -> Self {
        self.input_len = Some(len);
        self
    }

    /// Adds a progress callback.
    pub fn with_progress(mut self, progress: Progress<'a>) -> Self {
        self.progress = Some(progress);
        self
    }

    /// An error about this file.
    pub fn error(&self, kind: ReadErrorKind) -> ReadError {
        ReadError::new(self.file.clone(), kind)
    }

    /// Records a warning.
    pub fn warn(&mut self, message: impl Into<String>) {
        self.warnings.push(message.into());
    }

    /// Reports progress.
    pub fn report(&mut self, done: u64, total: u64) {
        if let Some(p) = self.progress {
            p(done, total);
        }
    }

    /// Checks claimed dimensions against the limits and returns the pixel count.
    pub fn check_size(&self, width: u64, height: u64) -> Result<usize, ReadError> {
        let too_large = || self.error(ReadErrorKind::TooLarge { width, height, limit: self.limits.max_pixels });
        let pixels = width.checked_mul(height).ok_or_else(too_large)?;
        if width == 0 || height == 0 {
            return Err(self.error(ReadErrorKind::Corrupt {
                offset: None,
                problem: format!("the map is empty ({width} × {height})"),
            }));
        }
        if pixels > self.limits.max_pixels {
            return Err(too_large());
        }
        usize::try_from(pixels).map_err(|_| too_large())
    }
}

/// A reader of one family of formats.
pub trait FormatReader: Send + Sync {
    /// A short name, e.g. "PTM (uncompressed)".
    fn name(&self) -> &'static str;

    /// The headers it takes, for messages and listings (e.g. "PTM_1.2 PTM_FORMAT_LRGB").
    fn signatures(&self) -> Vec<String>;

    /// Whether it takes a file that starts with `head` (up to [`PROBE_LEN`] bytes).
    fn probe(&self, head: &[u8]) -> bool;

    /// Reads a whole file from its first byte.
    fn read(&self, input: &mut dyn BufRead, ctx: &mut ReadContext<'_>) -> Result<ReflectanceMap, ReadError>;

    /// Whether it takes a directory (formats made of several files); false by default.
    fn probe_directory(&self, dir: &Path) -> bool {
        let _ = dir;
        false
    }

    /// Reads a directory that [`FormatReader::probe_directory`] took.
    fn read_directory(&self, dir: &Path, ctx: &mut ReadContext<'_>) -> Result<ReflectanceMap, ReadError> {
        let _ = dir;
        Err(ctx
            .error(ReadErrorKind::Unsupported { format: self.name().into(), reason: "not a directory format".into() }))
    }
}

/// Options for writers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WriteOptions {
    /// JPEG quality 1..=100 for the JPEG-based formats.
    pub jpeg_quality: u8,
    /// Crop the width to a multiple of 8, because RTIViewer shears JPEG PTMs of other widths
    /// (docs/formats.md §1.5).
    pub crop_width_to_multiple_of_8: bool,
}

impl Default for WriteOptions {
    fn default() -> Self {
        Self { jpeg_quality: 90, crop_width_to_multiple_of_8: false }
    }
}

/// A writer of one format.
pub trait FormatWriter: Send + Sync {
    /// The name used by `--format`, e.g. "LRGB".
    fn name(&self) -> &'static str;

    /// One line on what it writes.
    fn description(&self) -> &'static str;

    /// Writes the map as one stream.
    fn write(&self, map: &ReflectanceMap, out: &mut dyn Write, options: &WriteOptions) -> Result<(), WriteErrorKind>;

    /// Writes the map to `path` atomically (a failure leaves an existing file as it was);
    /// formats made of several files override this with [`crate::atomic::replace_directory`].
    fn save(&self, map: &ReflectanceMap, path: &Path, options: &WriteOptions) -> Result<(), WriteErrorKind> {
        crate::atomic::write_atomically(path, |out| self.write(map, out, options))
    }
}

/// A map that was read, with what the reader had to say.
#[derive(Debug)]
pub struct Loaded {
    /// The map.
    pub map: ReflectanceMap,
    /// Warnings that did not stop the read.
    pub warnings: Vec<String>,
    /// The reader that took the file.
    pub reader: &'static str,
}

/// Readers and writers, and the limits they read under.
pub struct Registry {
    readers: Vec<Box<dyn FormatReader>>,
    writers: Vec<Box<dyn FormatWriter>>,
    /// Size limits for reading.
    pub limits: Limits,
}

impl Default for Registry {
    fn default() -> Self {
        Self::with_builtins()
    }
}

impl Registry {
    /// A registry with no readers or writers.
    pub fn empty() -> Self {
        Self { readers: Vec::new(), writers: Vec::new(), limits: Limits::default() }
    }

    /// A registry with every built-in reader and writer, in the order they are asked: one line
    /// per format direction, so that a new format is one module and two lines here.
    pub fn with_builtins() -> Self {
        use crate::{hsh, ptm, relight, rti};
        let mut r = Self::empty();
        r.add_reader(Box::new(ptm::raw::RawPtmReader));
        r.add_writer(Box::new(ptm::raw::RawPtmWriter::LRGB));
        r.add_writer(Box::new(ptm::raw::RawPtmWriter::RGB));
        r.add_reader(Box::new(ptm::jpeg::JpegPtmReader));
        r.add_reader(Box::new(ptm::jpeg::RefusedPtmReader));
        r.add_writer(Box::new(ptm::jpeg::JpegPtmWriter::LRGB));
        r.add_writer(Box::new(ptm::jpeg::JpegPtmWriter::RGB));
        r.add_reader(Box::new(rti::RtiReader));
        r.add_reader(Box::new(hsh::HshReader));
        r.add_reader(Box::new(relight::RelightReader));
        r.add_writer(Box::new(rti::RtiWriter));
        r.add_writer(Box::new(hsh::HshWriter));
        r.add_writer(Box::new(relight::RelightWriter));
        r.add_writer(Box::new(relight::RelightYccWriter));
        r
    }

    /// Adds a reader; earlier readers are asked first.
    pub fn add_reader(&mut self, reader: Box<dyn FormatReader>) {
        self.readers.push(reader);
    }

    /// Adds a writer.
    pub fn add_writer(&mut self, writer: Box<dyn FormatWriter>) {
        self.writers.push(writer);
    }

    /// The readers.
    pub fn readers(&self) -> impl Iterator<Item = &dyn FormatReader> {
        self.readers.iter().map(|r| &**r)
    }

    /// The writers.
    pub fn writers(&self) -> impl Iterator<Item = &dyn FormatWriter> {
        self.writers.iter().map(|w| &**w)
    }

    /// Every header any reader takes.
    pub fn supported(&self) -> Vec<String> {
        self.readers.iter().flat_map(|r| r.signatures()).collect()
    }

    /// The writer named `format` (case-insensitive).
    pub fn writer(&self, format: &str) -> Result<&dyn FormatWriter, WriteErrorKind> {
        self.writers.iter().map(|w| &**w).find(|w| w.name().eq_ignore_ascii_case(format)).ok_or_else(|| {
            WriteErrorKind::UnknownFormat {
                format: format.to_owned(),
                known: self.writers.iter().map(|w| w.name().to_owned()).collect(),
            }
        })
    }

    /// Opens a file (or a directory, for formats made of several files).
    pub fn open(&self, path: impl AsRef<Path>) -> Result<Loaded, ReadError> {
        self.open_with_progress(path, None)
    }

    /// Opens a file, reporting progress.
    pub fn open_with_progress(
        &self,
        path: impl AsRef<Path>,
        progress: Option<Progress<'_>>,
    ) -> Result<Loaded, ReadError> {
        let path = path.as_ref();
        let name = path.display().to_string();
        let mut ctx = ReadContext::new(name.clone(), self.limits);
        if let Some(p) = progress {
            ctx = ctx.with_progress(p);
        }
        if path.is_dir() {
            let reader = self.readers.iter().find(|r| r.probe_directory(path)).ok_or_else(|| {
                ctx.error(ReadErrorKind::UnknownFormat { found: "a directory".to_owned(), supported: self.supported() })
            })?;
            let map = reader.read_directory(path, &mut ctx)?;
            return Ok(Loaded { map, warnings: ctx.warnings, reader: reader.name() });
        }
        // Checked on the path before opening: opening a FIFO blocks until a writer appears.
        let meta = std::fs::metadata(path).map_err(|e| ctx.error(e.into()))?;
        refuse_special(&meta, &ctx)?;
        let file = File::open(path).map_err(|e| ctx.error(e.into()))?;
        // Checked again on what was opened, in case the path changed in between.
        let meta = file.metadata().map_err(|e| ctx.error(e.into()))?;
        refuse_special(&meta, &ctx)?;
        ctx.input_len = Some(meta.len());
        // A file that grows while it is read is read only up to the length it had at open, the
        // length the readers checked the header against.
        self.read_from(BufReader::with_capacity(1 << 20, file.take(meta.len())), ctx)
    }

    /// Reads a file from any byte stream; `name` is used in messages.
    pub fn read(&self, input: impl Read, name: &str) -> Result<Loaded, ReadError> {
        self.read_from(BufReader::with_capacity(1 << 20, input), ReadContext::new(name, self.limits))
    }

    /// Reads a file held in memory (the web viewer's path); `name` is used in messages.
    pub fn read_bytes(&self, bytes: &[u8], name: &str) -> Result<Loaded, ReadError> {
        let ctx = ReadContext::new(name, self.limits).with_input_len(bytes.len() as u64);
        self.read_from(Cursor::new(bytes), ctx)
    }

    /// Reads from a buffered stream with a prepared context.
    pub fn read_from(&self, mut input: impl BufRead, mut ctx: ReadContext<'_>) -> Result<Loaded, ReadError> {
        let mut head = Vec::with_capacity(PROBE_LEN);
        (&mut input).take(PROBE_LEN as u64).read_to_end(&mut head).map_err(|e| ctx.error(e.into()))?;
        let reader = self.readers.iter().find(|r| r.probe(&head)).ok_or_else(|| {
            ctx.error(ReadErrorKind::UnknownFormat { found: describe_head(&head), supported: self.supported() })
        })?;
        // Chain of two BufReads is itself buffered: no second buffer, no extra copy of the body.
        let mut whole = Cursor::new(head).chain(input);
        let map = reader.read(&mut whole, &mut ctx)?;
        Ok(Loaded { map, warnings: ctx.warnings, reader: reader.name() })
    }

    /// Writes `map` to `path` in `format` (a writer name, see [`Registry::writers`]).
    pub fn save(
        &self,
        map: &ReflectanceMap,
        path: impl AsRef<Path>,
        format: &str,
        options: &WriteOptions,
    ) -> Result<(), WriteError> {
        let path = path.as_ref();
        let file = path.display().to_string();
        let writer = self.writer(format).map_err(|k| WriteError::new(file.clone(), k))?;
        writer.save(map, path, options).map_err(|k| WriteError::new(file, k))
    }
}

/// Refuses what is not a regular file or a directory: a FIFO or socket would block or never
/// end, a device such as /dev/zero has no end.
fn refuse_special(meta: &std::fs::Metadata, ctx: &ReadContext<'_>) -> Result<(), ReadError> {
    if meta.is_file() || meta.is_dir() {
        return Ok(());
    }
    let ty = meta.file_type();
    #[cfg(unix)]
    let what = {
        use std::os::unix::fs::FileTypeExt;
        if ty.is_fifo() {
            "a FIFO (named pipe)"
        } else if ty.is_socket() {
            "a socket"
        } else if ty.is_char_device() || ty.is_block_device() {
            "a device"
        } else {
            "not a regular file"
        }
    };
    #[cfg(not(unix))]
    let what = if ty.is_symlink() { "a link" } else { "not a regular file" };
    Err(ctx.error(ReadErrorKind::NotAFile { what: what.to_owned() }))
}

/// The first line of a file, quoted, or "empty file" / "binary data".
fn describe_head(head: &[u8]) -> String {
    if head.is_empty() {
        return "nothing: the file is empty".to_owned();
    }
    let text_line = |line: &[u8]| {
        let line = &line[..line.len().min(40)];
        std::str::from_utf8(line)
            .ok()
            .filter(|s| s.chars().all(|c| !c.is_control() || c == '\r'))
            .map(|s| format!("\"{}\"", s.trim_end()))
    };
    let mut lines = head.split(|&b| b == b'\n');
    match text_line(lines.next().unwrap_or_default()) {
        // A PTM's format is on its second line, and that is the line worth showing.
        Some(first) if first.starts_with("\"PTM_") => match lines.next().and_then(text_line) {
            Some(second) => format!("{first} then {second}"),
            None => first,
        },
        Some(first) => first,
        None => format!("binary bytes {:02x?}", &head[..head.len().min(8)]),
    }
}

/// Opens a file with the built-in readers and default limits.
pub fn open(path: impl AsRef<Path>) -> Result<Loaded, ReadError> {
    Registry::with_builtins().open(path)
}

/// Reads a file from a byte stream with the built-in readers; `name` is used in messages.
pub fn read(input: impl Read, name: &str) -> Result<Loaded, ReadError> {
    Registry::with_builtins().read(input, name)
}
