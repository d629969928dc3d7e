//! Writes that never leave a damaged file: the one place where ptm creates output files.
//!
//! [`write_atomically`] (or [`AtomicFile`] directly) writes to a temporary file beside the
//! target, flushes and fsyncs it, then renames it over the target and fsyncs the directory. A
//! failure at any point (an error, a panic, the process killed) leaves the target exactly as it
//! was; only a temporary named `.NAME.PID.N.tmp` may remain after a `kill -9`, never a truncated
//! NAME. [`replace_directory`] does the same for formats made of several files: the new
//! directory is built beside the old one and swapped in whole.
//!
//! Targets that are not regular files (`/dev/null`, `/dev/stdout`, a FIFO) cannot be replaced
//! by a rename and hold nothing to lose, so they are written in place.

use std::fs::{self, File, OpenOptions};
use std::io::{self, BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// A file being written that replaces its target only when [`AtomicFile::commit`] succeeds.
/// Dropped without a commit, it removes its temporary and leaves the target untouched.
#[derive(Debug)]
pub struct AtomicFile {
    target: PathBuf,
    out: BufWriter<File>,
    /// The temporary beside the target; `None` when the target is written in place.
    temp: Option<PathBuf>,
}

impl AtomicFile {
    /// Starts writing `path`. A symbolic link is followed, so the file it points to is replaced
    /// and the link stays; an existing file's permissions are kept.
    pub fn create(path: impl AsRef<Path>) -> io::Result<Self> {
        let target = resolve(path.as_ref());
        let existing = fs::metadata(&target).ok();
        match &existing {
            Some(meta) if meta.is_dir() => {
                return Err(io::Error::new(io::ErrorKind::IsADirectory, "is a directory, not a file"));
            }
            Some(meta) if !meta.is_file() => {
                let out = BufWriter::new(OpenOptions::new().write(true).open(&target)?);
                return Ok(Self { target, out, temp: None });
            }
            _ => {}
        }
        let (temp, file) = create_beside(&target, "tmp", |p| OpenOptions::new().write(true).create_new(true).open(p))?;
        let permissions = existing.map(|meta| meta.permissions());
        let this = Self { target, out: BufWriter::with_capacity(1 << 20, file), temp: Some(temp.clone()) };
        // On failure `this` is dropped, which removes the temporary.
        if let Some(permissions) = permissions {
            fs::set_permissions(&temp, permissions)?;
        }
        Ok(this)
    }

    /// The file that a commit replaces (the target of a link, when the path was one).
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Flushes, fsyncs and renames the temporary over the target, then fsyncs the directory so
    /// that the rename itself survives a crash.
    pub fn commit(mut self) -> io::Result<()> {
        self.out.flush()?;
        let Some(temp) = self.temp.take() else {
            return Ok(());
        };
        // From here on a failure must still remove the temporary: hold it until the rename.
        let pending = Pending(Some(temp));
        self.out.get_ref().sync_all()?;
        let temp = pending.path();
        fs::rename(temp, &self.target)?;
        pending.keep();
        sync_parent(&self.target);
        Ok(())
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.out.write(buf)
    }

    fn write_all(&mut self, buf: &[u8]) -> io::Result<()> {
        self.out.write_all(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.out.flush()
    }
}

/// Encoders that go back to patch a header (TIFF, some PNG writers) need to seek.
impl Seek for AtomicFile {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.out.seek(pos)
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if let Some(temp) = self.temp.take() {
            drop(Pending(Some(temp)));
        }
    }
}

/// A temporary path removed on drop unless kept.
struct Pending(Option<PathBuf>);

impl Pending {
    fn path(&self) -> &Path {
        self.0.as_deref().unwrap_or(Path::new(""))
    }

    fn keep(mut self) {
        self.0 = None;
    }
}

impl Drop for Pending {
    fn drop(&mut self) {
        if let Some(p) = self.0.take() {
            let _ = if p.is_dir() { fs::remove_dir_all(&p) } else { fs::remove_file(&p) };
        }
    }
}

/// Writes `path` through `write`, atomically: the target is replaced only if `write` returns
/// `Ok` and the data reached the disk; otherwise it is left as it was and the error returned.
///
/// ```
/// # let dir = tempfile::tempdir().unwrap();
/// # let path = dir.path().join("out.txt");
/// use std::io::Write;
/// ptm_io::atomic::write_atomically(&path, |out| -> std::io::Result<()> { out.write_all(b"hello") }).unwrap();
/// assert_eq!(std::fs::read(&path).unwrap(), b"hello");
/// ```
pub fn write_atomically<T, E: From<io::Error>>(
    path: impl AsRef<Path>,
    write: impl FnOnce(&mut AtomicFile) -> Result<T, E>,
) -> Result<T, E> {
    let mut file = AtomicFile::create(path)?;
    let value = write(&mut file)?;
    file.commit()?;
    Ok(value)
}

/// Builds the directory `path` anew through `fill` (given an empty directory beside `path`) and
/// swaps it in whole: the old directory is removed only after the new one is in place, so a
/// failure in `fill` or a crash never leaves a mix of old and new files.
///
/// An existing directory is replaced only if it is empty or holds `marker` (e.g. `info.json`),
/// so that a mistyped OUT such as a home directory is refused rather than removed. The two
/// renames of the swap are not one atomic step: a crash between them leaves the old directory
/// as `.NAME.PID.N.old` beside the new one, never a damaged one.
pub fn replace_directory<T, E: From<io::Error>>(
    path: impl AsRef<Path>,
    marker: &str,
    fill: impl FnOnce(&Path) -> Result<T, E>,
) -> Result<T, E> {
    let target = resolve(path.as_ref());
    let existing = match fs::metadata(&target) {
        Ok(meta) if !meta.is_dir() => {
            return Err(
                io::Error::new(io::ErrorKind::AlreadyExists, "exists and is not a directory; not replaced").into()
            );
        }
        Ok(_) => {
            let empty = fs::read_dir(&target)?.next().is_none();
            if !empty && !target.join(marker).exists() {
                let problem = format!("is a directory without {marker}, so not one this writer made; not replaced");
                return Err(io::Error::new(io::ErrorKind::AlreadyExists, problem).into());
            }
            true
        }
        Err(_) => false,
    };
    let (new, ()) = create_beside(&target, "new", |p| fs::create_dir(p))?;
    let pending_new = Pending(Some(new));
    let value = fill(pending_new.path())?;
    sync_tree(pending_new.path())?;
    if existing {
        let (old, ()) = create_beside(&target, "old", |p| fs::rename(&target, p))?;
        if let Err(e) = fs::rename(pending_new.path(), &target) {
            let _ = fs::rename(&old, &target);
            return Err(e.into());
        }
        pending_new.keep();
        sync_parent(&target);
        let _ = fs::remove_dir_all(&old);
    } else {
        fs::rename(pending_new.path(), &target)?;
        pending_new.keep();
        sync_parent(&target);
    }
    Ok(value)
}

/// The path a write replaces: the target of a symbolic link, else the path itself.
fn resolve(path: &Path) -> PathBuf {
    match fs::symlink_metadata(path) {
        Ok(meta) if meta.file_type().is_symlink() => fs::canonicalize(path).unwrap_or_else(|_| path.to_owned()),
        _ => path.to_owned(),
    }
}

/// Creates `.NAME.PID.N.SUFFIX` beside `target` with `make`, retrying on a name that exists.
fn create_beside<T>(target: &Path, suffix: &str, make: impl Fn(&Path) -> io::Result<T>) -> io::Result<(PathBuf, T)> {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let name = target.file_name().ok_or_else(|| io::Error::new(io::ErrorKind::InvalidInput, "has no file name"))?;
    let dir = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    loop {
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut temp_name = std::ffi::OsString::from(".");
        temp_name.push(name);
        temp_name.push(format!(".{}.{n}.{suffix}", std::process::id()));
        let temp = dir.join(temp_name);
        match make(&temp) {
            Ok(value) => return Ok((temp, value)),
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists && n < 1 << 20 => continue,
            Err(e) => return Err(e),
        }
    }
}

/// Fsyncs every regular file directly in `dir`, then `dir` itself.
fn sync_tree(dir: &Path) -> io::Result<()> {
    for entry in fs::read_dir(dir)? {
        let entry = entry?;
        if entry.file_type()?.is_file() {
            File::open(entry.path())?.sync_all()?;
        }
    }
    sync_dir(dir);
    Ok(())
}

fn sync_parent(path: &Path) {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => sync_dir(p),
        _ => sync_dir(Path::new(".")),
    }
}

