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

/// For each of `episodes`: the video latent and the text latent of its instruction (videos
/// first, then texts, in the same order); `progress` sees each episode done. The video is
/// what training's posterior saw: the whole episode when the model spreads its posterior
/// frames over it, otherwise its first `len` frames.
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
        let last = if agent.config().posterior_frames > 0 {
            e.length()
        } else {
            e.length().min(len.saturating_sub(1))
        };
        let frames: Vec<Frame> = (0..=last).map(|t| e.frame(t)).collect();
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

/// Retrieval from videos to sentences: for each video latent, the text latents ranked by
/// Euclidean distance in z. Identical sentences are one candidate.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Retrieval {
    /// Videos queried.
    pub videos: usize,
    /// Distinct sentences among the candidates.
    pub sentences: usize,
    /// Share of videos whose nearest sentence is of their own family.
    pub family_top1: f64,
    /// The same share for a nearest sentence drawn at random (sum of squared family shares).
    pub family_chance: f64,
    /// Share of videos whose own sentence is the nearest.
    pub own_top1: f64,
    /// Share whose own sentence is among the five nearest.
    pub own_top5: f64,
    /// Chance of each: 1 / sentences and 5 / sentences.
    pub own_chance: (f64, f64),
}

/// Ranks the text latents of `points` for each video latent.
pub fn retrieval(points: &[LatentPoint]) -> Retrieval {
    let mut texts: Vec<&LatentPoint> = points.iter().filter(|p| p.modality == "text").collect();
    texts.sort_by(|a, b| a.instruction.cmp(&b.instruction));
    texts.dedup_by(|a, b| a.instruction == b.instruction);
    let videos: Vec<&LatentPoint> = points.iter().filter(|p| p.modality == "video").collect();
    let (mut family, mut top1, mut top5) = (0usize, 0usize, 0usize);
    for v in &videos {
        let mut ranked: Vec<&&LatentPoint> = texts.iter().collect();
        ranked.sort_by(|a, b| distance(&a.mu, &v.mu).total_cmp(&distance(&b.mu, &v.mu)));
        if let Some(t) = ranked.first() {
            family += usize::from(t.family == v.family);
            top1 += usize::from(t.instruction == v.instruction);
        }
        top5 += usize::from(
            ranked
                .iter()
                .take(5)
                .any(|t| t.instruction == v.instruction),
        );
    }
    let n = videos.len().max(1) as f64;
    let family_chance = Family::ALL
        .iter()
        .map(|f| {
            let share = texts.iter().filter(|t| t.family == *f).count() as f64;
            let own = videos.iter().filter(|v| v.family == *f).count() as f64;
            (share / texts.len().max(1) as f64) * (own / n)
        })
        .sum();
    let m = texts.len().max(1) as f64;
    Retrieval {
        videos: videos.len(),
        sentences: texts.len(),
        family_top1: family as f64 / n,
        family_chance,
        own_top1: top1 as f64 / n,
        own_top5: top5 as f64 / n,
        own_chance: (1.0 / m, (5.0 / m).min(1.0)),
    }
}

fn distance(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum()
}

/// How video latents sit among sentence latents, per family (the [`Family::ALL`] order).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Alignment {
    /// `confusion[v][s]`: videos of family `v` whose nearest sentence is of family `s`.
    pub confusion: Vec<Vec<usize>>,
    /// Per family: the mean distance in z from a video's latent to its own sentence's.
    pub own_distance: Vec<f64>,
    /// Per family: the mean distance from a video's latent to the other sentences' (each
    /// video's mean over every distinct sentence but its own).
    pub other_distance: Vec<f64>,
}

/// The retrieval confusion matrix and the own-against-other sentence distances of the
/// videos in `points` (families without videos have zero rows and NaN distances).
pub fn alignment(points: &[LatentPoint]) -> Alignment {
    let mut texts: Vec<&LatentPoint> = points.iter().filter(|p| p.modality == "text").collect();
    texts.sort_by(|a, b| a.instruction.cmp(&b.instruction));
    texts.dedup_by(|a, b| a.instruction == b.instruction);
    let n = Family::ALL.len();
    let index = |f: Family| Family::ALL.iter().position(|g| *g == f).expect("a family");
    let mut confusion = vec![vec![0usize; n]; n];
    let (mut own, mut other, mut count) = (vec![0.0; n], vec![0.0; n], vec![0usize; n]);
    for v in points.iter().filter(|p| p.modality == "video") {
        let d: Vec<f64> = texts
            .iter()
            .map(|t| f64::from(distance(&t.mu, &v.mu)).sqrt())
            .collect();
        let Some(nearest) = (0..texts.len()).min_by(|&a, &b| d[a].total_cmp(&d[b])) else {
            continue;
        };
        let Some(mine) = texts.iter().position(|t| t.instruction == v.instruction) else {
            continue;
        };
        let f = index(v.family);
        confusion[f][index(texts[nearest].family)] += 1;
        own[f] += d[mine];
        let others = texts.len() - 1;
        other[f] += (d.iter().sum::<f64>() - d[mine]) / others.max(1) as f64;
        count[f] += 1;
    }
    let mean = |sum: Vec<f64>| -> Vec<f64> {
        sum.iter()
            .zip(&count)
            .map(|(s, &c)| if c == 0 { f64::NAN } else { s / c as f64 })
            .collect()
    };
    Alignment {
        confusion,
        own_distance: mean(own),
        other_distance: mean(other),
    }
}
