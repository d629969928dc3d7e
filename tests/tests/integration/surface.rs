//! Height maps integrated from analytic normals (a plane, a bump) and their meshes: the surface
//! module's public API on inputs whose answer is known (issue 18's surface outputs).

use ptm_core::NormalMap;
use ptm_fit::surface::HeightMap;

/// Normals of z = f(x, y) with f given with its gradient (per column, per row).
fn normals_of(w: u32, h: u32, gradient: impl Fn(f32, f32) -> (f32, f32)) -> NormalMap {
    NormalMap::from_vectors(
        w,
        h,
        (0..w * h).map(|i| {
            let (gx, grow) = gradient((i % w) as f32, (i / w) as f32);
            // ∂z/∂Y (y up) = −∂z/∂row.
            [-gx, grow, 1.0]
        }),
    )
}

#[test]
fn a_tilted_plane_integrates_to_a_plane() {
    let normals = normals_of(40, 30, |_, _| (0.3, -0.2));
    let mut z = HeightMap::integrate(&normals);
    // The slope of the plane is recovered along the middle row and column.
    let at = |x: usize, y: usize| z.values[y * 40 + x];
    let dx = (at(30, 15) - at(10, 15)) / 20.0;
    let drow = (at(20, 25) - at(20, 5)) / 20.0;
    assert!((dx - 0.3).abs() < 0.02 && (drow + 0.2).abs() < 0.02, "{dx} {drow}");
    z.remove_plane();
    let (lo, hi) = z.range();
    assert!(hi - lo < 0.5, "{lo}..{hi}");
}

#[test]
fn a_bump_is_recovered() {
    let (w, h) = (64u32, 48u32);
    let f = |x: f32, y: f32| 6.0 * (-((x - 30.0).powi(2) + (y - 22.0).powi(2)) / 80.0).exp();
    let normals = normals_of(w, h, |x, y| {
        let g = f(x, y);
        (-g * (x - 30.0) / 40.0, -g * (y - 22.0) / 40.0)
    });
    let mut z = HeightMap::integrate(&normals);
    z.remove_plane();
    let mut truth =
        HeightMap { width: w, height: h, values: (0..w * h).map(|i| f((i % w) as f32, (i / w) as f32)).collect() };
    truth.remove_plane();
    let rms = (z.values.iter().zip(&truth.values).map(|(a, b)| (a - b).powi(2)).sum::<f32>() / (w * h) as f32).sqrt();
    assert!(rms < 0.1, "rms {rms} of a 6-pixel bump");
}

#[test]
fn meshes_have_the_grid() {
    let z = HeightMap { width: 3, height: 2, values: vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0] };
    let mut obj = Vec::new();
    z.write_obj(&mut obj, 1).unwrap();
    let text = String::from_utf8(obj).unwrap();
    assert_eq!(text.lines().filter(|l| l.starts_with("v ")).count(), 6);
    assert_eq!(text.lines().filter(|l| l.starts_with("f ")).count(), 4);
    assert!(text.contains("v 0 1 0\n") && text.contains("v 2 0 5\n"), "{text}");
    let mut ply = Vec::new();
    z.write_ply(&mut ply, 1).unwrap();
    let header_end = ply.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    assert_eq!(ply.len() - header_end, 6 * 12 + 4 * 13);
}