/// Fsyncs a directory so that renames in it are durable. Best effort: some file systems refuse
/// it, and the data itself is already synced by then.
fn sync_dir(dir: &Path) {
    #[cfg(unix)]
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    #[cfg(not(unix))]
    let _ = dir;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A writer that accepts `budget` bytes, then fails.
    fn fail_after(out: &mut AtomicFile, budget: usize, total: usize) -> io::Result<()> {
        let chunk = [b'n'; 1000];
        let mut written = 0;
        while written < total {
            if written >= budget {
                return Err(io::Error::other("disk full (simulated)"));
            }
            out.write_all(&chunk)?;
            written += chunk.len();
        }
        Ok(())
    }

    fn leftovers(dir: &Path) -> Vec<String> {
        let mut names: Vec<_> =
            fs::read_dir(dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
        names.sort();
        names
    }

    #[test]
    fn a_failing_write_leaves_the_old_file_and_no_temporary() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.ptm");
        fs::write(&path, b"the only copy").unwrap();
        let err = write_atomically(&path, |out| fail_after(out, 5000, 100_000)).unwrap_err();
        assert_eq!(err.to_string(), "disk full (simulated)");
        assert_eq!(fs::read(&path).unwrap(), b"the only copy");
        assert_eq!(leftovers(dir.path()), ["out.ptm"]);
    }

    #[test]
    fn a_successful_write_replaces_and_keeps_permissions() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.ptm");
        fs::write(&path, b"old").unwrap();
        let mut perms = fs::metadata(&path).unwrap().permissions();
        perms.set_readonly(true);
        fs::set_permissions(&path, perms.clone()).unwrap();
        write_atomically(&path, |out| fail_after(out, usize::MAX, 3000)).unwrap();
        assert_eq!(fs::read(&path).unwrap(), vec![b'n'; 3000]);
        assert_eq!(fs::metadata(&path).unwrap().permissions(), perms);
        assert_eq!(leftovers(dir.path()), ["out.ptm"]);
    }

    #[test]
    fn a_drop_without_commit_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("new.png");
        let mut file = AtomicFile::create(&path).unwrap();
        file.write_all(b"half").unwrap();
        drop(file);
        assert!(leftovers(dir.path()).is_empty());
    }

    #[test]
    fn a_panic_mid_write_leaves_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.ptm");
        fs::write(&path, b"old").unwrap();
        let caught = std::panic::catch_unwind(|| {
            write_atomically(&path, |out| -> io::Result<()> {
                out.write_all(b"partial")?;
                panic!("encoder bug");
            })
        });
        assert!(caught.is_err());
        assert_eq!(fs::read(&path).unwrap(), b"old");
        assert_eq!(leftovers(dir.path()), ["out.ptm"]);
    }

    #[cfg(unix)]
    #[test]
    fn a_link_is_written_through_and_stays_a_link() {
        let dir = tempfile::tempdir().unwrap();
        let real = dir.path().join("real.ptm");
        let link = dir.path().join("link.ptm");
        fs::write(&real, b"old").unwrap();
        std::os::unix::fs::symlink(&real, &link).unwrap();
        write_atomically(&link, |out| out.write_all(b"new")).unwrap();
        assert!(fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
        assert_eq!(fs::read(&real).unwrap(), b"new");
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn devices_are_written_in_place_and_a_full_one_is_an_error() {
        write_atomically("/dev/null", |out| out.write_all(b"discarded")).unwrap();
        let err = write_atomically("/dev/full", |out| out.write_all(&[0; 1 << 21])).unwrap_err();
        assert_eq!(err.raw_os_error(), Some(28), "ENOSPC, got {err}");
    }

    #[test]
    fn a_directory_target_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let err = write_atomically(dir.path(), |out| out.write_all(b"x")).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::IsADirectory);
    }

    fn fill<'a>(files: &'a [(&'a str, &'a str)]) -> impl FnOnce(&Path) -> io::Result<()> + 'a {
        move |dir| {
            for (name, text) in files {
                fs::write(dir.join(name), text)?;
            }
            Ok(())
        }
    }

    #[test]
    fn a_directory_is_swapped_in_whole() {
        let parent = tempfile::tempdir().unwrap();
        let out = parent.path().join("map");
        replace_directory(&out, "info.json", fill(&[("info.json", "1"), ("plane_0.jpg", "a"), ("plane_1.jpg", "b")]))
            .unwrap();
        replace_directory(&out, "info.json", fill(&[("info.json", "2"), ("plane_0.jpg", "c")])).unwrap();
        assert_eq!(leftovers(&out), ["info.json", "plane_0.jpg"], "no old plane survives");
        assert_eq!(fs::read_to_string(out.join("info.json")).unwrap(), "2");
        assert_eq!(leftovers(parent.path()), ["map"]);
    }

    #[test]
    fn a_failed_fill_leaves_the_old_directory() {
        let parent = tempfile::tempdir().unwrap();
        let out = parent.path().join("map");
        replace_directory(&out, "info.json", fill(&[("info.json", "1"), ("plane_0.jpg", "a")])).unwrap();
        let err = replace_directory(&out, "info.json", |dir| -> io::Result<()> {
            fs::write(dir.join("plane_0.jpg"), "half")?;
            Err(io::Error::other("encoder failed"))
        })
        .unwrap_err();
        assert_eq!(err.to_string(), "encoder failed");
        assert_eq!(fs::read_to_string(out.join("plane_0.jpg")).unwrap(), "a");
        assert_eq!(leftovers(parent.path()), ["map"]);
    }

    #[test]
    fn a_foreign_directory_or_a_file_is_not_replaced() {
        let parent = tempfile::tempdir().unwrap();
        let home = parent.path().join("home");
        fs::create_dir(&home).unwrap();
        fs::write(home.join("thesis.tex"), "years of work").unwrap();
        let err = replace_directory(&home, "info.json", fill(&[("info.json", "1")])).unwrap_err();
        assert!(err.to_string().contains("without info.json"), "{err}");
        assert_eq!(leftovers(&home), ["thesis.tex"]);
        let file = parent.path().join("file");
        fs::write(&file, "x").unwrap();
        assert!(replace_directory(&file, "info.json", fill(&[])).is_err());
        assert_eq!(fs::read_to_string(&file).unwrap(), "x");
        assert_eq!(leftovers(parent.path()), ["file", "home"]);
    }
}
