//! The `.rti` writer: any HSH map as RTIViewer reads it.

use std::io::Write;

use ptm_core::ReflectanceMap;

use crate::hsh_body::{UnitRgb, write_f32s, write_interleaved};
use crate::{FormatWriter, WriteErrorKind, WriteOptions};

/// Writes HSH maps as Universal RTI files, as RTIViewer reads them.
pub struct RtiWriter;

impl FormatWriter for RtiWriter {
    fn name(&self) -> &'static str {
        "rti"
    }

    fn description(&self) -> &'static str {
        "Universal RTI (.rti) with hemispherical harmonics, as RTIViewer reads it (HSH maps only)"
    }

    fn write(&self, map: &ReflectanceMap, out: &mut dyn Write, _options: &WriteOptions) -> Result<(), WriteErrorKind> {
        let hsh = UnitRgb::from_map(map, self.name())?;
        // CR/LF as the URTI draft asks and as the real files have (docs/formats.md §3.2).
        write!(out, "#HSH1.2\r\n3\r\n{} {} 3\r\n{} 2 1\r\n", map.width(), map.height(), hsh.terms)?;
        write_f32s(out, &hsh.scale)?;
        write_f32s(out, &hsh.bias)?;
        write_interleaved(out, &hsh.planes, map.width(), map.height())?;
        Ok(())
    }
}
