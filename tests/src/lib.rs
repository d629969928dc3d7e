//! Helpers shared by the integration tests: where the fixtures are, how to run the `ptm`
//! binary, and small comparisons.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The fixture directory (`tests/fixtures`), holding copies of real files with their
/// PROVENANCE.md.
pub fn fixtures() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures")
}

/// A fixture file by relative path, e.g. `encoded-8x5/LRGB.ptm`.
pub fn fixture(relative: &str) -> PathBuf {
    fixtures().join(relative)
}

/// Every `.ptm` fixture.
pub fn ptm_fixtures() -> Vec<PathBuf> {
    let mut out = Vec::new();
    for dir in ["encoded-8x5", "ptmfitter-8x5"] {
        for entry in std::fs::read_dir(fixtures().join(dir)).expect("fixture directory") {
            let path = entry.expect("fixture entry").path();
            if path.extension().is_some_and(|e| e == "ptm") {
                out.push(path);
            }
        }
    }
    out.sort();
    out
}

/// The workspace's target directory (where cargo put this test binary).
pub fn target_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("test binary path");
    // target/<profile>/deps/integration-… → target/<profile>
    exe.parent().and_then(Path::parent).expect("target profile directory").to_path_buf()
}

/// Builds (once per test process) and returns the path of the `ptm` binary of this profile.
/// `scripts/test.sh` has just built every target and names the binary in `PTM_TEST_BINARY`,
/// because `cargo build -p ptm-cli` alone resolves other features and would build it again.
pub fn ptm_binary() -> PathBuf {
    static BUILT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BUILT
        .get_or_init(|| {
            if let Some(prebuilt) = std::env::var_os("PTM_TEST_BINARY").map(PathBuf::from)
                && prebuilt.is_file()
            {
                return prebuilt;
            }
            let profile_dir = target_dir();
            let release = profile_dir.file_name().is_some_and(|n| n == "release");
            let mut cmd = Command::new(env!("CARGO"));
            cmd.args(["build", "--quiet", "-p", "ptm-cli", "--bin", "ptm"]);
            if release {
                cmd.arg("--release");
            }
            let status = cmd.status().expect("run cargo build for the ptm binary");
            assert!(status.success(), "cargo build -p ptm-cli failed");
            profile_dir.join(format!("ptm{}", std::env::consts::EXE_SUFFIX))
        })
        .clone()
}

/// Runs `ptm ARGS…` and returns its output.
pub fn run_ptm<I, S>(args: I) -> Output
where
    I: IntoIterator<Item = S>,
    S: AsRef<std::ffi::OsStr>,
{
    Command::new(ptm_binary()).args(args).output().expect("run the ptm binary")
}

/// The largest absolute difference between two byte buffers of equal length.
pub fn max_abs_diff(a: &[u8], b: &[u8]) -> u8 {
    assert_eq!(a.len(), b.len(), "buffers of different lengths");
    a.iter().zip(b).map(|(x, y)| x.abs_diff(*y)).max().unwrap_or(0)
}
