//! Writing Relight directories: the map's bytes into plane JPEGs, its scale and bias into
//! `info.json`.

use std::borrow::Cow;
use std::io::Write;

use image::ImageEncoder;
use std::path::Path;

use ptm_core::{Basis, Interpolation, Layout, ReflectanceMap, SampledBasis};

use super::{Material, PlaneRole, RelightInfo, plane_roles};
use crate::{FormatWriter, WriteErrorKind, WriteOptions};

/// Writes maps as Relight web-format directories that OpenLIME can show.
pub struct RelightWriter;

/// The files of a Relight directory for `map`: `plane_j.jpg` images, then `info.json`.
pub fn encode(map: &ReflectanceMap, options: &WriteOptions) -> Result<Vec<(String, Vec<u8>)>, WriteErrorKind> {
    let (width, height) = (map.width(), map.height());
    if width > u32::from(u16::MAX) || height > u32::from(u16::MAX) {
        return Err(WriteErrorKind::Incompatible {
            what: format!("{width} × {height}"),
            format: "relight".into(),
            reason: "JPEG images are at most 65535 pixels on a side".into(),
        });
    }
    let n = map.pixel_count();
    if let Some(sampled) = map.sampled() {
        return encode_pca(map, sampled, options);
    }
    let write_layout = if map.layout() == Layout::Rgb { Layout::Rgb } else { Layout::Lrgb };
    let roles = plane_roles(map.basis(), write_layout, map.basis().term_count());
    let white = vec![255u8; if map.layout() == Layout::Lum { n } else { 0 }];
    let mut scale = Vec::with_capacity(roles.len());
    let mut bias = Vec::with_capacity(roles.len());
    let mut planes: Vec<Cow<'_, [u8]>> = Vec::with_capacity(roles.len());
    for role in &roles {
        match *role {
            PlaneRole::Colour(c) => {
                planes.push(Cow::Borrowed(map.albedo().get(c).map_or(&white[..], |p| &p[..])));
                scale.push(1.0);
                bias.push(0.0);
            }
            PlaneRole::Term { channel, term } => {
                let a = map.quantisation().affine(channel, term);
                let bytes = map.plane(channel, term);
                if a.mul != 0.0 {
                    planes.push(Cow::Borrowed(bytes));
                    scale.push(a.mul);
                    bias.push(-a.add / (255.0 * a.mul));
                } else {
                    // Only the constant part carries information: 255 · (1 − 0) · add / 255 = add.
                    planes.push(Cow::Owned(vec![255; n]));
                    scale.push(a.add / 255.0);
                    bias.push(0.0);
                }
            }
        }
    }
    let kind = match map.basis() {
        Basis::Ptm => "ptm",
        Basis::Sh { .. } => "sh",
        _ => "hsh",
    };
    let colorspace = if write_layout == Layout::Rgb { "rgb" } else { "lrgb" };
    let material = Material { range: None, scale, bias };
    let info = RelightInfo::for_planes(
        (width, height),
        (kind, colorspace),
        planes.len(),
        options.jpeg_quality,
        vec![material],
    );
    finish(info, &planes, n, options)
}

