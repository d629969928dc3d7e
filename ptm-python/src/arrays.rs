//! The map's data as flat arrays in the shapes Python sees, and back: pure Rust, so that the
//! Rust tests check it without an interpreter. Every function takes a [`Region`], so that the
//! whole map (`Map.coefficients()`) and the part a Python effect renders (`Frame.coefficients()`)
//! are one piece of code.

use ptm_core::{Basis, Layout, MapParts, ModelError, ReflectanceMap, SourceInfo};
use ptm_transforms::Region;
use rayon::prelude::*;

/// Output rows × columns of a region.
pub fn region_shape(region: &Region) -> (usize, usize) {
    (region.output_height() as usize, region.output_width() as usize)
}

/// Fills `out` row by row in parallel: `per_pixel` values for each output pixel of `region`,
/// computed by `fill(map_index, values)`.
fn fill_rows<T: Send + Copy + Default>(
    map: &ReflectanceMap,
    region: &Region,
    per_pixel: usize,
    fill: impl Fn(usize, &mut [T]) + Sync,
) -> Vec<T> {
    let (rows, columns) = region_shape(region);
    let mut out = vec![T::default(); rows * columns * per_pixel];
    let width = map.width() as usize;
    out.par_chunks_mut((columns * per_pixel).max(1)).enumerate().for_each(|(j, row)| {
        let y = region.source_row(j as u32) as usize;
        for (i, values) in row.chunks_mut(per_pixel).enumerate() {
            fill(y * width + region.source_column(i as u32) as usize, values);
        }
    });
    out
}

/// The coefficient values (0..255 intensity scale) of the region: rows × columns × channels ×
/// terms, C order.
pub fn coefficient_values(map: &ReflectanceMap, region: &Region) -> Vec<f32> {
    let terms = map.basis().term_count();
    let channels = map.layout().coefficient_channels();
    // Each plane (channel × term) has its own byte → value map.
    let affine: Vec<_> = (0..channels * terms).map(|p| map.quantisation().affine(p / terms, p % terms)).collect();
    let planes = map.planes();
    fill_rows(map, region, channels * terms, |i, values| {
        for (p, v) in values.iter_mut().enumerate() {
            *v = affine[p].apply(planes[p][i]);
        }
    })
}

/// The unit normals of the region: rows × columns × 3 (x right, y up, z towards the viewer).
pub fn normal_values(map: &ReflectanceMap, region: &Region) -> Vec<f32> {
    let normals = map.normals();
    fill_rows(map, region, 3, |i, values| values.copy_from_slice(&normals.get(i)))
}

/// The R, G, B colour planes of an LRGB map over the region, rows × columns × 3; `None` for the
/// other layouts.
pub fn albedo_bytes(map: &ReflectanceMap, region: &Region) -> Option<Vec<u8>> {
    let albedo = map.albedo();
    (albedo.len() == 3).then(|| {
        fill_rows(map, region, 3, |i, values| {
            for (v, plane) in values.iter_mut().zip(albedo) {
                *v = plane[i];
            }
        })
    })
}

/// The relit colour under a light with the reference formula ([`ReflectanceMap::evaluate`]),
/// unclamped, rows × columns × 3.
pub fn relit_values(map: &ReflectanceMap, region: &Region, light: ptm_core::Light) -> Vec<f32> {
    let width = map.width() as usize;
    fill_rows(map, region, 3, |i, values| {
        let (x, y) = ((i % width) as u32, (i / width) as u32);
        values.copy_from_slice(&map.evaluate(x, y, light));
    })
}

/// Every coefficient plane, stacked: (channels · terms) × height × width bytes, plane
/// `c · terms + k` being term k of channel c (shared planes repeated for each channel).
pub fn plane_bytes(map: &ReflectanceMap) -> Vec<u8> {
    let terms = map.basis().term_count();
    let channels = map.layout().coefficient_channels();
    let mut bytes = Vec::with_capacity(channels * terms * map.width() as usize * map.height() as usize);
    for p in 0..channels * terms {
        bytes.extend_from_slice(map.plane(p / terms, p % terms));
    }
    bytes
}

