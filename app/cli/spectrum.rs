//! `groot spectrum`: where a checkpoint sits between mechanical imitation and posterior
//! collapse, per dataset segment.

use std::path::PathBuf;

use clap::Args;
use groot_core::data::Dataset;
use groot_core::latent::{SegmentPoint, spectrum};
use groot_core::model::checkpoint::Run;
use groot_core::train::Corpus;

#[derive(Args, Debug)]
pub struct SpectrumArgs {
    /// Run directory (from `groot train`).
    #[arg(long)]
    ckpt: PathBuf,
    /// Dataset directory whose segments are scored.
    #[arg(long)]
    data: PathBuf,
    /// Episodes to score (the first N; each contributes its first segment).
    #[arg(long, default_value_t = 200)]
    episodes: usize,
    /// Print every segment as JSON lines instead of a summary.
    #[arg(long)]
    json: bool,
}

pub fn run(args: SpectrumArgs) -> anyhow::Result<()> {
    let run = Run::open(&args.ckpt).map_err(|e| anyhow::anyhow!("--ckpt: {e:#}"))?;
    let device = burn::tensor::Device::flex();
    let (model, state) = run.load_model(&device)?;
    let dataset = Dataset::open(&args.data)?;
    let dataset = match run.config.train.label_fraction {
        Some(f) => dataset.with_label_fraction(f)?,
        None => dataset,
    };
    let corpus = Corpus::load(&dataset, &run.tokenizer, &run.config.model)?;
    let episodes: Vec<usize> = (0..args.episodes.min(corpus.len())).collect();
    let points = spectrum(
        &model,
        &run.config.model,
        &corpus,
        &episodes,
        run.config.train.segment,
        16,
        &device,
    );
    if args.json {
        for p in &points {
            println!("{}", serde_json::to_string(p)?);
        }
        return Ok(());
    }
    println!(
        "{} at step {}, first {}-step segment of {} episodes:",
        args.ckpt.display(),
        state.step,
        run.config.train.segment,
        points.len()
    );
    println!(
        "{:<10} {:>9} {:>14} {:>9} {:>8} {:>16}",
        "segments", "count", "BC per action", "KL", "R", "BC/action, z=0"
    );
    for (name, labeled) in [("labeled", true), ("unlabeled", false)] {
        let mine: Vec<&SegmentPoint> = points.iter().filter(|p| p.labeled == labeled).collect();
        if mine.is_empty() {
            continue;
        }
        let steps: usize = mine.iter().map(|p| p.len).sum();
        let mean = |f: fn(&SegmentPoint) -> f32| {
            mine.iter().map(|p| f(p)).sum::<f32>() / mine.len() as f32
        };
        let per_action =
            |f: fn(&SegmentPoint) -> f32| mine.iter().map(|p| f(p)).sum::<f32>() / steps as f32;
        println!(
            "{name:<10} {:>9} {:>14.3} {:>9.3} {:>8.3} {:>16.3}",
            mine.len(),
            per_action(|p| p.bc),
            mean(|p| p.kl),
            mean(|p| p.r),
            per_action(|p| p.bc_without_z)
        );
    }
    Ok(())
}