/// The plane JPEGs (three planes each) and `info.json`, as the files of the directory.
fn finish(
    info: RelightInfo,
    planes: &[Cow<'_, [u8]>],
    n: usize,
    options: &WriteOptions,
) -> Result<Vec<(String, Vec<u8>)>, WriteErrorKind> {
    let (width, height) = (info.width, info.height);
    let images: Vec<Vec<u8>> = (0..planes.len().div_ceil(3))
        .map(|j| {
            let mut rgb = vec![0u8; n * 3];
            for (c, plane) in planes.iter().skip(3 * j).take(3).enumerate() {
                for (d, s) in rgb.iter_mut().skip(c).step_by(3).zip(plane.iter()) {
                    *d = *s;
                }
            }
            rgb
        })
        .collect();
    let encode_one = |rgb: &Vec<u8>| -> Result<Vec<u8>, WriteErrorKind> {
        let mut jpeg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, options.jpeg_quality)
            .encode(rgb, width, height, image::ExtendedColorType::Rgb8)
            .map_err(|e| WriteErrorKind::Encode(e.to_string()))?;
        Ok(jpeg)
    };
    #[cfg(feature = "parallel")]
    let jpegs: Vec<_> = {
        use rayon::prelude::*;
        images.par_iter().map(encode_one).collect()
    };
    #[cfg(not(feature = "parallel"))]
    let jpegs: Vec<_> = images.iter().map(encode_one).collect();
    let mut files = Vec::with_capacity(jpegs.len() + 1);
    for (name, jpeg) in info.plane_files().into_iter().zip(jpegs) {
        files.push((name, jpeg?));
    }
    files.push(("info.json".to_owned(), info.to_json().into_bytes()));
    Ok(files)
}

/// A sampled (PCA) map as Relight's `rbf` or `bilinear` with colour space `mrgb`: its planes
/// 1.. (shared by the channels), and the basis bytes computed back from the light weights (the
/// mean as a byte, each plane's weights as 127 + weight · range with the range chosen so that the
/// largest weight takes 127). The basis goes both into `info.json` (what OpenLIME reads) and into
/// `materials.bin` (what Relight's own loader reads).
fn encode_pca(
    map: &ReflectanceMap,
    sampled: &SampledBasis,
    options: &WriteOptions,
) -> Result<Vec<(String, Vec<u8>)>, WriteErrorKind> {
    let incompatible = |reason: &str| WriteErrorKind::Incompatible {
        what: map.basis().label(),
        format: "relight".into(),
        reason: reason.into(),
    };
    let terms = map.basis().term_count();
    let q = map.quantisation();
    let mean = q.affine(0, 0);
    if let Some(width) = material_width(map) {
        return encode_materials(map, sampled, width, options);
    }
    if !q.is_shared() || map.planes().len() != terms || mean.mul != 0.0 || (mean.add - 1.0).abs() > 1e-6 {
        return Err(incompatible(
            "mrgb needs one set of PCA planes shared by the colours with a constant first term (as read or fitted)",
        ));
    }
    let samples = sampled.samples();
    let table = sampled.table();
    let at = |light: usize, c: usize, t: usize| table[(light * 3 + c) * terms + t];
    let mut range = Vec::with_capacity(terms - 1);
    for t in 1..terms {
        let largest =
            (0..samples).flat_map(|l| (0..3).map(move |c| (l, c))).fold(0f32, |m, (l, c)| m.max(at(l, c, t).abs()));
        range.push(if largest > 0.0 { 127.0 / largest } else { 1.0 });
    }
    let mut basis = Vec::with_capacity(terms * samples * 3);
    for t in 0..terms {
        for light in 0..samples {
            for c in 0..3 {
                let w = at(light, c, t);
                let byte = if t == 0 { w } else { 127.0 + w * range[t - 1] };
                basis.push(byte.round().clamp(0.0, 255.0) as u8);
            }
        }
    }
    let (mut scale, mut bias) = (Vec::new(), Vec::new());
    let planes: Vec<Cow<'_, [u8]>> = (1..terms).map(|t| Cow::Borrowed(map.plane(0, t))).collect();
    for t in 1..terms {
        let a = q.affine(0, t);
        scale.push(a.mul);
        bias.push(if a.mul != 0.0 { -a.add / (255.0 * a.mul) } else { 0.0 });
    }
    let material = Material { range: Some(range), scale, bias };
    let info = sampled_info(map, sampled, terms - 1, options.jpeg_quality, vec![material], basis.clone());
    let mut files = finish(info, &planes, map.pixel_count(), options)?;
    files.insert(files.len() - 1, ("materials.bin".to_owned(), basis));
    Ok(files)
}

