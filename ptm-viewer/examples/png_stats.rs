//! Checks that a screenshot is not blank: prints its size and how many distinct colours it
//! has, and fails when it has fewer than `--min-colours` (default 64). `scripts/test.sh` runs it
//! on the Xvfb screenshot of the viewer.

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let file = args.next().ok_or_else(|| anyhow::anyhow!("usage: png_stats FILE.png [--min-colours N]"))?;
    let min_colours: usize = match (args.next().as_deref(), args.next()) {
        (Some("--min-colours"), Some(n)) => n.parse()?,
        _ => 64,
    };
    let image = image::open(&file).map_err(|e| anyhow::anyhow!("{file}: {e}"))?.to_rgba8();
    let colours: std::collections::HashSet<[u8; 4]> = image.pixels().map(|p| p.0).collect();
    println!("{file}: {} × {}, {} distinct colours", image.width(), image.height(), colours.len());
    anyhow::ensure!(colours.len() >= min_colours, "{file} looks blank: {} colours < {min_colours}", colours.len());
    Ok(())
}
