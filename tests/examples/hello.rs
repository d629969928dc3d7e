//! "Hello world" of the ptm libraries, like the seed paper's appendix: open a PTM, relight it
//! with a directional light, save a PNG.
//!
//! `cargo run -p ptm-tests --example hello -- tests/fixtures/encoded-8x5/LRGB.ptm hello.png`

use std::sync::Arc;

use ptm_core::Light;
use ptm_transforms::{EffectRegistry, Frame, Params, Region, Renderer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let (Some(input), Some(output)) = (args.next(), args.next()) else {
        return Err("usage: hello INPUT.ptm OUTPUT.png".into());
    };

    // Open: the reader is chosen by what the file's header says.
    let map = Arc::new(ptm_io::open(&input)?.map);

    // Relight: the directional effect, light from the upper right (lu, lv = right, up).
    let effects = EffectRegistry::with_builtins();
    let renderer = Renderer::new(effects.lookup("directional")?.clone(), Arc::clone(&map), &Params::default())?;
    let rgba = renderer.render(&Frame { light: Light::new(0.5, 0.5), region: Region::full(&map) })?;

    // Save: RGBA8, rows top-down.
    image::RgbaImage::from_raw(map.width(), map.height(), rgba).ok_or("image size")?.save(&output)?;
    println!("{input}: {} × {} relit into {output}", map.width(), map.height());
    Ok(())
}