/// The terms per material of a map read with several materials (`read::assemble_pca`): term
/// m · width is material m's mask (bytes 0 or 255, valued byte / 255, the masks covering every
/// pixel once) and the planes of material m follow it, zero outside its pixels. `None` for any
/// other map.
fn material_width(map: &ReflectanceMap) -> Option<usize> {
    let terms = map.basis().term_count();
    let q = map.quantisation();
    if !q.is_shared() || map.planes().len() != terms {
        return None;
    }
    let is_mask = |t: usize| {
        let a = q.affine(0, t);
        (a.mul - 1.0 / 255.0).abs() < 1e-9 && a.add == 0.0 && map.plane(0, t).iter().all(|&b| b == 0 || b == 255)
    };
    let width = (1..terms).find(|&t| is_mask(t))?;
    if !is_mask(0) || !terms.is_multiple_of(width) || width < 2 {
        return None;
    }
    let masks: Vec<usize> = (0..terms).step_by(width).collect();
    let covered = (0..map.pixel_count()).all(|i| masks.iter().filter(|&&t| map.plane(0, t)[i] == 255).count() == 1);
    let planes_masked = masks.iter().all(|&m| {
        (m + 1..m + width).all(|t| {
            !is_mask(t)
                && q.affine(0, t).add == 0.0
                && map.plane(0, t).iter().zip(map.plane(0, m)).all(|(&b, &k)| k == 255 || b == 0)
        })
    });
    (covered && planes_masked).then_some(width)
}

/// A map read with several materials, written back as Relight writes them: the planes merged
/// (each pixel's bytes from its material), `segments.png` (the material index as the grey
/// level), and per material a scale, bias, range and basis rows. The bias of each material's
/// plane is chosen so that its values are centred on the material's pixels, which brings the
/// mean rows (stored as raw bytes, 0..255) back to the material's average colour.
fn encode_materials(
    map: &ReflectanceMap,
    sampled: &SampledBasis,
    width: usize,
    options: &WriteOptions,
) -> Result<Vec<(String, Vec<u8>)>, WriteErrorKind> {
    let (terms, n, q) = (map.basis().term_count(), map.pixel_count(), map.quantisation());
    let (materials, np) = (terms / width, width - 1);
    let samples = sampled.samples();
    let table = sampled.table();
    let at = |light: usize, c: usize, t: usize| table[(light * 3 + c) * terms + t];
    let segments: Vec<u8> =
        (0..n).map(|i| (0..materials).find(|&m| map.plane(0, m * width)[i] == 255).unwrap_or(0) as u8).collect();
    let planes: Vec<Cow<'_, [u8]>> = (0..np)
        .map(|p| Cow::Owned((0..n).map(|i| map.plane(0, usize::from(segments[i]) * width + 1 + p)[i]).collect()))
        .collect();
    let mut records = Vec::with_capacity(materials);
    let mut basis = Vec::with_capacity(terms * samples * 3);
    for m in 0..materials {
        let mine: Vec<usize> = (0..n).filter(|&i| usize::from(segments[i]) == m).collect();
        let (mut scale, mut bias, mut range) = (Vec::new(), Vec::new(), Vec::new());
        // β_p = 255 · bias · scale, the value taken off plane p and given back to the mean.
        let mut beta = Vec::with_capacity(np);
        for (p, plane) in planes.iter().enumerate() {
            let s = q.affine(0, m * width + 1 + p).mul;
            let centre = mine.iter().map(|&i| f64::from(plane[i])).sum::<f64>() / mine.len().max(1) as f64;
            beta.push(s * centre as f32);
            scale.push(s);
            bias.push(if s != 0.0 { centre as f32 / 255.0 } else { 0.0 });
            let t = m * width + 1 + p;
            let largest =
                (0..samples).flat_map(|l| (0..3).map(move |c| (l, c))).fold(0f32, |a, (l, c)| a.max(at(l, c, t).abs()));
            range.push(if largest > 0.0 { 127.0 / largest } else { 1.0 });
        }
        for t in 0..width {
            for light in 0..samples {
                for c in 0..3 {
                    let byte = if t == 0 {
                        at(light, c, m * width)
                            + (0..np).map(|p| beta[p] * at(light, c, m * width + 1 + p)).sum::<f32>()
                    } else {
                        127.0 + at(light, c, m * width + t) * range[t - 1]
                    };
                    basis.push(byte.round().clamp(0.0, 255.0) as u8);
                }
            }
        }
        records.push(Material { range: Some(range), scale, bias });
    }
    let info = sampled_info(map, sampled, np, options.jpeg_quality, records, basis.clone());
    let mut files = finish(info, &planes, n, options)?;
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(&segments, map.width(), map.height(), image::ExtendedColorType::L8)
        .map_err(|e| WriteErrorKind::Encode(e.to_string()))?;
    files.insert(files.len() - 1, ("segments.png".to_owned(), png));
    files.insert(files.len() - 1, ("materials.bin".to_owned(), basis));
    Ok(files)
}

