//! The Relight web format (docs/formats.md §4): a directory holding `info.json` and plane images
//! `plane_0.jpg … plane_{J−1}.jpg`, each an ordinary top-down RGB JPEG carrying three coefficient
//! planes. OpenLIME shows these directories in the browser.
//!
//! Read and written: types `ptm` (colour spaces `rgb` and `lrgb`; "lptm" is taken as `ptm` +
//! `lrgb`) and `hsh` (`rgb`, and `lrgb` as OpenLIME renders it). Refused with a message: `sh`,
//! `rbf`, `bilinear`, `dmd` and the `ycc`, `mrgb`, `mycc` colour spaces.
//!
//! A plane's value is 255 · (byte / 255 − bias) · scale on the 0..255 scale (Relight's
//! `Material::dequantize`), one scale and bias per plane. The model keeps one scale and bias per
//! term, shared by the colour channels: when the three channels of a term were quantised alike
//! (as this writer does) the bytes are kept exactly; otherwise the term is quantised again over
//! the union of the channels' ranges (at most half a step of error), and `ptm info` says so.
//!
//! Readers make no file-system assumption: [`read_with`] takes the bytes of `info.json` and a
//! function that hands over any named file, so the browser build can pass files held in memory.
//! [`encode`] likewise returns the files to write as names and bytes.

mod info;
mod layout;

use std::borrow::Cow;
use std::io::{BufRead, Cursor, Write};
use std::path::Path;

use ptm_core::{Affine, Basis, Layout, MapParts, Quantisation, ReflectanceMap, SourceInfo};

pub use info::{Material, RelightInfo};
pub use layout::{HP_TERM_OF_RELIGHT, PlaneRole, plane_roles};

use crate::{FormatReader, FormatWriter, ReadContext, ReadError, ReadErrorKind, WriteErrorKind, WriteOptions};

/// The format's name in messages.
const FORMAT: &str = "Relight web format";

/// Reads Relight web-format directories.
pub struct RelightReader;

/// Writes maps as Relight web-format directories that OpenLIME can show.
pub struct RelightWriter;

/// What an `info.json` describes, in model terms.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Kind {
    basis: Basis,
    layout: Layout,
    /// Terms per coefficient channel present in the files.
    terms: usize,
    nplanes: usize,
}

fn unsupported(reason: impl Into<String>) -> ReadErrorKind {
    ReadErrorKind::Unsupported { format: FORMAT.into(), reason: reason.into() }
}

fn corrupt(problem: impl Into<String>) -> ReadErrorKind {
    ReadErrorKind::Corrupt { offset: None, problem: problem.into() }
}

