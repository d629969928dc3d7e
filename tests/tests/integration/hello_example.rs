//! The README's "hello world" (`tests/examples/hello.rs`) builds, runs, and writes the same
//! image as `ptm render` with the same light.

use std::process::Command;

use ptm_tests::{fixture, run_ptm, target_dir};

#[test]
fn hello_example_relights_a_ptm_into_a_png() {
    let release = target_dir().file_name().is_some_and(|n| n == "release");
    let mut build = Command::new(env!("CARGO"));
    build.args(["build", "--quiet", "-p", "ptm-tests", "--example", "hello"]);
    if release {
        build.arg("--release");
    }
    assert!(build.status().expect("run cargo build").success(), "cargo build --example hello failed");
    let example = target_dir().join("examples").join(format!("hello{}", std::env::consts::EXE_SUFFIX));

    let dir = tempfile::tempdir().unwrap();
    let input = fixture("encoded-8x5/LRGB.ptm");
    let hello_png = dir.path().join("hello.png");
    let output = Command::new(&example).arg(&input).arg(&hello_png).output().expect("run the example");
    assert!(output.status.success(), "{}", String::from_utf8_lossy(&output.stderr));
    assert!(String::from_utf8_lossy(&output.stdout).contains("8 × 5 relit"));

    let render_png = dir.path().join("render.png");
    let rendered = run_ptm([
        "render".as_ref(),
        input.as_os_str(),
        "--light".as_ref(),
        "0.5,0.5".as_ref(),
        "-o".as_ref(),
        render_png.as_os_str(),
    ]);
    assert!(rendered.status.success(), "{}", String::from_utf8_lossy(&rendered.stderr));
    let (a, b) = (image::open(&hello_png).unwrap().to_rgba8(), image::open(&render_png).unwrap().to_rgba8());
    assert_eq!(a.as_raw(), b.as_raw());
}