/// Quantises float coefficients (height × width × channels × terms, C order, 0..255 scale) into
/// a map: per term, the scale and bias that cover the values of every channel, chosen as the
/// fitter chooses them ([`ptm_fit::choose_quantisation`]), then each value to its nearest byte.
pub fn quantise(
    width: u32,
    height: u32,
    basis: Basis,
    layout: Layout,
    values: &[f32],
    albedo: Option<&[u8]>,
) -> Result<ReflectanceMap, String> {
    let terms = basis.term_count();
    let channels = layout.coefficient_channels();
    let pixels = width as usize * height as usize;
    let per_pixel = channels * terms;
    if values.len() != pixels * per_pixel {
        return Err(format!(
            "{} coefficient values given, but {width} × {height} × {channels} × {terms} needs {}",
            values.len(),
            pixels * per_pixel
        ));
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        let (pixel, plane) = (i / per_pixel, i % per_pixel);
        return Err(format!(
            "coefficient {} of channel {} at pixel ({}, {}) is {} (every value must be finite)",
            plane % terms,
            plane / terms,
            pixel % width as usize,
            pixel / width as usize,
            values[i]
        ));
    }
    let mut ranges = vec![(f32::INFINITY, f32::NEG_INFINITY); terms];
    for pixel in values.chunks_exact(per_pixel) {
        for (k, &v) in pixel.iter().enumerate() {
            let r = &mut ranges[k % terms];
            *r = (r.0.min(v), r.1.max(v));
        }
    }
    let quantisation = ptm_fit::choose_quantisation(basis, &ranges);
    // The quantisation chosen here is shared by the channels (one scale and bias per term).
    let affine: Vec<_> = (0..terms).map(|k| quantisation.affine(0, k)).collect();
    let mut coefficients = ptm_core::zeroed_planes::<u8>(per_pixel, pixels);
    coefficients.par_iter_mut().enumerate().for_each(|(p, plane)| {
        let a = affine[p % terms];
        for (byte, pixel) in plane.iter_mut().zip(values.chunks_exact(per_pixel)) {
            *byte = ((pixel[p] - a.add) / a.mul).round().clamp(0.0, 255.0) as u8;
        }
    });
    let albedo = match (layout, albedo) {
        (Layout::Lrgb, Some(rgb)) if rgb.len() == pixels * 3 => {
            (0..3).map(|c| rgb.iter().skip(c).step_by(3).copied().collect()).collect()
        }
        (Layout::Lrgb, Some(rgb)) => {
            return Err(format!("{} albedo bytes given, but {width} × {height} × 3 needs {}", rgb.len(), pixels * 3));
        }
        (Layout::Lrgb, None) => return Err("an LRGB map needs its albedo (height × width × 3 bytes)".into()),
        (_, Some(_)) => return Err(format!("a {} map has no albedo; give it for LRGB maps only", layout.name())),
        (_, None) => Vec::new(),
    };
    let source = SourceInfo { format: "numpy".into(), version: String::new(), details: Vec::new() };
    ReflectanceMap::new(MapParts { width, height, basis, layout, quantisation, coefficients, albedo, source })
        .map_err(|e: ModelError| e.to_string())
}