/// Checks the type, colour space, plane count and materials of `info.json`.
fn describe(info: &RelightInfo) -> Result<Kind, ReadErrorKind> {
    let colorspace = match (info.kind.as_str(), info.colorspace.as_str()) {
        ("lptm", "") => "lrgb",
        (_, c) => c,
    };
    let basis = match info.kind.as_str() {
        "ptm" | "lptm" => Basis::Ptm,
        "hsh" => Basis::Hsh { order: 0 },
        "sh" => {
            return Err(unsupported(
                "type \"sh\" (spherical harmonics) is not read yet: Relight and OpenLIME disagree on its term order and signs",
            ));
        }
        t @ ("rbf" | "bilinear" | "dmd" | "h") => {
            return Err(unsupported(format!(
                "type \"{t}\" is not read yet; the types read are \"ptm\" (rgb, lrgb) and \"hsh\""
            )));
        }
        t => {
            return Err(corrupt(format!(
                "info.json: unknown type \"{t}\" (Relight's types are ptm, hsh, sh, rbf, bilinear, dmd)"
            )));
        }
    };
    let layout = match colorspace {
        "rgb" => Layout::Rgb,
        "lrgb" => Layout::Lrgb,
        c @ ("ycc" | "mrgb" | "mycc") => {
            return Err(unsupported(format!(
                "colour space \"{c}\" is not read yet; the colour spaces read are rgb and lrgb"
            )));
        }
        c => {
            return Err(corrupt(format!(
                "info.json: unknown colorspace \"{c}\" (Relight's are rgb, lrgb, ycc, mrgb, mycc)"
            )));
        }
    };
    let nplanes = info.nplanes.ok_or_else(|| corrupt("info.json has no \"nplanes\""))?;
    let terms = match layout {
        Layout::Rgb if nplanes % 3 == 0 => nplanes / 3,
        Layout::Lrgb if nplanes > 3 => nplanes - 3,
        _ => {
            return Err(corrupt(format!(
                "info.json: {nplanes} planes do not fit colour space {colorspace} (rgb needs 3 per term, lrgb 3 plus 1 per term)"
            )));
        }
    };
    let basis = match basis {
        Basis::Ptm if (1..=6).contains(&terms) => Basis::Ptm,
        Basis::Hsh { .. } if crate::rti::hsh_order(terms).is_some() => {
            Basis::Hsh { order: crate::rti::hsh_order(terms).unwrap_or(0) }
        }
        b => {
            let allowed = if b == Basis::Ptm { "1 to 6" } else { "1, 4, 9 or 16" };
            return Err(corrupt(format!("info.json: {terms} terms per channel; type {} takes {allowed}", info.kind)));
        }
    };
    match info.materials.len() {
        1 => {}
        0 => return Err(corrupt("info.json has no \"materials\" (the per-plane scale and bias)")),
        n => return Err(unsupported(format!("{n} materials (segmented maps with segments.png) are not read yet"))),
    }
    let m = &info.materials[0];
    if m.scale.len() < nplanes || m.bias.len() < nplanes {
        return Err(corrupt(format!(
            "info.json: {nplanes} planes but {} scales and {} biases",
            m.scale.len(),
            m.bias.len()
        )));
    }
    if let Some(p) = (0..nplanes).find(|&p| !m.scale[p].is_finite() || !m.bias[p].is_finite()) {
        return Err(corrupt(format!("info.json: the scale or bias of plane {p} is not a finite number")));
    }
    Ok(Kind { basis, layout, terms, nplanes })
}

/// The 0..255 value of a Relight plane's byte: 255 · (byte / 255 − bias) · scale.
fn plane_affine(m: &Material, p: usize) -> Affine {
    Affine { mul: m.scale[p], add: -255.0 * m.bias[p] * m.scale[p] }
}

/// Decodes one plane image, refusing any size but the map's before allocating.
fn decode_image(name: &str, bytes: &[u8], width: u32, height: u32) -> Result<image::RgbImage, String> {
    let mut reader = image::ImageReader::new(Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| format!("{name}: cannot read: {e}"))?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(width);
    limits.max_image_height = Some(height);
    limits.max_alloc = Some(u64::from(width) * u64::from(height) * 8 + (64 << 20));
    reader.limits(limits);
    let decoded = reader.decode().map_err(|e| format!("{name}: cannot decode as a {width} × {height} image: {e}"))?;
    if (decoded.width(), decoded.height()) != (width, height) {
        return Err(format!(
            "{name} is {} × {} pixels, but info.json says {width} × {height}",
            decoded.width(),
            decoded.height()
        ));
    }
    Ok(decoded.into_rgb8())
}

