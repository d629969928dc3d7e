//! The `ptm-viewer` binary: parses the command line and runs [`ptm_viewer::ViewerApp`].

use std::path::PathBuf;

use anyhow::{Context as _, bail};
use ptm_viewer::{ViewerApp, ViewerOptions};

const USAGE: &str = "\
usage: ptm-viewer [FILE]... [--effect NAME] [--param NAME=VALUE]... [--light LU,LV] [--no-restore]
                  [--plugin PATH]... [--plugin-dir DIR] [--python-effect FILE.py]...
                  [--size WxH] [--screenshot OUT.png] [--with-annotations]
       ptm-viewer --bench [--side N] [--moves N] [--runs N] [--size WxH]

  FILE               a map to open (PTM, RTI/HSH, Relight directory); several open one after
                     the other (the last one read stays); none: the last session, else the
                     built-in sample
  --effect NAME      the effect to show (`ptm effects` lists them)
  --param NAME=VALUE a parameter of that effect (repeatable), e.g. --param ks=0.7
  --light LU,LV      the light direction, e.g. --light 0.5,-0.3
  --no-restore       do not restore the last session
  --screenshot OUT   render the first view, save a screenshot of the window as PNG, exit
  --with-annotations draw the image's annotations and scale bar into snapshots (the default
                     of 'In snapshots') and into the --screenshot, which otherwise has none
  --plugin PATH      load an effect plugin, or every plugin in a directory (repeatable);
                     the entries of PTM_PLUGIN_PATH are loaded too
  --plugin-dir DIR   load every plugin in a directory
  --python-effect FILE.py
                     add the effects FILE.py defines with @ptm.effect (repeatable; a build
                     with the cargo feature `python`, docs/python.md); Python runs each
                     frame under the GIL, much slower than the built-in effects
  --size WxH         window (or benchmark view) size in points, default 1280x800
  --bench            time light moves, the first view of the heavy effects, and the first
                     Specular chosen by command in the headless viewer (RUNS fresh maps,
                     default 5) on a SIDE x SIDE LRGB map (default 4096) and exit";

#[derive(Default)]
struct Args {
    files: Vec<PathBuf>,
    effect: Option<String>,
    params: Vec<String>,
    light: Option<ptm_core::Light>,
    no_restore: bool,
    screenshot: Option<PathBuf>,
    with_annotations: bool,
    plugins: Vec<PathBuf>,
    plugin_dir: Option<PathBuf>,
    python_effects: Vec<PathBuf>,
    size: Option<[f32; 2]>,
    bench: bool,
    side: Option<u32>,
    moves: Option<usize>,
    runs: Option<usize>,
}

fn parse_args() -> anyhow::Result<Args> {
    let mut args = Args::default();
    let mut it = std::env::args_os().skip(1);
    while let Some(arg) = it.next() {
        let mut value = |name: &str| it.next().with_context(|| format!("{name} needs a value\n{USAGE}"));
        match arg.to_str() {
            Some("--screenshot") => args.screenshot = Some(value("--screenshot")?.into()),
            Some("--plugin") => args.plugins.push(value("--plugin")?.into()),
            Some("--plugin-dir") => args.plugin_dir = Some(value("--plugin-dir")?.into()),
            Some("--python-effect") => args.python_effects.push(value("--python-effect")?.into()),
            Some("--size") => {
                let text = value("--size")?.to_string_lossy().into_owned();
                let (w, h) = text.split_once('x').with_context(|| format!("--size {text}: expected WxH"))?;
                args.size = Some([w.parse().context("--size width")?, h.parse().context("--size height")?]);
            }
            Some("--effect") => args.effect = Some(value("--effect")?.to_string_lossy().into_owned()),
            Some("--param") => args.params.push(value("--param")?.to_string_lossy().into_owned()),
            Some("--light") => {
                let text = value("--light")?.to_string_lossy().into_owned();
                let (lu, lv) = text.split_once(',').with_context(|| format!("--light {text}: expected LU,LV"))?;
                let (lu, lv): (f32, f32) = (
                    lu.trim().parse().with_context(|| format!("--light {text}: lu"))?,
                    lv.trim().parse().with_context(|| format!("--light {text}: lv"))?,
                );
                anyhow::ensure!(lu * lu + lv * lv <= 1.0 + 1e-4, "--light {text}: (lu, lv) must lie in the unit disc");
                args.light = Some(ptm_core::Light::new(lu, lv));
            }
            Some("--no-restore") => args.no_restore = true,
            Some("--with-annotations") => args.with_annotations = true,
            Some("--bench") => args.bench = true,
            Some("--side") => args.side = Some(value("--side")?.to_string_lossy().parse().context("--side")?),
            Some("--runs") => args.runs = Some(value("--runs")?.to_string_lossy().parse().context("--runs")?),
            Some("--moves") => args.moves = Some(value("--moves")?.to_string_lossy().parse().context("--moves")?),
            Some("-h" | "--help") => {
                println!("{USAGE}");
                std::process::exit(0);
            }
            Some(flag) if flag.starts_with("--") => bail!("unknown option {flag}\n{USAGE}"),
            _ => args.files.push(PathBuf::from(&arg)),
        }
    }
    Ok(args)
}

/// The entries of `PTM_PLUGIN_PATH` (libraries or directories), as every ptm program reads them.
#[cfg(feature = "plugins")]
fn plugins_from_env() -> Vec<PathBuf> {
    ptm_transforms::plugin_host::paths_from_env()
}