/// Writes PTM, HSH and SH maps as Relight directories in the `ycc` colour space.
pub struct RelightYccWriter;

/// Relight's `Color3::RgbToYCbCr` rows (without the ½ offsets of Cb and Cr): Y, Cb, Cr of R, G, B.
const RGB_TO_YCC: [[f32; 3]; 3] = [[0.299, 0.587, 0.114], [-0.16874, -0.33126, 0.5], [0.5, -0.41869, -0.08131]];

/// The files of a `ycc` Relight directory for a PTM, HSH or SH map: plane 3k holds the luma of
/// term k (Y_k = 0.299 R_k + 0.587 G_k + 0.114 B_k, exact since luma is linear), planes 1 and 2
/// the chroma Cb, Cr, which `ycc` holds constant under every light: the chroma of the map's
/// colour under the overhead light. (RelightLab's builder averages the chroma of the first three
/// coefficient triples of its fit instead; for a map, the overhead colour is the constant that
/// agrees with it where most captures are lit.) The remaining planes are unused and written as
/// 128. Lossy wherever the map's chroma changes with the light: a colour-faithful copy is `rgb`.
pub fn encode_ycc(map: &ReflectanceMap, options: &WriteOptions) -> Result<Vec<(String, Vec<u8>)>, WriteErrorKind> {
    let incompatible = |reason: &str| WriteErrorKind::Incompatible {
        what: map.basis().label(),
        format: "relight-ycc".into(),
        reason: reason.into(),
    };
    let kind = match map.basis() {
        Basis::Ptm => "ptm",
        Basis::Hsh { .. } => "hsh",
        Basis::Sh { .. } => "sh",
        _ => {
            return Err(incompatible(
                "ycc holds ptm, hsh and sh maps; PCA maps are written as mrgb by --format relight",
            ));
        }
    };
    let n = map.pixel_count();
    let terms = map.basis().term_count();
    let q = map.quantisation();
    // The value of term t of colour c at pixel i, on the 0..255 scale.
    let value = |c: usize, t: usize, i: usize| -> f32 {
        match map.layout() {
            Layout::Rgb => q.affine(c, t).apply(map.plane(c, t)[i]),
            Layout::Lrgb => q.affine(0, t).apply(map.plane(0, t)[i]) * f32::from(map.albedo()[c][i]) / 255.0,
            Layout::Lum => q.affine(0, t).apply(map.plane(0, t)[i]),
        }
    };
    let overhead = map.basis().weights(ptm_core::Light::OVERHEAD);
    let relight_order: Vec<usize> =
        (0..terms).map(|r| if map.basis() == Basis::Ptm { super::HP_TERM_OF_RELIGHT[r] } else { r }).collect();
    let mut values: Vec<Vec<f32>> = vec![vec![128.0; n]; 3 * terms];
    for (r, &t) in relight_order.iter().enumerate() {
        values[3 * r] = (0..n).map(|i| (0..3).map(|c| RGB_TO_YCC[0][c] * value(c, t, i)).sum()).collect();
    }
    for k in 1..3 {
        values[k] = (0..n)
            .map(|i| {
                let colour = |c: usize| (0..terms).map(|t| overhead.as_slice()[t] * value(c, t, i)).sum::<f32>();
                127.5 + (0..3).map(|c| RGB_TO_YCC[k][c] * colour(c)).sum::<f32>()
            })
            .collect();
    }
    let (mut scale, mut bias, mut planes) = (Vec::new(), Vec::new(), Vec::new());
    for (p, v) in values.iter().enumerate() {
        if p % 3 != 0 && p > 2 {
            scale.push(1.0);
            bias.push(0.0);
            planes.push(Cow::Owned(vec![128u8; n]));
            continue;
        }
        let (lo, hi) = v.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), &x| (l.min(x), h.max(x)));
        if !(lo.is_finite() && hi.is_finite()) {
            return Err(incompatible("a coefficient is not a finite number"));
        }
        // value = 255 · (byte/255 − bias) · scale = byte · step + lo.
        let step = ((hi - lo) / 255.0).max(1e-6);
        scale.push(step);
        bias.push(-lo / (255.0 * step));
        planes.push(Cow::Owned(v.iter().map(|x| ((x - lo) / step).round().clamp(0.0, 255.0) as u8).collect()));
    }
    let material = Material { range: None, scale, bias };
    let size = (map.width(), map.height());
    let info = RelightInfo::for_planes(size, (kind, "ycc"), planes.len(), options.jpeg_quality, vec![material]);
    finish(info, &planes, n, options)
}