/// Reads a Relight map from the bytes of its `info.json` and a function that returns the bytes
/// of a named file of the directory (`plane_0.jpg`, …). Errors about a plane name that file.
pub fn read_with(
    info_json: &[u8],
    load: &mut dyn FnMut(&str) -> std::io::Result<Vec<u8>>,
    ctx: &mut ReadContext<'_>,
) -> Result<ReflectanceMap, ReadError> {
    let info = RelightInfo::parse(info_json).map_err(|p| ctx.error(corrupt(p)))?;
    let kind = describe(&info).map_err(|k| ctx.error(k))?;
    let pixels = ctx.check_size(u64::from(info.width), u64::from(info.height))?;
    let names = info.plane_files();
    let in_dir = |name: &str| format!("{}/{name}", ctx.file.trim_end_matches('/'));
    let mut files = Vec::with_capacity(names.len());
    for name in &names {
        files.push(load(name).map_err(|e| ReadError::new(in_dir(name), e.into()))?);
    }
    let decode = |(name, bytes): (&String, &Vec<u8>)| decode_image(name, bytes, info.width, info.height);
    #[cfg(feature = "parallel")]
    let images: Vec<Result<image::RgbImage, String>> = {
        use rayon::prelude::*;
        names.par_iter().zip(files.par_iter()).map(decode).collect()
    };
    #[cfg(not(feature = "parallel"))]
    let images: Vec<Result<image::RgbImage, String>> = names.iter().zip(files.iter()).map(decode).collect();
    drop(files);
    let mut planes: Vec<Vec<u8>> = Vec::with_capacity(kind.nplanes);
    for (j, image) in images.into_iter().enumerate() {
        let image = image.map_err(|p| ctx.error(corrupt(p)))?;
        let raw = image.as_raw();
        for c in 0..3 {
            if planes.len() < kind.nplanes {
                planes.push(raw.iter().skip(c).step_by(3).copied().collect());
            }
        }
        ctx.report(j as u64 + 1, names.len() as u64);
    }
    debug_assert!(planes.iter().all(|p| p.len() == pixels));
    let mut map = assemble(&info, kind, planes, pixels).map_err(|e| ctx.error(e.into()))?;
    let mut source = map.source().clone();
    source.details.push(("plane images".into(), names.join(", ")));
    map.set_source(source);
    Ok(map)
}

/// Builds the model from Relight planes (in Relight order).
fn assemble(
    info: &RelightInfo,
    kind: Kind,
    planes: Vec<Vec<u8>>,
    pixels: usize,
) -> Result<ReflectanceMap, ptm_core::ModelError> {
    let material = &info.materials[0];
    let roles = plane_roles(kind.basis, kind.layout, kind.terms);
    let terms = kind.basis.term_count();
    let channels = kind.layout.coefficient_channels();
    let mut coefficients: Vec<Vec<u8>> = vec![Vec::new(); channels * terms];
    let mut albedo: Vec<Vec<u8>> = if kind.layout.has_albedo() { vec![Vec::new(); 3] } else { Vec::new() };
    let mut affines = vec![Affine { mul: 0.0, add: 0.0 }; terms];
    let mut requantised = Vec::new();
    let mut planes: Vec<Option<Vec<u8>>> = planes.into_iter().map(Some).collect();
    for (p, role) in roles.iter().enumerate() {
        if let PlaneRole::Colour(c) = *role {
            let lut = byte_lut(plane_affine(material, p), |v| v.round().clamp(0.0, 255.0) as u8);
            albedo[c] = planes[p].take().unwrap_or_default().iter().map(|&b| lut[usize::from(b)]).collect();
        }
    }
    for (term, affine) in affines.iter_mut().enumerate() {
        let feeding: Vec<(usize, usize)> = roles
            .iter()
            .enumerate()
            .filter_map(|(p, r)| match *r {
                PlaneRole::Term { channel, term: t } if t == term => Some((p, channel)),
                _ => None,
            })
            .collect();
        let Some(&(first, _)) = feeding.first() else {
            // A term the file does not have (a first-degree PTM): zero everywhere.
            for c in 0..channels {
                coefficients[c * terms + term] = vec![0; pixels];
            }
            continue;
        };
        let same = feeding.iter().all(|&(p, _)| plane_affine(material, p) == plane_affine(material, first));
        if same {
            *affine = plane_affine(material, first);
            for &(p, c) in &feeding {
                coefficients[c * terms + term] = planes[p].take().unwrap_or_default();
            }
        } else {
            *affine = union_affine(material, &feeding, &planes);
            requantised.push(term);
            let a = *affine;
            for &(p, c) in &feeding {
                let from = plane_affine(material, p);
                let lut = byte_lut(from, |v| {
                    if a.mul != 0.0 { ((v - a.add) / a.mul).round().clamp(0.0, 255.0) as u8 } else { 0 }
                });
                coefficients[c * terms + term] =
                    planes[p].take().unwrap_or_default().iter().map(|&b| lut[usize::from(b)]).collect();
            }
        }
        if affine.mul == 0.0 && affine.add != 0.0 {
            // A constant term: bytes 255 and a scale carry the constant in either convention.
            *affine = Affine { mul: affine.add / 255.0, add: 0.0 };
            for c in 0..channels {
                coefficients[c * terms + term] = vec![255; pixels];
            }
        }
    }
    let quantisation = match kind.basis {
        Basis::Ptm => {
            let bias = affines.iter().map(|a| if a.mul != 0.0 { snap(-a.add / a.mul) } else { 0.0 }).collect();
            Quantisation::ptm(affines.iter().map(|a| a.mul).collect(), bias)
        }
        Basis::Hsh { .. } => {
            Quantisation::unit(affines.iter().map(|a| a.mul).collect(), affines.iter().map(|a| a.add / 255.0).collect())
        }
    };
    let mut details = vec![
        ("type".to_owned(), info.kind.clone()),
        ("colorspace".to_owned(), info.colorspace.clone()),
        ("planes".to_owned(), format!("{} in {} images", kind.nplanes, info.image_count())),
        ("rows".to_owned(), "top-down".to_owned()),
    ];
    if let Some(q) = info.quality {
        details.push(("quality".into(), q.to_string()));
    }
    if !requantised.is_empty() {
        details.push((
            "requantised".into(),
            format!(
                "terms {requantised:?}: the colour channels had different scales and biases, quantised again to one per term"
            ),
        ));
    }
    ReflectanceMap::new(MapParts {
        width: info.width,
        height: info.height,
        basis: kind.basis,
        layout: kind.layout,
        quantisation,
        coefficients,
        albedo,
        source: SourceInfo {
            format: format!("{FORMAT} ({}, {})", info.kind, info.colorspace),
            version: String::new(),
            details,
        },
    })
}

