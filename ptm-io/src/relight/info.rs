//! The `info.json` of the Relight web format (docs/formats.md §4; keys as Relight's `saveJSON`
//! writes them and OpenLIME's `ShaderRTI.init` reads them).

use serde::{Deserialize, Serialize};

/// The parsed `info.json`. Only the keys this project reads or writes are kept.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RelightInfo {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// The plane images' file suffix ("jpg"; OpenLIME uses it as the layout suffix).
    #[serde(default = "default_format")]
    pub format: String,
    /// The basis: "ptm", "hsh", "sh", "rbf", "bilinear", "dmd" ("lptm" is accepted as ptm + lrgb).
    #[serde(rename = "type")]
    pub kind: String,
    /// "rgb", "lrgb", "ycc", "mrgb" or "mycc".
    #[serde(default)]
    pub colorspace: String,
    /// Coefficient planes (three per image).
    #[serde(default)]
    pub nplanes: Option<usize>,
    /// For `mycc`: the planes of Y, and of the two chroma channels (the first `yccplanes[1]`
    /// groups of three planes are Y, Co, Cg; the rest are Y only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yccplanes: Option<[usize; 3]>,
    /// For `rbf`: the capture's light directions, x, y, z each.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lights: Option<Vec<f32>>,
    /// For `rbf`: the width of Relight's Gaussian interpolation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma: Option<f32>,
    /// For `bilinear`: the side of the octahedral grid of sample lights.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resolution: Option<u32>,
    /// For `rbf` and `bilinear`: the PCA basis, one byte per plane (mean first), sample light
    /// and colour channel: index (p · samples + light) · 3 + channel. Older directories keep it
    /// in `materials.bin` instead.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub basis: Option<Vec<u8>>,
    /// The JPEG quality the planes were written with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quality: Option<u32>,
    /// One set of per-plane scale and bias (more than one needs `segments.png`, refused here).
    #[serde(default)]
    pub materials: Vec<Material>,
    /// Physical pixel size, if the capture was calibrated.
    #[serde(default, rename = "pixelSizeInMM", skip_serializing_if = "Option::is_none")]
    pub pixel_size_in_mm: Option<f64>,
}

/// Per-plane dequantisation: coefficient = (byte / 255 − bias) · scale.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// For `rbf` and `bilinear`: how PCA basis bytes map to weights, (byte − 127) / range.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub range: Option<Vec<f32>>,
    /// One scale per plane.
    pub scale: Vec<f32>,
    /// One bias per plane.
    pub bias: Vec<f32>,
}

fn default_format() -> String {
    "jpg".to_owned()
}

impl RelightInfo {
    /// The `info.json` of `nplanes` JPEG coefficient planes of a `width` × `height` map, as our
    /// writers write it: the fields every basis sets, the sampled bases' light fields unset.
    pub(crate) fn for_planes(
        (width, height): (u32, u32),
        (kind, colorspace): (&str, &str),
        nplanes: usize,
        quality: u8,
        materials: Vec<Material>,
    ) -> Self {
        Self {
            width,
            height,
            format: "jpg".into(),
            kind: kind.into(),
            colorspace: colorspace.into(),
            nplanes: Some(nplanes),
            yccplanes: None,
            lights: None,
            sigma: None,
            resolution: None,
            basis: None,
            quality: Some(u32::from(quality)),
            materials,
            pixel_size_in_mm: None,
        }
    }

    /// Parses `info.json`; the error says the line and column.
    pub fn parse(bytes: &[u8]) -> Result<Self, String> {
        serde_json::from_slice(bytes).map_err(|e| format!("info.json line {}, column {}: {e}", e.line(), e.column()))
    }

    /// The JSON text, keys in the order Relight writes them.
    pub fn to_json(&self) -> String {
        // Serialising plain structs of numbers and strings cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_default() + "\n"
    }

    /// The coefficient planes: `nplanes`, or the sum of `yccplanes` for `mycc`.
    pub fn plane_count(&self) -> Option<usize> {
        match (self.colorspace.as_str(), self.yccplanes) {
            ("mycc", Some([y, a, b])) => y.checked_add(a)?.checked_add(b),
            _ => self.nplanes,
        }
    }

    /// How many plane images there are: ⌈planes / 3⌉.
    pub fn image_count(&self) -> usize {
        self.plane_count().unwrap_or(0).div_ceil(3)
    }

    /// The plane images' file names, in order: `plane_0.jpg`, `plane_1.jpg`, …
    pub fn plane_files(&self) -> Vec<String> {
        (0..self.image_count()).map(|j| format!("plane_{j}.{}", self.format)).collect()
    }
}
