//! `ptm render FILE --light LU,LV [--effect NAME] [--param KEY=VALUE ...] [--env IMAGE] -o OUT.png`.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use ptm_core::Light;
use ptm_transforms::{EffectRegistry, Frame, ParamKind, Params, Region, Renderer};

/// Arguments of `ptm render`.
#[derive(clap::Args)]
pub struct Args {
    /// The file to relight.
    file: PathBuf,
    /// The light direction as LU,LV (right, up), each in −1..1.
    #[arg(long, value_parser = parse_light, allow_hyphen_values = true, default_value = "0,0")]
    light: Light,
    /// The effect (see `ptm effects`).
    #[arg(long, default_value = "directional")]
    effect: String,
    /// An effect parameter as KEY=VALUE; repeat for several.
    #[arg(long = "param", value_name = "KEY=VALUE")]
    params: Vec<String>,
    /// An image to use as the environment map (sets the effect's path parameter).
    #[arg(long, value_name = "IMAGE")]
    env: Option<PathBuf>,
    /// The PNG to write.
    #[arg(short, long)]
    output: PathBuf,
    /// Annotations to draw over the render (RON, as the viewer saves them beside the image).
    #[arg(long, value_name = "FILE.ron")]
    annotations: Option<PathBuf>,
    #[command(flatten)]
    plugins: super::plugins::PluginArgs,
    /// A Python file whose `@ptm.effect` functions become effects (docs/python.md); repeatable.
    #[cfg(feature = "python")]
    #[arg(long = "python-effect", value_name = "FILE.py")]
    python_effects: Vec<PathBuf>,
}

/// Parses "LU,LV".
pub fn parse_light(text: &str) -> Result<Light, String> {
    let (u, v) = text.split_once(',').ok_or_else(|| format!("expected LU,LV such as 0.3,-0.5, found '{text}'"))?;
    let parse = |s: &str| s.trim().parse::<f32>().map_err(|_| format!("'{s}' is not a number"));
    let (u, v) = (parse(u)?, parse(v)?);
    if !(u.is_finite() && v.is_finite()) || u * u + v * v > 1.0 + 1e-6 {
        return Err(format!("the light ({u}, {v}) must lie inside the unit circle (lu² + lv² ≤ 1)"));
    }
    Ok(Light::new(u, v))
}

/// Parses KEY=VALUE pairs against an effect's descriptors.
pub fn parse_params(registry: &EffectRegistry, effect: &str, pairs: &[String]) -> Result<Params> {
    let effect = registry.lookup(effect)?;
    let info = effect.info();
    let mut params = Params::default();
    for pair in pairs {
        let (key, value) = pair.split_once('=').with_context(|| format!("--param takes KEY=VALUE, found '{pair}'"))?;
        let desc = info.param(key.trim()).ok_or_else(|| ptm_transforms::EffectError::UnknownParam {
            effect: info.name.clone(),
            name: key.trim().to_owned(),
            known: info.params.iter().map(|d| d.name.clone()).collect(),
        })?;
        params.set(desc.name.clone(), desc.parse(&info.name, value)?);
    }
    Ok(params)
}

/// Relights the file and writes the PNG.
pub fn run(args: Args) -> Result<()> {
    let mut inputs = vec![&args.file];
    inputs.extend(&args.env);
    inputs.extend(&args.plugins.plugins);
    inputs.extend(&args.plugins.plugin_dirs);
    super::refuse_overwrite(&args.output, &inputs)?;
    #[cfg_attr(not(feature = "python"), allow(unused_mut))]
    let mut registry = args.plugins.registry()?;
    #[cfg(feature = "python")]
    ptm_python::embed::register_files(&mut registry, &args.python_effects)?;
    let mut params = parse_params(&registry, &args.effect, &args.params)?;
    if let Some(env) = &args.env {
        let info = registry.lookup(&args.effect)?.info();
        let Some(desc) = info.params.iter().find(|d| d.kind == ParamKind::Path) else {
            bail!("effect '{}' takes no image, so --env does not apply", info.name);
        };
        params.set(desc.name.clone(), ptm_transforms::ParamValue::Path(env.display().to_string()));
    }
    let annotations = args.annotations.as_deref().map(ptm_annotate::Annotations::load).transpose()?;
    let map = Arc::new(super::open_map(&args.file)?);
    let renderer = Renderer::new(registry.lookup(&args.effect)?.clone(), Arc::clone(&map), &params)?;
    let region = Region::full(&map);
    let mut rgba = renderer.render(&Frame { light: args.light, region })?;
    if let Some(warning) = renderer.take_warning() {
        eprintln!("ptm: warning: {warning}");
    }
    if let Some(set) = &annotations {
        let (w, h) = (region.output_width(), region.output_height());
        let placement = ptm_annotate::raster::Placement::region(region.x, region.y, region.step);
        ptm_annotate::raster::draw(
            set,
            &mut rgba,
            w,
            h,
            &ptm_annotate::raster::Options { placement, ..Default::default() },
        );
    }
    super::save_png(&args.output, region.output_width(), region.output_height(), &rgba)
}