/// A PTM bias that is an integer up to float noise is made exact, as the PTM spec wants integers.
fn snap(bias: f32) -> f32 {
    let r = bias.round();
    if (bias - r).abs() < 1e-3 { r } else { bias }
}

/// A byte → byte table through a plane's values.
fn byte_lut(a: Affine, f: impl Fn(f32) -> u8) -> [u8; 256] {
    std::array::from_fn(|b| f(a.apply(b as u8)))
}

/// One affine covering the values that the feeding planes actually hold.
fn union_affine(material: &Material, feeding: &[(usize, usize)], planes: &[Option<Vec<u8>>]) -> Affine {
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for &(p, _) in feeding {
        let a = plane_affine(material, p);
        let bytes = planes[p].as_deref().unwrap_or_default();
        let (bmin, bmax) = bytes.iter().fold((255u8, 0u8), |(l, h), &b| (l.min(b), h.max(b)));
        for v in [a.apply(bmin), a.apply(bmax)] {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    if !lo.is_finite() {
        return Affine { mul: 0.0, add: 0.0 };
    }
    Affine { mul: (hi - lo) / 255.0, add: lo }
}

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
                let a = map.quantisation().affine(term);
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
    let info = RelightInfo {
        width,
        height,
        format: "jpg".into(),
        kind: if map.basis() == Basis::Ptm { "ptm" } else { "hsh" }.into(),
        colorspace: if write_layout == Layout::Rgb { "rgb" } else { "lrgb" }.into(),
        nplanes: Some(planes.len()),
        quality: Some(u32::from(options.jpeg_quality)),
        materials: vec![Material { scale, bias }],
        pixel_size_in_mm: None,
    };
    let mut files = Vec::with_capacity(jpegs.len() + 1);
    for (name, jpeg) in info.plane_files().into_iter().zip(jpegs) {
        files.push((name, jpeg?));
    }
    files.push(("info.json".to_owned(), info.to_json().into_bytes()));
    Ok(files)
}

impl FormatReader for RelightReader {
    fn name(&self) -> &'static str {
        FORMAT
    }

    fn signatures(&self) -> Vec<String> {
        vec!["a Relight directory: info.json (type ptm or hsh) with plane_N.jpg".into()]
    }

    /// Takes an `info.json` opened as a file, so that its directory is read instead.
    fn probe(&self, head: &[u8]) -> bool {
        let text = String::from_utf8_lossy(head);
        text.trim_start().starts_with('{') && text.contains("\"nplanes\"") && text.contains("\"type\"")
    }

    fn read(&self, _input: &mut dyn BufRead, ctx: &mut ReadContext<'_>) -> Result<ReflectanceMap, ReadError> {
        let dir = Path::new(&ctx.file).parent().map(Path::to_path_buf).filter(|d| self.probe_directory(d));
        match dir {
            Some(dir) => {
                let mut dir_ctx = ReadContext::new(dir.display().to_string(), ctx.limits);
                let map = self.read_directory(&dir, &mut dir_ctx)?;
                ctx.warnings.append(&mut dir_ctx.warnings);
                Ok(map)
            }
            None => Err(ctx.error(unsupported(
                "this is the info.json of a Relight directory; open the directory (or use relight::read_with with its plane images)",
            ))),
        }
    }

    fn probe_directory(&self, dir: &Path) -> bool {
        dir.join("info.json").is_file()
    }

    fn read_directory(&self, dir: &Path, ctx: &mut ReadContext<'_>) -> Result<ReflectanceMap, ReadError> {
        let info_path = dir.join("info.json");
        let info = std::fs::read(&info_path).map_err(|e| ReadError::new(info_path.display().to_string(), e.into()))?;
        read_with(&info, &mut |name| std::fs::read(dir.join(name)), ctx)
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
        std::fs::create_dir_all(path)?;
        for (name, bytes) in files {
            std::fs::write(path.join(name), bytes)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Limits;
    use std::collections::HashMap;

    fn read_files(files: &HashMap<String, Vec<u8>>) -> Result<ReflectanceMap, ReadError> {
        let mut ctx = ReadContext::new("mem", Limits::default());
        let info = files.get("info.json").cloned().unwrap_or_default();
        read_with(
            &info,
            &mut |name| files.get(name).cloned().ok_or_else(|| std::io::ErrorKind::NotFound.into()),
            &mut ctx,
        )
    }

    fn smooth_ptm() -> ReflectanceMap {
        ptm_core::synthetic::from_normals(
            24,
            16,
            |x, y| {
                let (u, v) = ((x as f32 - 12.0) / 30.0, (8.0 - y as f32) / 30.0);
                let z = (1.0 - u * u - v * v).sqrt();
                [u, v, z]
            },
            |x, y| [100 + x as u8 * 4, 200 - y as u8 * 5, 120],
        )
        .unwrap()
    }

    #[test]
    fn lrgb_ptm_round_trips_in_memory_within_jpeg_error() {
        let map = smooth_ptm();
        let files: HashMap<String, Vec<u8>> =
            encode(&map, &WriteOptions { jpeg_quality: 100, ..WriteOptions::default() }).unwrap().into_iter().collect();
        let info = RelightInfo::parse(&files["info.json"]).unwrap();
        assert_eq!((info.kind.as_str(), info.colorspace.as_str(), info.nplanes), ("ptm", "lrgb", Some(9)));
        let back = read_files(&files).unwrap();
        assert_eq!((back.basis(), back.layout()), (Basis::Ptm, Layout::Lrgb));
        // The bytes were written unchanged, so scale and bias come back (biases snapped to integers).
        assert_eq!(back.quantisation(), map.quantisation());
        let worst = map
            .planes()
            .iter()
            .chain(map.albedo())
            .zip(back.planes().iter().chain(back.albedo()))
            .map(|(a, b)| a.iter().zip(b).map(|(x, y)| x.abs_diff(*y)).max().unwrap_or(0))
            .max()
            .unwrap_or(0);
        assert!(worst <= 4, "JPEG quality 100 moved a byte by {worst}");
    }

    #[test]
    fn relight_ptm_order_is_reordered_to_hp() {
        // One pixel per plane value: a 1 × 1 lrgb ptm whose relight planes 3..8 are 10, 20, … 60.
        let info = r#"{"width": 1, "height": 1, "format": "jpg", "type": "ptm", "colorspace": "lrgb", "nplanes": 9,
            "materials": [{"scale": [1,1,1,1,1,1,1,1,1], "bias": [0,0,0,0,0,0,0,0,0]}]}"#;
        let info = RelightInfo::parse(info.as_bytes()).unwrap();
        let kind = describe(&info).unwrap();
        let planes: Vec<Vec<u8>> = [200, 100, 50, 10, 20, 30, 40, 50, 60].iter().map(|&b| vec![b]).collect();
        let map = assemble(&info, kind, planes, 1).unwrap();
        // HP a0 = x² = relight term 3 (plane 6), a5 = 1 = relight term 0 (plane 3).
        let bytes: Vec<u8> = map.planes().iter().map(|p| p[0]).collect();
        assert_eq!(bytes, [40, 60, 50, 20, 30, 10]);
        assert_eq!(map.albedo_at(0, 0), [200, 100, 50]);
    }

    #[test]
    fn different_channel_quantisation_is_merged_per_term() {
        let info = r#"{"width": 2, "height": 1, "type": "hsh", "colorspace": "rgb", "nplanes": 3,
            "materials": [{"scale": [1, 2, 0.5], "bias": [0, 0.5, 0.25]}]}"#;
        let info = RelightInfo::parse(info.as_bytes()).unwrap();
        let kind = describe(&info).unwrap();
        let planes = vec![vec![0, 255], vec![10, 250], vec![128, 3]];
        let original: Vec<[f32; 2]> =
            (0..3).map(|p| [0, 1].map(|i| plane_affine(&info.materials[0], p).apply(planes[p][i]))).collect();
        let map = assemble(&info, kind, planes, 2).unwrap();
        assert_eq!(map.basis(), Basis::Hsh { order: 1 });
        let a = map.quantisation().affine(0);
        for (c, values) in original.iter().enumerate() {
            for (i, v) in values.iter().enumerate() {
                let got = a.apply(map.plane(c, 0)[i]);
                assert!((got - v).abs() <= 0.5 * a.mul + 1e-3, "channel {c} pixel {i}: {got} vs {v}");
            }
        }
        assert!(map.source().details.iter().any(|(k, _)| k == "requantised"));
    }

    #[test]
    fn refused_types_say_why() {
        for (kind, cs, needle) in [
            ("rbf", "mrgb", "type \"rbf\" is not read yet"),
            ("bilinear", "mrgb", "type \"bilinear\""),
            ("sh", "rgb", "spherical harmonics"),
            ("ptm", "ycc", "colour space \"ycc\""),
            ("zzz", "rgb", "unknown type"),
        ] {
            let json = format!(
                r#"{{"width": 1, "height": 1, "type": "{kind}", "colorspace": "{cs}", "nplanes": 9, "materials": [{{"scale": [], "bias": []}}]}}"#
            );
            let files = HashMap::from([("info.json".to_owned(), json.into_bytes())]);
            let e = read_files(&files).unwrap_err().to_string();
            assert!(e.contains(needle), "{kind}/{cs}: {e}");
        }
    }

    #[test]
    fn bad_info_and_planes_give_clean_errors() {
        let files = HashMap::from([("info.json".to_owned(), b"{\"width\": 2,\n \"height\": }".to_vec())]);
        assert!(read_files(&files).unwrap_err().to_string().contains("info.json line 2"));
        let mut files: HashMap<String, Vec<u8>> =
            encode(&smooth_ptm(), &WriteOptions::default()).unwrap().into_iter().collect();
        files.remove("plane_2.jpg");
        let e = read_files(&files).unwrap_err();
        assert_eq!(e.file, "mem/plane_2.jpg");
        files.insert("plane_2.jpg".into(), files["plane_0.jpg"][..100].to_vec());
        assert!(read_files(&files).unwrap_err().to_string().contains("plane_2.jpg: cannot decode"));
        let mut info = RelightInfo::parse(&files["info.json"]).unwrap();
        info.width = 100_000;
        info.height = 100_000;
        files.insert("info.json".into(), info.to_json().into_bytes());
        assert!(matches!(read_files(&files).unwrap_err().kind, ReadErrorKind::TooLarge { .. }));
    }
}
