//! The R = BC/(BC+KL) spectrum (paper section 2.2), and what makes it mean something: per
//! dataset segment, the behaviour cloning loss under the posterior's mean and under the
//! baselines it must beat (the prior's mean, the sentence's mean, a shuffled posterior mean
//! from another episode), and the KLs between them. R near 0 is mechanical imitation, near 1
//! posterior collapse; a posterior that is no better than the prior or a shuffled z carries
//! no information about the demonstration, whatever R says.

use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::model::{Groot, Memory, ModelConfig};
use crate::train::batch::{Batch, Corpus, Segment};
use crate::train::objective::{behaviour_cloning, observe, r_ratio, step_nll};

/// One segment's point on the spectrum. BCs are summed over the segment's steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SegmentPoint {
    /// Where the segment comes from.
    pub episode: usize,
    /// First step.
    pub start: usize,
    /// Steps.
    pub len: usize,
    /// Whether its episode's label is visible.
    pub labeled: bool,
    /// Summed -log pi(a_t | o_<=t, z) with z the posterior's mean.
    pub bc: f32,
    /// KL(e(z|o_1:N) || e(z|o_1)).
    pub kl: f32,
    /// BC / (BC + KL).
    pub r: f32,
    /// BC with z the prior's mean e(z|o_1): no instruction at all.
    pub bc_prior: f32,
    /// BC with z the posterior mean of another episode's video.
    pub bc_shuffled: f32,
    /// BC with z the mean of e(z|w), the episode's own sentence (labeled or not).
    pub bc_text: f32,
    /// -log pi(a_0 | o_0, z) under the posterior's mean, when the segment starts the episode.
    pub bc_first: Option<f32>,
    /// KL(e(z|w) || e(z|o_1:N)): how far the video's latent is from its sentence's.
    pub kl_text: f32,
}

/// The spectrum over the first `len`-step segment of each episode in `episodes`, in batches
/// of about `batch` (balanced, so that every batch has another episode to shuffle z with).
pub fn spectrum(
    model: &Groot,
    config: &ModelConfig,
    corpus: &Corpus,
    episodes: &[usize],
    len: usize,
    batch: usize,
    device: &Device,
) -> Vec<SegmentPoint> {
    let mut out = Vec::with_capacity(episodes.len());
    let chunks = episodes.len().div_ceil(batch.max(1)).max(1);
    let size = episodes.len().div_ceil(chunks).max(1);
    for chunk in episodes.chunks(size) {
        let segments: Vec<Segment> = chunk
            .iter()
            .map(|&episode| Segment {
                episode,
                start: 0,
                len: corpus.episode(episode).length().min(len),
                mirror: false,
            })
            .collect();
        let eps = vec![0.0; segments.len() * config.z_dim];
        let n = segments.len();
        let batch = corpus.batch(segments, n, &eps, len, config, device);
        out.extend(points(model, corpus, &batch));
    }
    out
}

/// Scores a batch whose every segment carries its sentence (`batch.labeled` = all).
fn points(model: &Groot, corpus: &Corpus, batch: &Batch) -> Vec<SegmentPoint> {
    let n = batch.segments.len();
    let (tokens, video, valid) = observe(model, batch);
    let posterior = model.posterior(video.clone(), valid);
    let prior = model.prior(video);
    let (ids, text_valid) = batch.text.clone().expect("every segment has its sentence");
    let text = model.encode_text(ids, text_valid);
    let kl = values(posterior.kl(&prior));
    let kl_text = values(text.kl(&posterior));
    let log_probs = |z: Tensor<2>| model.policy(z, tokens.clone(), &Memory::default()).0;
    let with_posterior = log_probs(posterior.mu.clone());
    let first: Vec<f32> = step_nll(with_posterior.clone(), batch)
        .narrow(1, 0, 1)
        .squeeze_dim::<1>(1)
        .try_into_vec_as::<f32>()
        .expect("f32");
    let bc = values(behaviour_cloning(with_posterior, batch));
    let bc_with = |z: Tensor<2>| values(behaviour_cloning(log_probs(z), batch));
    let bc_prior = bc_with(prior.mu.clone());
    let bc_text = bc_with(text.mu.clone());
    let bc_shuffled = bc_with(rolled(posterior.mu.clone(), n));
    batch
        .segments
        .iter()
        .enumerate()
        .map(|(i, s)| SegmentPoint {
            episode: s.episode,
            start: s.start,
            len: s.len,
            labeled: corpus.episode(s.episode).record.labeled,
            bc: bc[i],
            kl: kl[i],
            r: r_ratio(bc[i], kl[i]),
            bc_prior: bc_prior[i],
            bc_shuffled: bc_shuffled[i],
            bc_text: bc_text[i],
            bc_first: (s.start == 0 && s.len > 0).then_some(first[i]),
            kl_text: kl_text[i],
        })
        .collect()
}

/// Row i gets row (i + 1) mod n: every segment another episode's latent.
fn rolled(z: Tensor<2>, n: usize) -> Tensor<2> {
    if n < 2 {
        return z;
    }
    let [_, d] = z.dims();
    Tensor::cat(
        vec![z.clone().slice([1..n, 0..d]), z.slice([0..1, 0..d])],
        0,
    )
}

fn values(t: Tensor<1>) -> Vec<f32> {
    t.try_into_vec_as::<f32>().expect("f32")
}

/// Means over a set of points, BC in nats per action.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SpectrumSummary {
    /// Segments summarised.
    pub segments: usize,
    /// BC per action under the posterior's mean.
    pub bc: f32,
    /// BC per action under the prior's mean.
    pub bc_prior: f32,
    /// BC per action under a shuffled posterior mean.
    pub bc_shuffled: f32,
    /// BC per action under the sentence's mean.
    pub bc_text: f32,
    /// Mean -log pi(a_0 | o_0, z) under the posterior's mean.
    pub bc_first: f32,
    /// Mean KL(posterior || prior), nats per segment.
    pub kl: f32,
    /// Mean KL(text || posterior), nats per segment.
    pub kl_text: f32,
    /// Mean R = BC/(BC+KL).
    pub r: f32,
}

impl SpectrumSummary {
    /// Summarises `points` (all of them equally weighted per action).
    pub fn of<'a>(points: impl IntoIterator<Item = &'a SegmentPoint>) -> Self {
        let points: Vec<&SegmentPoint> = points.into_iter().collect();
        let steps = points.iter().map(|p| p.len).sum::<usize>().max(1) as f32;
        let n = points.len().max(1) as f32;
        let per_action =
            |f: fn(&SegmentPoint) -> f32| points.iter().map(|p| f(p)).sum::<f32>() / steps;
        let mean = |f: fn(&SegmentPoint) -> f32| points.iter().map(|p| f(p)).sum::<f32>() / n;
        let firsts: Vec<f32> = points.iter().filter_map(|p| p.bc_first).collect();
        Self {
            segments: points.len(),
            bc: per_action(|p| p.bc),
            bc_prior: per_action(|p| p.bc_prior),
            bc_shuffled: per_action(|p| p.bc_shuffled),
            bc_text: per_action(|p| p.bc_text),
            bc_first: firsts.iter().sum::<f32>() / firsts.len().max(1) as f32,
            kl: mean(|p| p.kl),
            kl_text: mean(|p| p.kl_text),
            r: mean(|p| p.r),
        }
    }
}