impl FormatWriter for RelightYccWriter {
    fn name(&self) -> &'static str {
        "relight-ycc"
    }

    fn description(&self) -> &'static str {
        "Relight web format in colour space ycc (luma per term, one constant chroma; PTM, HSH or SH maps)"
    }

    fn write(&self, map: &ReflectanceMap, out: &mut dyn Write, options: &WriteOptions) -> Result<(), WriteErrorKind> {
        RelightWriter.write(map, out, options)
    }

    fn save(&self, map: &ReflectanceMap, path: &Path, options: &WriteOptions) -> Result<(), WriteErrorKind> {
        let files = encode_ycc(map, options)?;
        replace_directory(path, &files)
    }
}

impl FormatWriter for RelightWriter {
    fn name(&self) -> &'static str {
        "relight"
    }

    fn description(&self) -> &'static str {
        "Relight web format for OpenLIME: a directory of info.json and plane JPEGs (PTM as ptm/lrgb or rgb, HSH as hsh)"
    }

    fn write(&self, map: &ReflectanceMap, _out: &mut dyn Write, _options: &WriteOptions) -> Result<(), WriteErrorKind> {
        Err(WriteErrorKind::Incompatible {
            what: map.basis().label(),
            format: "relight".into(),
            reason: "the Relight web format is a directory of files, not one stream; give a directory path".into(),
        })
    }

    fn save(&self, map: &ReflectanceMap, path: &Path, options: &WriteOptions) -> Result<(), WriteErrorKind> {
        let files = encode(map, options)?;
        replace_directory(path, &files)
    }
}

