//! Hot reload in a running viewer, measured: a real plugin library is loaded, its file is
//! replaced by another build of the same plugin, and the next frame the viewer shows is the
//! new build's, without a restart. Prints the time from the file's last write to that frame.
//! (The watcher itself is tested in the integration tests' plugins module.)
#![cfg(feature = "plugins")]

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use egui::Color32;
use egui_kittest::Harness;
use ptm_viewer::{Command, ViewerApp, ViewerOptions};

/// Builds the fixture plugin `ptm-fixture-reload-variant` in the colour `variant` (the
/// library takes it from the environment when it is compiled) and copies the library to `dir`;
/// returns the copy.
fn build_variant(variant: &str, dir: &Path) -> PathBuf {
    // target/<profile>/deps/plugin_reload-… → <profile>
    let exe = std::env::current_exe().unwrap();
    let release = exe.parent().and_then(Path::parent).is_some_and(|p| p.ends_with("release"));
    let mut cargo = std::process::Command::new(env!("CARGO"));
    cargo.args(["build", "--quiet", "--message-format=json", "-p", "ptm-fixture-reload-variant"]);
    cargo.env("PTM_FIXTURE_VARIANT", variant).stderr(std::process::Stdio::inherit());
    if release {
        cargo.arg("--release");
    }
    let output = cargo.output().unwrap();
    assert!(output.status.success(), "cargo build of the {variant} variant failed");
    // Where cargo put the library: the first file of the artifact message (the test binary
    // may live in a separate build directory, so it is not found from this executable's path).
    let stdout = String::from_utf8_lossy(&output.stdout);
    let built = stdout
        .lines()
        .filter(|l| l.contains(r#""reason":"compiler-artifact""#) && l.contains("ptm_fixture_reload_variant"))
        .find_map(|l| l.split(r#""filenames":[""#).nth(1)?.split('"').next().map(PathBuf::from))
        .expect("cargo reported the library");
    let copy = dir.join(format!("{variant}{}", std::env::consts::DLL_SUFFIX));
    std::fs::copy(built, &copy).unwrap();
    copy
}

/// The colour of the first pixel the viewer shows.
fn shown(h: &Harness<'static, ViewerApp>) -> Option<Color32> {
    h.state().shown_image().map(|(image, _)| image.pixels[0])
}

/// Steps the viewer until `done` holds for what it shows, or panics after a minute.
fn step_until(h: &mut Harness<'static, ViewerApp>, done: impl Fn(Option<Color32>) -> bool) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while !done(shown(h)) {
        assert!(Instant::now() < deadline, "the viewer never showed the expected frame: {:?}", shown(h));
        h.run_steps(1);
        h.state_mut().wait_for_render();
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn a_rebuilt_plugin_shows_in_the_running_viewer_without_a_restart() {
    let dir = tempfile::tempdir().unwrap();
    let red = build_variant("red", dir.path());
    let blue = std::fs::read(build_variant("blue", dir.path())).unwrap();
    let (red_colour, blue_colour) = (Color32::from_rgb(230, 20, 20), Color32::from_rgb(20, 20, 230));
    let library = dir.path().join(format!("{}variant{}", std::env::consts::DLL_PREFIX, std::env::consts::DLL_SUFFIX));
    std::fs::copy(&red, &library).unwrap();

    let options = ViewerOptions { sample_size: Some(64), hide_frame_time: true, ..ViewerOptions::default() };
    let mut h =
        Harness::builder().with_size([900.0, 600.0]).build_eframe(move |cc| ViewerApp::new(&cc.egui_ctx, options));
    h.state_mut().load_plugin(&library);
    h.state_mut().handle(Command::SetEffect("fixture-variant".into()));
    step_until(&mut h, |c| c == Some(red_colour));

    // The build finishes as cargo finishes one: the new library is written beside the old one
    // and takes its name (never written into the loaded file, which the process maps).
    let staged = dir.path().join("staged.tmp");
    std::fs::write(&staged, &blue).unwrap();
    std::fs::rename(&staged, &library).unwrap();
    let written = Instant::now();
    step_until(&mut h, |c| c == Some(blue_colour));
    let elapsed = written.elapsed();
    println!("edit → see: {:.0} ms from the library's last write to the new frame", elapsed.as_secs_f64() * 1e3);
    assert_eq!(h.state().effect_name(), "fixture-variant", "the same effect, swapped in place");
    assert!(
        h.state().notices().iter().any(|n| !n.error && n.text.contains("reloaded fixture-variant")),
        "the viewer says it reloaded"
    );
}
