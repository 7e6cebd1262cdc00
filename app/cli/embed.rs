//! `groot embed`: latents of dataset videos and their instructions, with a t-SNE layout.

use std::path::PathBuf;

use clap::Args;
use groot_core::data::Dataset;
use groot_core::latent::embed::retrieval;
use groot_core::latent::{TsneOptions, embed_dataset, tsne};
use groot_core::model::Agent;
use groot_core::model::checkpoint::Run;
use groot_core::train::Corpus;

use crate::progress;

#[derive(Args, Debug)]
pub struct EmbedArgs {
    /// Run directory (from `groot train`).
    #[arg(long)]
    ckpt: PathBuf,
    /// Dataset whose episodes are embedded.
    #[arg(long)]
    data: PathBuf,
    /// Episodes to embed (the first N): each gives a video point and a text point.
    #[arg(long, default_value_t = 200)]
    episodes: usize,
    /// t-SNE perplexity.
    #[arg(long, default_value_t = 30.0)]
    perplexity: f32,
    /// Write the points (mu and t-SNE coordinates) as JSON here.
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(args: EmbedArgs) -> anyhow::Result<()> {
    let run = Run::open(&args.ckpt).map_err(|e| anyhow::anyhow!("--ckpt: {e:#}"))?;
    let agent = Agent::load(&args.ckpt)?;
    let corpus = Corpus::load(
        &Dataset::open(&args.data)?,
        &run.tokenizer,
        &run.config.model,
    )?;
    let episodes: Vec<usize> = (0..args.episodes.min(corpus.len())).collect();
    let points = embed_dataset(&agent, &corpus, &episodes, run.config.train.segment, || {})?;
    let (family, own) = retrieval(&points);
    println!(
        "{} videos: nearest text latent is of the same family for {:.1}%, their own instruction for {:.1}%",
        episodes.len(),
        100.0 * family,
        100.0 * own
    );
    if let Some(out) = &args.out {
        let options = TsneOptions {
            perplexity: args.perplexity,
            ..TsneOptions::default()
        };
        let bar = progress::bar(options.epochs, "t-SNE epochs");
        let mus: Vec<Vec<f32>> = points.iter().map(|p| p.mu.clone()).collect();
        let xy = tsne(&mus, options, |_| bar.inc(1))
            .map_err(|e| anyhow::anyhow!("--perplexity: {e}"))?;
        bar.finish_and_clear();
        let rows: Vec<serde_json::Value> = points
            .iter()
            .zip(&xy)
            .map(|(p, xy)| {
                let mut v = serde_json::to_value(p).expect("plain data");
                v["xy"] = serde_json::json!(xy);
                v
            })
            .collect();
        groot_core::data::write::write_atomic(out, &serde_json::to_vec(&rows)?)?;
        println!("wrote {} points to {}", rows.len(), out.display());
    }
    Ok(())
}
