//! The README's "hello world" (`tests/examples/hello.rs`) builds, runs, and writes the same
//! image as `ptm render` with the same light.

use std::process::Command;

use ptm_tests::{fixture, run_ptm, workspace_artifact};

#[test]
fn hello_example_relights_a_ptm_into_a_png() {
    let example =
        workspace_artifact(&["--example", "hello"], &format!("examples/hello{}", std::env::consts::EXE_SUFFIX));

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
