//! `ptm effects`: every effect with its parameters, ranges and defaults, from the descriptors.

use anyhow::Result;
use ptm_transforms::{EffectRegistry, Locality, ParamKind};

/// Arguments of `ptm effects`.
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    plugins: super::plugins::PluginArgs,
}

/// Prints the list.
pub fn run(args: Args) -> Result<()> {
    crate::out!("{}", listing(&args.plugins.registry()?));
    Ok(())
}

/// The listing of every effect of `registry`.
pub fn listing(registry: &EffectRegistry) -> String {
    let mut s = String::new();
    for (i, effect) in registry.iter().enumerate() {
        let info = effect.info();
        let mut traits = vec![if info.follows_light { "follows the light" } else { "ignores the light" }];
        if info.locality == Locality::Neighbourhood {
            traits.push("needs neighbourhoods");
        }
        let default = if i == 0 { ", the default" } else { "" };
        s += &format!("{} — {} ({}{default})\n    {}\n", info.name, info.label, traits.join(", "), info.description);
        for p in &info.params {
            let step = match p.kind {
                ParamKind::Float { step, .. } => format!(", step {step}"),
                _ => String::new(),
            };
            s += &format!(
                "    --param {}=…  {}: {} [{}{step}; default {}]\n",
                p.name,
                p.label,
                p.description,
                p.range_text(),
                p.default
            );
        }
    }
    s
}
