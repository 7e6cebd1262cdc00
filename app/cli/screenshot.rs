//! `groot screenshot`: every inspector panel rendered headlessly to PNG.

use std::path::PathBuf;

use clap::Args;

use crate::inspector::{demo_paths, headless};

#[derive(Args, Debug)]
pub struct ScreenshotArgs {
    /// Folder the PNGs go to (one per panel: explorer.png, spectrum.png, rollout.png,
    /// dataset.png, returns.png).
    #[arg(long, default_value = "screenshots")]
    out: PathBuf,
    /// Run directory to open (default: the bundled demo's).
    #[arg(long)]
    ckpt: Option<PathBuf>,
    /// Dataset directory to open (default: the bundled demo's).
    #[arg(long)]
    data: Option<PathBuf>,
}

pub fn run(args: ScreenshotArgs) -> anyhow::Result<()> {
    let demo = demo_paths();
    let paths = vec![
        args.ckpt.unwrap_or_else(|| demo[0].clone()),
        args.data.unwrap_or_else(|| demo[1].clone()),
    ];
    for path in &paths {
        crate::video::classify(path)?;
    }
    std::fs::create_dir_all(&args.out)
        .map_err(|e| anyhow::anyhow!("--out {}: {e}", args.out.display()))?;
    for (tab, image) in headless::render_all(&paths)? {
        let path = args.out.join(format!("{}.png", tab.slug()));
        let mut bytes = Vec::new();
        image.write_to(
            &mut std::io::Cursor::new(&mut bytes),
            image::ImageFormat::Png,
        )?;
        groot_core::atomic::write_atomic(&path, &bytes)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
