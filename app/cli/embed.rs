//! `groot embed`: latents of dataset videos and their instructions, with a t-SNE layout.

use std::path::{Path, PathBuf};

use clap::Args;
use groot_core::data::Dataset;
use groot_core::latent::embed::{LatentPoint, Retrieval, retrieval};
use groot_core::latent::{TsneOptions, embed_dataset, tsne};
use groot_core::model::Agent;

use groot_core::run::Run;
use groot_core::train::Corpus;

use super::spectrum::{ScoredEpisodes, choose_episodes, scored_dataset};
use crate::progress;

#[derive(Args, Debug)]
pub struct EmbedArgs {
    /// The run, and the episodes embedded: each gives a video point and a text point.
    #[command(flatten)]
    scored: ScoredEpisodes,
    /// t-SNE perplexity.
    #[arg(long, default_value_t = 30.0)]
    perplexity: f32,
    /// Write the points (mu and t-SNE coordinates) as JSON here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the retrieval as one JSON object instead of sentences.
    #[arg(long)]
    json: bool,
}

pub fn run(args: EmbedArgs) -> anyhow::Result<()> {
    let run = Run::open(&args.scored.ckpt).map_err(|e| anyhow::anyhow!("--ckpt: {e:#}"))?;
    let agent = Agent::load(&args.scored.ckpt)?;
    let (data, held) = scored_dataset(&args.scored.ckpt, args.scored.data.as_deref())?;
    let dataset = Dataset::open(&data).map_err(|e| anyhow::anyhow!("--data: {e:#}"))?;
    let (mut indices, what) =
        choose_episodes(held.as_ref(), &data, args.scored.split, dataset.len());
    anyhow::ensure!(
        !indices.is_empty(),
        "{}: no {what} to embed",
        data.display()
    );
    indices.truncate(args.scored.episodes);
    let corpus = Corpus::load_episodes(&dataset, &run.tokenizer, &run.config.model, &indices)?;
    let episodes: Vec<usize> = (0..corpus.len()).collect();
    let mut points = embed_dataset(&agent, &corpus, &episodes, run.config.train.segment, || {})?;
    for p in &mut points {
        p.episode = indices[p.episode]; // the dataset's index
    }
    let r = retrieval(&points);
    if args.json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        print_retrieval(&r, what, &data);
    }
    if let Some(out) = &args.out {
        write_map(&points, args.perplexity, out)?;
    }
    Ok(())
}

fn print_retrieval(r: &Retrieval, what: &str, data: &Path) {
    println!("{} {what} of {}:", r.videos, data.display());
    println!(
        "  nearest sentence of the video's family: {:.1}% (chance {:.1}%)",
        100.0 * r.family_top1,
        100.0 * r.family_chance
    );
    println!(
        "  own sentence nearest: {:.1}%, among the 5 nearest: {:.1}% (chance {:.1}% / {:.1}%, {} distinct sentences)",
        100.0 * r.own_top1,
        100.0 * r.own_top5,
        100.0 * r.own_chance.0,
        100.0 * r.own_chance.1,
        r.sentences
    );
}

/// The points with their t-SNE coordinates, as JSON in `out`.
fn write_map(points: &[LatentPoint], perplexity: f32, out: &Path) -> anyhow::Result<()> {
    let options = TsneOptions {
        perplexity,
        ..TsneOptions::default()
    };
    let bar = progress::bar(options.epochs, "t-SNE epochs");
    let mus: Vec<Vec<f32>> = points.iter().map(|p| p.mu.clone()).collect();
    let xy =
        tsne(&mus, options, |_| bar.inc(1)).map_err(|e| anyhow::anyhow!("--perplexity: {e}"))?;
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
    groot_core::atomic::write_atomic(out, &serde_json::to_vec(&rows)?)?;
    println!("wrote {} points to {}", rows.len(), out.display());
    Ok(())
}
