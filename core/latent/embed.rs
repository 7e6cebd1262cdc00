//! Latents of a dataset: e(z|o_1:N) of each episode's first segment and e(z|w) of its
//! instruction, side by side, for the latent explorer and for alignment checks.

use serde::{Deserialize, Serialize};

use crate::env::Frame;
use crate::env::tabletop::tasks::Family;
use crate::model::Agent;
use crate::train::batch::Corpus;

/// One point of the latent space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LatentPoint {
    /// The dataset episode it comes from.
    pub episode: usize,
    /// Its task family.
    pub family: Family,
    /// Its instruction.
    pub instruction: String,
    /// Whether its label was visible in training.
    pub labeled: bool,
    /// "video" or "text".
    pub modality: String,
    /// The latent's mean.
    pub mu: Vec<f32>,
}

/// For each of `episodes`: the video latent of its first `len` frames and the text latent of
/// its instruction (videos first, then texts, in the same order); `progress` sees each
/// episode done.
pub fn embed_dataset(
    agent: &Agent,
    corpus: &Corpus,
    episodes: &[usize],
    len: usize,
    mut progress: impl FnMut(),
) -> anyhow::Result<Vec<LatentPoint>> {
    let mut videos = Vec::new();
    let mut texts = Vec::new();
    for &i in episodes {
        let e = corpus.episode(i);
        let frames: Vec<Frame> = (0..=e.length().min(len.saturating_sub(1)))
            .map(|t| e.frame(t))
            .collect();
        let point = |modality: &str, mu: Vec<f32>| LatentPoint {
            episode: i,
            family: e.record.family,
            instruction: e.record.instruction.clone(),
            labeled: e.record.labeled,
            modality: modality.into(),
            mu,
        };
        videos.push(point("video", agent.encode_video(&frames)?.mu));
        texts.push(point("text", agent.encode_text(&e.record.instruction)?.mu));
        progress();
    }
    videos.extend(texts);
    Ok(videos)
}

/// The share of video latents whose nearest text latent (Euclidean, in z) is of the same
/// family, and the share whose nearest is their own instruction.
pub fn retrieval(points: &[LatentPoint]) -> (f64, f64) {
    let texts: Vec<&LatentPoint> = points.iter().filter(|p| p.modality == "text").collect();
    let videos: Vec<&LatentPoint> = points.iter().filter(|p| p.modality == "video").collect();
    let (mut family, mut own) = (0usize, 0usize);
    for v in &videos {
        let nearest = texts
            .iter()
            .min_by(|a, b| distance(&a.mu, &v.mu).total_cmp(&distance(&b.mu, &v.mu)));
        if let Some(t) = nearest {
            family += usize::from(t.family == v.family);
            own += usize::from(t.episode == v.episode);
        }
    }
    let n = videos.len().max(1) as f64;
    (family as f64 / n, own as f64 / n)
}

fn distance(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum()
}