#[cfg(not(feature = "plugins"))]
fn plugins_from_env() -> Vec<PathBuf> {
    Vec::new()
}

/// The effects of the `--python-effect` files, as `ptm render --python-effect` loads them.
#[cfg(feature = "python")]
fn python_effects(files: &[PathBuf]) -> anyhow::Result<Vec<std::sync::Arc<dyn ptm_transforms::Effect>>> {
    Ok(ptm_python::embed::load_files(files)?.into_iter().map(|(_, effect)| effect).collect())
}

#[cfg(not(feature = "python"))]
fn python_effects(files: &[PathBuf]) -> anyhow::Result<Vec<std::sync::Arc<dyn ptm_transforms::Effect>>> {
    anyhow::ensure!(
        files.is_empty(),
        "--python-effect needs a viewer built with the cargo feature `python` (docs/python.md)"
    );
    Ok(Vec::new())
}

fn bench(args: &Args) -> anyhow::Result<()> {
    let side = args.side.unwrap_or(4096);
    let view = args.size.unwrap_or([1280.0, 800.0]);
    let moves = args.moves.unwrap_or(40);
    println!(
        "light move on a {side} × {side} LRGB map in a {} × {} view, {moves} moves per case, {} threads",
        view[0],
        view[1],
        rayon::current_num_threads()
    );
    for case in ptm_viewer::bench::light_moves(side, view, moves).map_err(anyhow::Error::msg)? {
        let (min, max) = (case.millis[0], case.millis[case.millis.len() - 1]);
        println!(
            "{:>4}: {} × {} output pixels (step {}): median {:.2} ms, range {:.2}–{:.2} ms, {:.0} moves/s",
            case.view,
            case.output[0],
            case.output[1],
            case.step,
            case.median(),
            min,
            max,
            1000.0 / case.median()
        );
    }
    let runs = args.runs.unwrap_or(5);
    let size = ptm_viewer::sample::DEFAULT_SAMPLE_SIZE;
    let mut sample_ms: Vec<f64> = (0..3)
        .map(|_| {
            let started = std::time::Instant::now();
            std::hint::black_box(ptm_viewer::sample::generate(size)).map(|_| started.elapsed().as_secs_f64() * 1000.0)
        })
        .collect::<Result<_, _>>()?;
    sample_ms.sort_by(f64::total_cmp);
    println!("the built-in sample, {size} × {size}: {:.0}–{:.0} ms (3 runs)", sample_ms[0], sample_ms[2]);

    println!("first Specular chosen by command in the headless viewer ({runs} fresh maps):");
    let mut totals = Vec::new();
    for (k, run) in ptm_viewer::bench::first_effect_by_command(side, view, "specular", runs)
        .map_err(anyhow::Error::msg)?
        .iter()
        .enumerate()
    {
        println!("  run {}: {:.0} ms to the frame (normals {:.0} ms)", k + 1, run.total_ms, run.normals_ms);
        totals.push(run.total_ms);
    }
    totals.sort_by(f64::total_cmp);
    if let (Some(min), Some(max)) = (totals.first(), totals.last()) {
        println!("  median {:.0} ms, range {min:.0}–{max:.0} ms", totals[totals.len() / 2]);
    }
    let heavy = ["specular", "environment", "normal-usm"];
    println!("first view of an effect on a fresh {side} × {side} map, fitted (preparation + render):");
    for case in ptm_viewer::bench::first_views(side, view, &heavy).map_err(anyhow::Error::msg)? {
        println!("{:>12}: first {:.0} ms, switching back {:.1} ms", case.effect, case.first_ms, case.back_ms);
    }
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let args = parse_args()?;
    if args.bench {
        return bench(&args);
    }
    if let Some(out) = &args.screenshot {
        // Do not report an old file as this run's screenshot.
        let _ = std::fs::remove_file(out);
    }
    let size = args.size.unwrap_or([1280.0, 800.0]);
    let mut plugins = plugins_from_env();
    plugins.extend(args.plugins);
    let annotations =
        ptm_viewer::annotations::AnnotationOverlay::from_command_line(args.with_annotations, args.screenshot.is_some());
    let extra_effects = python_effects(&args.python_effects)?;
    let options = ViewerOptions {
        files: args.files,
        effect: args.effect,
        params: args.params,
        light: args.light,
        // A screenshot run shows what its command line says, not the last session.
        no_restore: args.no_restore || args.screenshot.is_some(),
        preferences_path: ptm_viewer::platform::default_preferences_path(),
        plugins,
        plugin_dir: args.plugin_dir,
        screenshot: args.screenshot.clone(),
        extra_effects,
        ..ViewerOptions::default()
    };
    let native = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_title("ptm viewer")
            .with_inner_size(size)
            .with_drag_and_drop(true),
        ..eframe::NativeOptions::default()
    };
    eframe::run_native(
        "ptm viewer",
        native,
        Box::new(|cc| {
            let mut app = ViewerApp::new(&cc.egui_ctx, options);
            app.add_overlay(Box::new(annotations));
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| anyhow::anyhow!("the window could not run: {e}"))?;
    if let Some(out) = &args.screenshot {
        anyhow::ensure!(out.exists(), "no screenshot was written to {}", out.display());
    }
    Ok(())
}
