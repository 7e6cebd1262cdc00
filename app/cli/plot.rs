//! `groot plot`: a run's training curves as a PNG.

use std::path::PathBuf;

use clap::Args;
use groot_core::train::read_validation;
use groot_core::train::run::read_metrics;

#[derive(Args, Debug)]
pub struct PlotArgs {
    /// Run directories (from `groot train`); several are overlaid in different colours.
    #[arg(required_unless_present = "returns")]
    runs: Vec<PathBuf>,
    /// Instead of curves, target against achieved return: NAME=FILE, the JSON of an Atari
    /// `groot eval --json` (one per variant, e.g. wsl=wsl.json ssl=ssl.json), repeatable.
    #[arg(long, conflicts_with = "runs")]
    returns: Vec<String>,
    /// Output PNG (default: RUN/curves.png of the first run; returns.png for --returns).
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(args: PlotArgs) -> anyhow::Result<()> {
    if !args.returns.is_empty() {
        return plot_returns(
            &args.returns,
            args.out.unwrap_or_else(|| "returns.png".into()),
        );
    }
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
    write_png(&crate::plot::curves(&runs), &out)
}

fn plot_returns(specs: &[String], out: PathBuf) -> anyhow::Result<()> {
    let mut variants = Vec::new();
    for spec in specs {
        let Some((name, file)) = spec.split_once('=') else {
            anyhow::bail!("--returns {spec}: expected NAME=FILE")
        };
        let text = std::fs::read_to_string(file)
            .map_err(|e| anyhow::anyhow!("--returns {file}: cannot read: {e}"))?;
        let columns: Vec<groot_core::eval::returns::ReturnColumn> = serde_json::from_str(&text)
            .map_err(|e| {
                anyhow::anyhow!(
                    "--returns {file}: not the JSON of an Atari `groot eval --json`: {e}"
                )
            })?;
        print!(
            "{name} ({file}):\n\n{}\n",
            super::return_table::markdown(&columns)
        );
        variants.push(crate::plot_returns::Variant {
            name: name.to_string(),
            columns,
        });
    }
    write_png(&crate::plot_returns::returns_plot(&variants), &out)
}

fn write_png(image: &image::RgbImage, out: &std::path::Path) -> anyhow::Result<()> {
    let mut png = std::io::Cursor::new(Vec::new());
    image.write_to(&mut png, image::ImageFormat::Png)?;
    groot_core::atomic::write_atomic(out, png.get_ref())?;
    println!("wrote {}", out.display());
    Ok(())
}
