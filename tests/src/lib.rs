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

/// The profile directory of the workspace's target directory (`target/debug` or
/// `target/release`, the profile this test binary was built in), where cargo puts binaries,
/// examples and libraries. Asked of `cargo metadata` once, because the test binary itself may
/// live elsewhere (a `build-dir` apart from the target directory).
pub fn target_dir() -> PathBuf {
    static DIR: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    DIR.get_or_init(|| {
        let exe = std::env::current_exe().expect("test binary path");
        // <build dir>/<profile>/deps/integration-… → <profile>
        let profile = exe.parent().and_then(Path::parent).and_then(Path::file_name).expect("profile directory");
        let output = Command::new(env!("CARGO"))
            .args(["metadata", "--format-version", "1", "--no-deps"])
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .expect("run cargo metadata");
        assert!(output.status.success(), "cargo metadata: {}", String::from_utf8_lossy(&output.stderr));
        let metadata: serde_json::Value = serde_json::from_slice(&output.stdout).expect("cargo metadata's JSON");
        let target = metadata["target_directory"].as_str().expect("cargo metadata names the target directory");
        Path::new(target).join(profile)
    })
    .clone()
}

/// Whether this test binary was built in the release profile.
fn release() -> bool {
    target_dir().file_name().is_some_and(|n| n == "release")
}

/// Builds `target` (cargo's target selection, e.g. `["--bin", "ptm"]`) once per test process
/// with the whole workspace's features (as `scripts/test.sh` built it, so that nothing compiles
/// again: `-p PACKAGE` alone resolves other features and rebuilds the dependencies) in this
/// test's profile, and returns `target_dir()/relative`.
pub fn workspace_artifact(target: &[&str], relative: &str) -> PathBuf {
    let mut cmd = Command::new(env!("CARGO"));
    cmd.args(["build", "--quiet", "--workspace"]).args(target);
    if release() {
        cmd.arg("--release");
    }
    let status = cmd.status().expect("run cargo build");
    assert!(status.success(), "cargo build {target:?} failed");
    target_dir().join(relative)
}

/// Builds (once per test process) and returns the path of the `ptm` binary of this profile.
/// `scripts/test.sh` has just built every binary and names it in `PTM_TEST_BINARY`.
pub fn ptm_binary() -> PathBuf {
    static BUILT: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    BUILT
        .get_or_init(|| {
            if let Some(prebuilt) = std::env::var_os("PTM_TEST_BINARY").map(PathBuf::from)
                && prebuilt.is_file()
            {
                return prebuilt;
            }
            workspace_artifact(&["--bin", "ptm"], &format!("ptm{}", std::env::consts::EXE_SUFFIX))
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

/// Renders the whole of `map` with the built-in effect `name` at `light`, through the same
/// [`ptm_transforms::Renderer`] the command line and the viewer use.
pub fn render_builtin(
    name: &str,
    map: &std::sync::Arc<ptm_core::ReflectanceMap>,
    params: &ptm_transforms::Params,
    light: ptm_core::Light,
) -> Vec<u8> {
    let registry = ptm_transforms::EffectRegistry::with_builtins();
    let effect = registry.lookup(name).expect("effect").clone();
    let renderer = ptm_transforms::Renderer::new(effect, std::sync::Arc::clone(map), params).expect("renderer");
    renderer.render(&ptm_transforms::Frame { light, region: ptm_transforms::Region::full(map) }).expect("render")
}

/// Parameters from name/value pairs.
pub fn params_with(pairs: &[(&str, ptm_transforms::ParamValue)]) -> ptm_transforms::Params {
    let mut params = ptm_transforms::Params::default();
    for (name, value) in pairs {
        params.set(*name, value.clone());
    }
    params
}
