//! Refusing to write over an input: every command that writes OUT compares it with every file
//! it reads, after resolving links (device and inode on Unix), before doing any work.
//!
//! The check is a refusal, not a prompt: `ptm render X.ptm -o X.ptm` would replace the only
//! copy of a map with a PNG. The one deliberate exception is a command that reads its whole
//! input before the atomic write (`ptm convert IN IN`), which simply does not list IN here.

use std::fs;
use std::path::Path;

use thiserror::Error;

/// OUT names a file the command reads.
#[derive(Debug, Error)]
#[error("{output}: refusing to write over the input {input}{via}; choose another output file")]
pub struct OverwriteError {
    /// The output as given.
    pub output: String,
    /// The input it is, as given.
    pub input: String,
    /// How they are the same, when not by name (", the same file through a link").
    via: String,
}

/// Whether `a` and `b` are the same file after following links (same device and inode on
/// Unix; the same canonical path elsewhere). A path that does not exist is no file.
pub fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (fs::metadata(a), fs::metadata(b)) {
            (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    match (fs::canonicalize(a), fs::canonicalize(b)) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// Refuses when `output` is one of `inputs` or, for an input that is a directory (a Relight
/// map), one of the files directly in it. Call it before reading, so that no work is wasted.
pub fn refuse_overwrite<P: AsRef<Path>>(output: &Path, inputs: &[P]) -> Result<(), OverwriteError> {
    let refuse = |input: &Path| {
        let via = if output == input { "" } else { ", the same file through a link or another name" };
        Err(OverwriteError {
            output: output.display().to_string(),
            input: input.display().to_string(),
            via: via.to_owned(),
        })
    };
    for input in inputs {
        let input = input.as_ref();
        if same_file(output, input) {
            return refuse(input);
        }
        if input.is_dir() {
            for entry in fs::read_dir(input).into_iter().flatten().flatten() {
                if same_file(output, &entry.path()) {
                    return refuse(&entry.path());
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_same_name_a_link_and_a_hard_link_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("coin.ptm");
        fs::write(&input, b"map").unwrap();
        let err = refuse_overwrite(&input, &[&input]).unwrap_err().to_string();
        assert!(
            err.contains("coin.ptm: refusing to write over the input") && err.ends_with("another output file"),
            "{err}"
        );
        let hard = dir.path().join("hard.ptm");
        fs::hard_link(&input, &hard).unwrap();
        let err = refuse_overwrite(&hard, &[&input]).unwrap_err().to_string();
        assert!(err.contains("hard.ptm") && err.contains("coin.ptm") && err.contains("through a link"), "{err}");
        #[cfg(unix)]
        {
            let soft = dir.path().join("soft.png");
            std::os::unix::fs::symlink(&input, &soft).unwrap();
            assert!(refuse_overwrite(&soft, &[&input]).is_err());
        }
    }

    #[test]
    fn other_and_new_files_pass() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("coin.ptm");
        let other = dir.path().join("other.ptm");
        fs::write(&input, b"map").unwrap();
        fs::write(&other, b"map").unwrap();
        refuse_overwrite(&other, &[&input]).unwrap();
        refuse_overwrite(&dir.path().join("new.png"), &[&input]).unwrap();
    }

    #[test]
    fn a_file_inside_an_input_directory_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        fs::write(dir.path().join("plane_0.jpg"), b"jpeg").unwrap();
        assert!(refuse_overwrite(&dir.path().join("plane_0.jpg"), &[dir.path()]).is_err());
        refuse_overwrite(&dir.path().join("render.png"), &[dir.path()]).unwrap();
    }
}