/// Writes `files` into a new directory beside `path` and swaps it in whole: a failure at any
/// point leaves whatever was at `path` as it was, and readers never see a mix of old and new
/// planes. (ptm-io's shared atomic-write helpers can take this over; it is one function so the
/// swap is easy to replace.)
pub(crate) fn replace_directory(path: &Path, files: &[(String, Vec<u8>)]) -> Result<(), WriteErrorKind> {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "relight".into());
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => std::path::PathBuf::from("."),
    };
    std::fs::create_dir_all(&parent)?;
    let pid = std::process::id();
    let fresh = parent.join(format!(".{name}.new-{pid}"));
    let old = parent.join(format!(".{name}.old-{pid}"));
    let built = (|| -> std::io::Result<()> {
        if fresh.exists() {
            std::fs::remove_dir_all(&fresh)?;
        }
        std::fs::create_dir(&fresh)?;
        for (file, bytes) in files {
            let mut out = std::fs::File::create(fresh.join(file))?;
            out.write_all(bytes)?;
            out.sync_all()?;
        }
        Ok(())
    })();
    if let Err(e) = built {
        let _ = std::fs::remove_dir_all(&fresh);
        return Err(e.into());
    }
    match std::fs::symlink_metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => {
            let _ = std::fs::remove_dir_all(&fresh);
            return Err(e.into());
        }
        Ok(meta) if !meta.is_dir() => {
            let _ = std::fs::remove_dir_all(&fresh);
            return Err(WriteErrorKind::Incompatible {
                what: path.display().to_string(),
                format: "relight".into(),
                reason: "exists and is not a directory; the Relight format is a directory, so nothing was replaced"
                    .into(),
            });
        }
        Ok(_) => {
            if let Err(e) = std::fs::rename(path, &old) {
                let _ = std::fs::remove_dir_all(&fresh);
                return Err(e.into());
            }
        }
    }
    if let Err(e) = std::fs::rename(&fresh, path) {
        // Put the old directory back before reporting.
        let _ = std::fs::rename(&old, path);
        let _ = std::fs::remove_dir_all(&fresh);
        return Err(e.into());
    }
    // The old directory is out of the way; failing to delete it loses nothing.
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// The `info.json` of a sampled (PCA) basis written in `mrgb`: its `type` and light fields from
/// the interpolation, and `materials.bin`'s basis rows.
fn sampled_info(
    map: &ReflectanceMap,
    sampled: &SampledBasis,
    nplanes: usize,
    quality: u8,
    materials: Vec<Material>,
    basis: Vec<u8>,
) -> RelightInfo {
    let lights = Some(sampled.lights().concat());
    let (kind, lights, sigma, resolution) = match sampled.interpolation() {
        Interpolation::Bilinear { resolution } => ("bilinear", None, None, Some(resolution)),
        Interpolation::Gaussian { sigma } => ("rbf", lights, Some(sigma), None),
        // OpenLIME's adaptive blend ignores sigma; Relight needs one: a width near the lights' spacing.
        Interpolation::Adaptive => ("rbf", lights, Some(0.125), None),
    };
    let size = (map.width(), map.height());
    RelightInfo {
        lights,
        sigma,
        resolution,
        basis: Some(basis),
        ..RelightInfo::for_planes(size, (kind, "mrgb"), nplanes, quality, materials)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_directory_is_replaced_whole_or_not_at_all() {
        let dir = std::env::temp_dir().join(format!("ptm-relight-swap-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let first = [("a.txt".to_owned(), b"old".to_vec()), ("b.txt".to_owned(), b"old".to_vec())];
        replace_directory(&dir, &first).unwrap();
        // A file name that cannot be created makes the build fail: the old directory stays.
        let bad = [("c.txt".to_owned(), b"new".to_vec()), ("no/such/dir.txt".to_owned(), b"new".to_vec())];
        assert!(replace_directory(&dir, &bad).is_err());
        assert_eq!(std::fs::read(dir.join("a.txt")).unwrap(), b"old");
        assert!(!dir.join("c.txt").exists());
        let second = [("a.txt".to_owned(), b"new".to_vec())];
        replace_directory(&dir, &second).unwrap();
        assert_eq!(std::fs::read(dir.join("a.txt")).unwrap(), b"new");
        assert!(!dir.join("b.txt").exists(), "no file of the old directory is left mixed in");
        let parent = dir.parent().unwrap();
        let leftovers = std::fs::read_dir(parent)
            .unwrap()
            .filter_map(Result::ok)
            .filter(|e| {
                e.file_name().to_string_lossy().starts_with(&format!(".ptm-relight-swap-{}", std::process::id()))
            })
            .count();
        assert_eq!(leftovers, 0, "no temporary directory is left behind");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
