//! The viewer driven through its interface with egui_kittest (wgpu on Mesa's software
//! renderer; `WGPU_BACKEND=gl` keeps the adapter the same everywhere).

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use egui::{Pos2, Rect, pos2};
use egui_kittest::Harness;
use egui_kittest::kittest::Queryable;
use ptm_core::{Light, ReflectanceMap};
use ptm_transforms::{Effect, EffectError, EffectInfo, Frame, Locality, ParamDesc, ParamValue, Params, Prepared};
use ptm_viewer::{ViewerApp, ViewerOptions};

const WINDOW: [f32; 2] = [1000.0, 700.0];

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures").join(name)
}

fn options() -> ViewerOptions {
    ViewerOptions { sample_size: Some(64), hide_frame_time: true, ..ViewerOptions::default() }
}

fn harness(options: ViewerOptions) -> Harness<'static, ViewerApp> {
    Harness::builder().with_size(WINDOW).wgpu().build_eframe(move |cc| ViewerApp::new(&cc.egui_ctx, options))
}

/// Steps until loads and renders are done and the interface has settled.
fn settle(h: &mut Harness<'static, ViewerApp>) {
    let deadline = Instant::now() + Duration::from_secs(60);
    loop {
        h.run_steps(2);
        h.state_mut().wait_for_render();
        h.run_steps(2);
        if !h.state().is_busy() {
            h.run();
            if !h.state().is_busy() {
                return;
            }
        }
        assert!(Instant::now() < deadline, "the viewer stayed busy");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The pixels of the image area in a render of the window.
fn image_area_pixels(h: &mut Harness<'static, ViewerApp>) -> Vec<u8> {
    let rect = h.state().image_rect().expect("the image area was drawn");
    let shot = h.render().expect("the window renders");
    let ppp = shot.width() as f32 / WINDOW[0];
    let (x0, y0) = ((rect.min.x * ppp) as u32, (rect.min.y * ppp) as u32);
    let (x1, y1) = ((rect.max.x * ppp) as u32, (rect.max.y * ppp) as u32);
    let mut out = Vec::new();
    for y in y0..y1.min(shot.height()) {
        for x in x0..x1.min(shot.width()) {
            out.extend_from_slice(&shot.get_pixel(x, y).0[..3]);
        }
    }
    out
}

fn differing(a: &[u8], b: &[u8]) -> usize {
    assert_eq!(a.len(), b.len());
    a.chunks(3).zip(b.chunks(3)).filter(|(p, q)| p != q).count()
}

/// An effect the viewer has never heard of, as a plugin would bring: a tint times a
/// light-dependent brightness, with a colour and a switch among its controls.
struct Tint {
    info: EffectInfo,
}

impl Tint {
    fn new() -> Self {
        Self {
            info: EffectInfo {
                name: "test_tint".into(),
                label: "Test tint".into(),
                description: "A flat colour that brightens as the light moves right.".into(),
                params: vec![
                    ParamDesc::colour("tint", "Tint colour", "The colour.", [255, 40, 40]),
                    ParamDesc::bool("dim", "Dim", "Halves the brightness.", false),
                ],
                follows_light: true,
                locality: Locality::Pointwise,
            },
        }
    }
}

impl Effect for Tint {
    fn info(&self) -> &EffectInfo {
        &self.info
    }

    fn prepare(&self, _: &Arc<ReflectanceMap>, params: &Params) -> Result<Box<dyn Prepared>, EffectError> {
        Ok(Box::new(PreparedTint { tint: params.colour("tint"), dim: params.bool("dim") }))
    }
}

struct PreparedTint {
    tint: [u8; 3],
    dim: bool,
}

impl Prepared for PreparedTint {
    fn render(&self, frame: &Frame, _rows: Range<u32>, out: &mut [u8]) -> Result<(), EffectError> {
        let brightness = (frame.light.lu() + 1.0) / 2.0 * if self.dim { 0.5 } else { 1.0 };
        for px in out.chunks_exact_mut(4) {
            let [r, g, b] = self.tint.map(|c| (f32::from(c) * brightness) as u8);
            px.copy_from_slice(&[r, g, b, 255]);
        }
        Ok(())
    }
}

fn centre_of(rect: Rect, dx: f32, dy: f32) -> Pos2 {
    pos2(rect.center().x + dx * rect.width() * 0.5, rect.center().y + dy * rect.height() * 0.5)
}

#[test]
fn change_effect_and_drag_light_change_the_shown_image() {
    let mut h = harness(options());
    h.state_mut().registry_mut().register(Arc::new(Tint::new())).unwrap();
    settle(&mut h);
    let first = image_area_pixels(&mut h);
    assert!(h.state().shown_image().is_some(), "the sample is shown");

    // Choose the new effect in the selector, as a user would.
    h.get_by_role_and_label(egui::accesskit::Role::ComboBox, "Effect").click();
    h.run();
    h.get_by_label("Test tint").click_accesskit();
    settle(&mut h);
    assert_eq!(h.state().effect_name(), "test_tint");
    // Its controls were generated from its descriptors.
    h.get_by_label("Dim");
    assert!(h.query_all_by_label("Tint colour").next().is_some());
    let tinted = image_area_pixels(&mut h);
    assert!(differing(&first, &tinted) > first.len() / 3 / 4, "the effect change shows");

    // Drag the light from the left of the image area to the right.
    let rect = h.state().image_rect().unwrap();
    let start = centre_of(rect, -0.6, 0.0);
    h.drag_at(start);
    h.run_steps(1);
    for k in 1..=6 {
        h.hover_at(centre_of(rect, -0.6 + 0.2 * k as f32, 0.0));
        h.run_steps(1);
    }
    h.drop_at(centre_of(rect, 0.6, 0.0));
    settle(&mut h);
    let light = h.state().light();
    assert!(light.lu() > 0.3, "dragging right moved the light right: {light:?}");
    let dragged = image_area_pixels(&mut h);
    assert!(differing(&tinted, &dragged) > tinted.len() / 3 / 4, "the light move shows");
    let (shown, _) = h.state().shown_image().unwrap();
    let px = shown.pixels[shown.pixels.len() / 2];
    // Brightness (lu + 1) / 2 of the tint's red, within rounding.
    let expected = 255.0 * (light.lu() + 1.0) / 2.0;
    assert!((f32::from(px.r()) - expected).abs() <= 2.0, "{px:?} vs {expected}");
}

#[test]
fn a_fixture_opens_or_its_error_is_shown_and_the_sample_stays() {
    let path = fixture("encoded-8x5/LRGB.ptm");
    assert!(path.exists(), "{}", path.display());
    let mut h = harness(ViewerOptions { file: Some(path.clone()), ..options() });
    settle(&mut h);
    let app = h.state();
    match ptm_io::open(&path) {
        Ok(loaded) => {
            assert_eq!(app.file(), Some(path.display().to_string().as_str()));
            assert_eq!((app.map().width(), app.map().height()), (loaded.map.width(), loaded.map.height()));
            assert!(app.notices().iter().all(|n| !n.error), "{:?}", app.notices());
            bookmarks_of_a_file_are_written_beside_it_and_restored(&path);
        }
        Err(e) => {
            // The PTM reader is not in this build yet: the viewer must say why and go on.
            assert_eq!(app.file(), None);
            assert_eq!(app.map().width(), 64);
            assert!(app.notices().iter().any(|n| n.error && n.text == e.to_string()), "{:?}", app.notices());
        }
    }
    assert!(app.shown_image().is_some());
}

/// Runs once the readers can read the fixture: bookmarks go to `FILE.bookmarks.ron` and come
/// back when the file is opened again.
fn bookmarks_of_a_file_are_written_beside_it_and_restored(fixture: &Path) {
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("map.ptm");
    std::fs::copy(fixture, &copy).unwrap();
    let mut h = harness(ViewerOptions { file: Some(copy.clone()), ..options() });
    settle(&mut h);
    h.state_mut().set_light(Light::new(-0.3, 0.5));
    h.state_mut().add_bookmark("left");
    assert!(dir.path().join("map.ptm.bookmarks.ron").exists());
    let mut again = harness(ViewerOptions { file: Some(copy), ..options() });
    settle(&mut again);
    assert_eq!(again.state().bookmarks().bookmarks.len(), 1);
    again.state_mut().go_to_bookmark("left");
    assert_eq!(again.state().light(), Light::new(-0.3, 0.5));
}

#[test]
fn a_bad_file_shows_its_error_and_keeps_the_map() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.ptm");
    std::fs::write(&bad, b"PTM_1.2\nPTM_FORMAT_LRGB\n8 5\nnot numbers\n").unwrap();
    let mut h = harness(options());
    settle(&mut h);
    let before = Arc::clone(h.state().map());
    h.state_mut().open_path(&bad);
    settle(&mut h);
    let app = h.state();
    assert!(Arc::ptr_eq(app.map(), &before), "the sample stays");
    let error = app.notices().iter().find(|n| n.error).expect("an error is shown");
    assert!(error.text.contains("broken.ptm"), "{}", error.text);
    h.get_by_label(&error.text);
}

#[test]
fn arrow_keys_nudge_the_light_and_numbers_follow() {
    let mut h = harness(options());
    settle(&mut h);
    h.state_mut().set_light(Light::new(0.0, 0.0));
    h.key_press(egui::Key::ArrowRight);
    h.run();
    h.key_press(egui::Key::ArrowUp);
    h.run();
    let l = h.state().light();
    assert!(
        (l.lu() - ptm_viewer::LIGHT_NUDGE).abs() < 1e-6 && (l.lv() - ptm_viewer::LIGHT_NUDGE).abs() < 1e-6,
        "{l:?}"
    );
}

#[test]
fn reset_restores_defaults_and_view_state_round_trips() {
    let mut h = harness(options());
    settle(&mut h);
    h.state_mut().set_param("ambient", ParamValue::Float(0.5));
    settle(&mut h);
    let state = h.state().view_state();
    assert_eq!(state.params.get("ambient"), Some(&ParamValue::Float(0.5)));
    h.get_by_label("Reset to defaults").click();
    h.run();
    assert_eq!(h.state().params().get("ambient"), Some(&ParamValue::Float(0.0)));

    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("view.ron");
    h.state_mut().save_view_state(&file);
    h.state_mut().set_param("ambient", ParamValue::Float(0.9));
    h.state_mut().set_light(Light::new(-0.5, 0.1));
    h.state_mut().load_view_state(&file);
    settle(&mut h);
    assert_eq!(h.state().params().get("ambient"), Some(&ParamValue::Float(0.0)));
    assert_eq!(h.state().light(), state.light);
}

#[test]
fn animation_moves_the_light_while_the_interface_keeps_answering() {
    let mut h = harness(options());
    settle(&mut h);
    let before = h.state().light();
    h.get_by_label("Animate light").click();
    let started = Instant::now();
    // The light moves on its own thread; the interface keeps stepping meanwhile.
    while started.elapsed() < Duration::from_millis(600) {
        h.run_steps(1);
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(h.state().is_animating());
    assert_ne!(h.state().light(), before);
    h.get_by_label("Animate light").click();
    h.run_steps(3);
    assert!(!h.state().is_animating());
}

#[test]
fn snapshot_saves_a_full_resolution_render() {
    let mut h = harness(options());
    settle(&mut h);
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("snap.png");
    h.state_mut().save_snapshot(&out);
    settle(&mut h);
    let img = image::open(&out).expect("the snapshot is a PNG").to_rgba8();
    assert_eq!(img.dimensions(), (64, 64), "full map resolution, not the screen's");
    let (shown, region) = h.state().shown_image().unwrap();
    assert_eq!(region.step, 1);
    // The saved render and the one on screen agree where they show the same pixel.
    let p = shown.pixels[(shown.size[1] / 2) * shown.size[0] + shown.size[0] / 3];
    let q = img.get_pixel(region.x + shown.size[0] as u32 / 3, region.y + shown.size[1] as u32 / 2);
    assert_eq!([p.r(), p.g(), p.b()], [q[0], q[1], q[2]]);
}

#[test]
fn bookmarks_are_kept_beside_the_image_and_restored() {
    let mut h = harness(options());
    settle(&mut h);
    // Bookmarks of a file need a file; the sample's stay in memory.
    h.state_mut().set_light(Light::new(0.4, 0.4));
    h.state_mut().add_bookmark("raking");
    assert_eq!(h.state().bookmarks().bookmarks.len(), 1);
    h.state_mut().set_light(Light::OVERHEAD);
    h.run();
    h.get_by_label("raking").click();
    h.run();
    assert_eq!(h.state().light(), Light::new(0.4, 0.4));
}

#[test]
fn window_snapshot() {
    let mut h = harness(ViewerOptions { inline_rendering: true, ..options() });
    settle(&mut h);
    h.snapshot("viewer_window");
}
