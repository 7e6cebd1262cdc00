//! `groot plot`: a run's training curves as a PNG.

use std::path::PathBuf;

use clap::Args;
use groot_core::train::read_validation;
use groot_core::train::run::read_metrics;

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// Run directories (from `groot train`); several are overlaid in different colours.
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// Output PNG (default: RUN/curves.png of the first run).
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(args: PlotArgs) -> anyhow::Result<()> {
    let mut runs = Vec::new();
    for dir in &args.runs {
        let metrics = read_metrics(dir)?;
        anyhow::ensure!(
            !metrics.is_empty(),
            "{}: metrics.jsonl has no steps yet",
            dir.display()
        );
        let name = dir.file_name().map_or_else(
            || dir.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        runs.push(crate::plot::RunLogs {
            name,
            metrics,
            validation: read_validation(dir),
        });
    }
    let out = args.out.unwrap_or_else(|| args.runs[0].join("curves.png"));
    let image = crate::plot::curves(&runs);
    let mut png = std::io::Cursor::new(Vec::new());
    image.write_to(&mut png, image::ImageFormat::Png)?;
    groot_core::data::write::write_atomic(&out, png.get_ref())?;
    println!("wrote {}", out.display());
    Ok(())
}
