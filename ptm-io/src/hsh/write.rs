//! The `.hsh` writer: any HSH map as RTIViewer reads it.

use std::io::Write;

use ptm_core::ReflectanceMap;

use crate::hsh_body::{UnitRgb, write_interleaved};
use crate::{FormatWriter, WriteErrorKind, WriteOptions};

/// Writes HSH maps as `.hsh` files.
pub struct HshWriter;

impl FormatWriter for HshWriter {
    fn name(&self) -> &'static str {
        "hsh"
    }

    fn description(&self) -> &'static str {
        "RTIViewer .hsh (binary header) with hemispherical harmonics (HSH maps only)"
    }

    fn write(&self, map: &ReflectanceMap, out: &mut dyn Write, _options: &WriteOptions) -> Result<(), WriteErrorKind> {
        let hsh = UnitRgb::from_map(map, self.name())?;
        let order = (hsh.terms as f64).sqrt().round() as i32;
        out.write_all(b"#HSH written by ptm\n")?;
        for v in [map.width() as i32, map.height() as i32, 3, order] {
            out.write_all(&v.to_le_bytes())?;
        }
        let max: Vec<f32> = hsh.scale.iter().zip(&hsh.bias).map(|(s, b)| s + b).collect();
        for v in hsh.bias.iter().chain(&max) {
            out.write_all(&v.to_le_bytes())?;
        }
        write_interleaved(out, &hsh.planes, map.width(), map.height())?;
        Ok(())
    }
}
