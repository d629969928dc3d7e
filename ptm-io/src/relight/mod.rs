//! The Relight web format (docs/formats.md §4): a directory holding `info.json` and plane images
//! `plane_0.jpg … plane_{J−1}.jpg`, each an ordinary top-down RGB JPEG carrying three coefficient
//! planes. OpenLIME shows these directories in the browser.
//!
//! Read and written: types `ptm` (colour spaces `rgb` and `lrgb`; "lptm" is taken as `ptm` +
//! `lrgb`), `hsh` and `sh` (`rgb`, `lrgb`, and `ycc`, also written by the `relight-ycc`
//! writer), and the PCA types `rbf` and `bilinear` (`mrgb`, with one material or several
//! segmented by `segments.png`; `mycc` is read and written as `mrgb`). Refused with the reason:
//! `dmd` and `neural`.
//!
//! A plane's value is 255 · (byte / 255 − bias) · scale on the 0..255 scale (Relight's
//! `Material::dequantize`), one scale and bias per plane, and the model keeps them per plane
//! ([`ptm_core::Quantisation::per_plane`]): reading never quantises again. The base colour of
//! `lrgb` is taken as raw bytes, as Relight's own renderer does (docs/rti-formats.md gives
//! OpenLIME's different reading).
//!
//! Reading (`read.rs`) makes no file-system assumption: [`read_with`] takes the bytes of
//! `info.json` and a function that hands over any named file, so the browser build can pass
//! files held in memory; the directory reader reads only regular files, each with a size cap.
//! Writing (`write.rs`): [`encode`] returns the files to write as names and bytes, and the
//! directory writer builds the new directory beside the old one and swaps it in whole.

mod info;
mod layout;
mod read;
mod write;

use ptm_core::{Affine, Basis, Layout};

pub use info::{Material, RelightInfo};
pub use layout::{HP_TERM_OF_RELIGHT, PlaneRole, plane_roles};
pub use read::{RelightReader, read_with};
pub use write::{RelightWriter, RelightYccWriter, encode, encode_ycc};

/// The format's name in messages.
const FORMAT: &str = "Relight web format";

/// The colour space of a Relight map, as it bears on reading it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Space {
    /// Each term has planes for R, G, B.
    Rgb,
    /// Three base-colour planes, then one luminance plane per term.
    Lrgb,
    /// Planes 3k are the luma Y of term k; planes 1 and 2 a constant chroma (Cb, Cr); the other
    /// planes are unused (Relight's `Rti::render`, case YCC).
    Ycc,
    /// PCA planes shared by R, G, B, with weights per channel.
    Mrgb,
    /// PCA planes in Y, Co, Cg: the first `interleaved` groups of three are (Y, Co, Cg), the
    /// rest are Y.
    Mycc {
        /// Groups of three interleaved planes.
        interleaved: usize,
    },
}

/// What an `info.json` describes, in model terms.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Kind {
    pub(crate) basis: Basis,
    pub(crate) layout: Layout,
    pub(crate) space: Space,
    /// Terms per coefficient channel present in the files (for PCA maps: the planes + 1).
    pub(crate) terms: usize,
    pub(crate) nplanes: usize,
    /// Materials (PCA maps only; more than one are segmented by `segments.png`).
    pub(crate) materials: usize,
}

/// The 0..255 value of a Relight plane's byte: 255 · (byte / 255 − bias) · scale.
fn plane_affine(m: &Material, p: usize) -> Affine {
    Affine { mul: m.scale[p], add: -255.0 * m.bias[p] * m.scale[p] }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Limits;
    use crate::{ReadContext, ReadError, WriteOptions};
    use ptm_core::ReflectanceMap;
    use std::collections::HashMap;

    pub(super) fn read_files(files: &HashMap<String, Vec<u8>>) -> Result<ReflectanceMap, ReadError> {
        let mut ctx = ReadContext::new("mem", Limits::default());
        let info = files.get("info.json").cloned().unwrap_or_default();
        read_with(
            &info,
            &mut |name| files.get(name).cloned().ok_or_else(|| std::io::ErrorKind::NotFound.into()),
            &mut ctx,
        )
    }

    pub(super) fn smooth_ptm() -> ReflectanceMap {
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
}
