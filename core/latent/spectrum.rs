//! The R = BC/(BC+KL) spectrum (paper section 2.2): per dataset segment, the behaviour
//! cloning loss under the posterior's mean and the KL between posterior and prior. R near 0
//! is mechanical imitation, near 1 posterior collapse.

use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::model::{Groot, Memory, ModelConfig};
use crate::train::batch::{Batch, Corpus, Segment};
use crate::train::objective::{behaviour_cloning, r_ratio};

/// One segment's point on the spectrum.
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
    /// BC with z = 0 instead: how much the latent helps.
    pub bc_without_z: f32,
}

/// The spectrum over the first `len`-step segment of each episode in `episodes`, in batches
/// of `batch`.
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
    for chunk in episodes.chunks(batch.max(1)) {
        let segments: Vec<Segment> = chunk
            .iter()
            .map(|&episode| Segment {
                episode,
                start: 0,
                len: corpus.episode(episode).length().min(len),
            })
            .collect();
        let eps = vec![0.0; segments.len() * config.z_dim];
        let batch = corpus.batch(segments, 0, &eps, len, config, device);
        out.extend(points(model, corpus, &batch));
    }
    out
}

fn points(model: &Groot, corpus: &Corpus, batch: &Batch) -> Vec<SegmentPoint> {
    let n = batch.segments.len();
    let tokens = model.observe(batch.patches.clone());
    let video = Groot::video_tokens(tokens.clone(), n);
    let posterior = model.posterior(video.clone(), batch.valid.clone());
    let kl = values(posterior.kl(&model.prior(video)));
    let bc_with = |z: Tensor<2>| {
        values(behaviour_cloning(
            model.policy(z, tokens.clone(), &Memory::default()).0,
            batch,
        ))
    };
    let bc = bc_with(posterior.mu.clone());
    let bc_without_z = bc_with(posterior.mu.zeros_like());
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
            bc_without_z: bc_without_z[i],
        })
        .collect()
}

fn values(t: Tensor<1>) -> Vec<f32> {
    t.try_into_vec_as::<f32>().expect("f32")
}