/// Writes an effect's result (rows × columns × `channels` values, `channels` 1, 3 or 4, on the
/// 0..255 scale) as RGBA8: rounded, clamped, grey for one channel, alpha 255 for three.
pub fn to_rgba<T: Copy + Into<f32> + Sync>(values: &[T], channels: usize, out: &mut [u8]) {
    out.par_chunks_mut(4).zip(values.par_chunks(channels)).for_each(|(o, v)| {
        let byte = |x: T| (x.into() + 0.5).clamp(0.0, 255.0) as u8;
        match *v {
            [g] => o.copy_from_slice(&[byte(g), byte(g), byte(g), 255]),
            [r, g, b] => o.copy_from_slice(&[byte(r), byte(g), byte(b), 255]),
            [r, g, b, a] => o.copy_from_slice(&[byte(r), byte(g), byte(b), byte(a)]),
            _ => {}
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use ptm_core::Light;

    fn sample(layout: Layout) -> ReflectanceMap {
        ptm_core::synthetic::noise(5, 3, Basis::Ptm, layout, 3).expect("a generated map")
    }

    #[test]
    fn coefficients_are_the_maps_values_in_c_order() {
        let map = sample(Layout::Rgb);
        let values = coefficient_values(&map, &Region::full(&map));
        let mut want = [0.0f32; 6];
        for (y, x, c) in [(0u32, 0u32, 0usize), (2, 4, 2), (1, 3, 1)] {
            map.coefficients_at(c, x, y, &mut want);
            let at = ((y as usize * 5 + x as usize) * 3 + c) * 6;
            assert_eq!(&values[at..at + 6], &want);
        }
    }

    #[test]
    fn a_region_with_a_step_samples_the_map() {
        let map = sample(Layout::Lrgb);
        let region = Region { x: 1, y: 1, width: 4, height: 2, step: 2 };
        assert_eq!(region_shape(&region), (1, 2));
        let albedo = albedo_bytes(&map, &region).expect("LRGB has albedo");
        assert_eq!(&albedo[3..6], &map.albedo_at(3, 1));
        let normals = normal_values(&map, &region);
        assert_eq!(&normals[3..6], &map.normals().at(3, 1));
    }

    #[test]
    fn quantised_values_come_back_within_half_a_step() {
        let map = sample(Layout::Rgb);
        let values = coefficient_values(&map, &Region::full(&map));
        let again = quantise(5, 3, Basis::Ptm, Layout::Rgb, &values, None).expect("valid arrays");
        let back = coefficient_values(&again, &Region::full(&again));
        for (i, (a, b)) in values.iter().zip(&back).enumerate() {
            let step = again.quantisation().affine((i / 6) % 3, i % 6).mul;
            assert!((a - b).abs() <= step / 2.0 + 1e-4, "value {i}: {a} vs {b} (step {step})");
        }
        let rendered = again.evaluate(2, 1, Light::new(0.3, 0.2));
        let want = map.evaluate(2, 1, Light::new(0.3, 0.2));
        assert!(rendered.iter().zip(want).all(|(a, b)| (a - b).abs() < 3.0), "{rendered:?} vs {want:?}");
    }

    #[test]
    fn bad_arrays_are_refused_with_the_place() {
        let mut values = vec![1.0f32; 5 * 3 * 6];
        assert!(quantise(5, 3, Basis::Ptm, Layout::Lum, &values[1..], None).unwrap_err().contains("needs 90"));
        values[6 * 7 + 2] = f32::NAN;
        let err = quantise(5, 3, Basis::Ptm, Layout::Lum, &values, None).unwrap_err();
        assert!(err.contains("coefficient 2 of channel 0 at pixel (2, 1)"), "{err}");
        let err = quantise(5, 3, Basis::Ptm, Layout::Lrgb, &[1.0; 90], None).unwrap_err();
        assert!(err.contains("albedo"), "{err}");
    }

    #[test]
    fn effect_results_become_rgba() {
        let mut out = [0u8; 8];
        to_rgba(&[10.4f32, 300.0], 1, &mut out);
        assert_eq!(out, [10, 10, 10, 255, 255, 255, 255, 255]);
        to_rgba(&[1u8, 2, 3, 4, 5, 6], 3, &mut out);
        assert_eq!(out, [1, 2, 3, 255, 4, 5, 6, 255]);
    }
}
