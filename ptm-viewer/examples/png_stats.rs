//! Checks that a screenshot is not blank: prints its size and how many distinct colours it
//! has, and fails when it has fewer than `--min-colours` (default 64). With
//! `--centre-not-background` it also fails when the window's centre shows the empty image
//! area's background (grey 24): the map is not on screen. `scripts/viewer-smoke.sh` runs it on
//! the Xvfb screenshots of the viewer. With `--differs-from OTHER.png` it also fails unless at
//! least `--min-changed N` pixels (default 2000) differ from OTHER's: an event had the effect
//! it should (a click moved the light, F1 opened the help, `+` zoomed).

/// The image area's colour where no map is drawn (`ui.rs`).
const BACKGROUND: [u8; 3] = [24, 24, 24];

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let file = args.next().ok_or_else(|| {
        anyhow::anyhow!(
            "usage: png_stats FILE.png [--min-colours N] [--centre-not-background] [--differs-from OTHER.png \
                 [--min-changed N]]"
        )
    })?;
    let mut min_colours = 64usize;
    let mut centre_check = false;
    let mut other: Option<String> = None;
    let mut min_changed = 2000usize;
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--min-colours" => {
                min_colours = args.next().ok_or_else(|| anyhow::anyhow!("--min-colours needs a number"))?.parse()?
            }
            "--centre-not-background" => centre_check = true,
            "--differs-from" => {
                other = Some(args.next().ok_or_else(|| anyhow::anyhow!("--differs-from needs a file"))?)
            }
            "--min-changed" => {
                min_changed = args.next().ok_or_else(|| anyhow::anyhow!("--min-changed needs a number"))?.parse()?
            }
            other => anyhow::bail!("unknown option {other}"),
        }
    }
    let image = image::open(&file).map_err(|e| anyhow::anyhow!("{file}: {e}"))?.to_rgba8();
    let colours: std::collections::HashSet<[u8; 4]> = image.pixels().map(|p| p.0).collect();
    let centre = image.get_pixel(image.width() / 2, image.height() / 2).0;
    println!(
        "{file}: {} × {}, {} distinct colours, centre {:?}",
        image.width(),
        image.height(),
        colours.len(),
        &centre[..3]
    );
    anyhow::ensure!(colours.len() >= min_colours, "{file} looks blank: {} colours < {min_colours}", colours.len());
    if centre_check {
        anyhow::ensure!(centre[..3] != BACKGROUND, "{file}: the centre shows no map (the empty image area)");
    }
    if let Some(other) = other {
        let before = image::open(&other).map_err(|e| anyhow::anyhow!("{other}: {e}"))?.to_rgba8();
        anyhow::ensure!(before.dimensions() == image.dimensions(), "{file} and {other} differ in size");
        let changed = image.pixels().zip(before.pixels()).filter(|(a, b)| a.0[..3] != b.0[..3]).count();
        println!("{file}: {changed} pixels differ from {other}");
        anyhow::ensure!(changed >= min_changed, "{file}: only {changed} pixels differ from {other} (< {min_changed})");
    }
    Ok(())
}
