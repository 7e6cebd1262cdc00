//! The R = BC/(BC+KL) spectrum (paper section 2.2), and what makes it mean something: per
//! dataset segment, the behaviour cloning loss under the posterior's mean and under the
//! baselines it must beat (the prior's mean, the sentence's mean, a shuffled posterior mean
//! from another episode), and the KLs between them. R near 0 is mechanical imitation, near 1
//! posterior collapse; a posterior that is no better than the prior or a shuffled z carries
//! no information about the demonstration, whatever R says.

use std::collections::BTreeMap;

use burn::tensor::{Device, Tensor};
use serde::{Deserialize, Serialize};

use super::batch::{Batch, Demonstrations, Segment};
use super::objective::{behaviour_cloning, observe, r_ratio, step_nll};
use crate::model::{Groot, Memory, ModelConfig};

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
    /// BC with z the mean of e(z|w), the episode's own sentence (labeled or not); on Atari,
    /// e(z|r) of its own normalised return.
    pub bc_text: f32,
    /// BC with z the mean of another episode's sentence (Atari: return).
    #[serde(default)]
    pub bc_text_shuffled: f32,
    /// -log pi(a_0 | o_0, z) under the posterior's mean, when the segment starts the episode.
    pub bc_first: Option<f32>,
    /// KL(e(z|w) || e(z|o_1:N)): how far the video's latent is from its sentence's (Atari:
    /// its return's).
    pub kl_text: f32,
}

/// Which segments of each episode the spectrum scores.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Coverage {
    /// The first `len` steps: what a rollout from the reset faces first.
    First,
    /// Every step, as consecutive `len`-step segments: the first steps of an episode (the
    /// effector far from every block) are not the steps it is mostly made of. An episode of
    /// more than [`MAX_SEGMENTS`] segments (Atari's run to 1,500 steps) gives that many,
    /// spread evenly over it, so that scoring costs what a tabletop episode's does.
    Whole,
}

/// Most segments [`Coverage::Whole`] takes from one episode (a 200-step tabletop episode in
/// 8-step segments has 25).
pub const MAX_SEGMENTS: usize = 25;

/// The starts of the segments `coverage` takes from an episode of `length` steps.
fn starts(length: usize, len: usize, coverage: Coverage) -> Vec<usize> {
    match coverage {
        Coverage::First => vec![0],
        Coverage::Whole => {
            let all: Vec<usize> = (0..length.max(1)).step_by(len.max(1)).collect();
            if all.len() <= MAX_SEGMENTS {
                return all;
            }
            crate::model::config::spread(all.len(), MAX_SEGMENTS)
                .into_iter()
                .map(|k| all[k])
                .collect()
        }
    }
}

/// The spectrum over the segments `coverage` takes from each episode in `episodes`, `len`
/// steps each, in batches of about `batch` (balanced, and ordered so that a batch holds the
/// k-th segments of many episodes: every segment has another episode to shuffle z with).
#[allow(clippy::too_many_arguments)]
pub fn spectrum(
    model: &Groot,
    config: &ModelConfig,
    corpus: &dyn Demonstrations,
    episodes: &[usize],
    len: usize,
    coverage: Coverage,
    batch: usize,
    device: &Device,
) -> Vec<SegmentPoint> {
    let per_episode: Vec<Vec<usize>> = episodes
        .iter()
        .map(|&e| starts(corpus.sampling().steps(e), len, coverage))
        .collect();
    let most = per_episode.iter().map(Vec::len).max().unwrap_or(0);
    let mut segments = Vec::new();
    for k in 0..most {
        for (&episode, starts) in episodes.iter().zip(&per_episode) {
            if let Some(&start) = starts.get(k) {
                let length = corpus.sampling().steps(episode);
                segments.push(Segment {
                    episode,
                    start,
                    len: (length - start.min(length)).min(len),
                    mirror: false,
                });
            }
        }
    }
    let mut out = Vec::with_capacity(segments.len());
    let chunks = segments.len().div_ceil(batch.max(1)).max(1);
    let size = segments.len().div_ceil(chunks).max(1);
    for chunk in segments.chunks(size) {
        let eps = vec![0.0; chunk.len() * config.z_dim];
        let n = chunk.len();
        let batch = corpus.batch(chunk.to_vec(), n, &eps, len, config, device);
        out.extend(points(model, corpus, &batch));
    }
    out
}

/// Scores a batch whose every segment carries its label (`batch.labeled` = all): a sentence,
/// or on Atari a return, which the `text` fields then score.
fn points(model: &Groot, corpus: &dyn Demonstrations, batch: &Batch) -> Vec<SegmentPoint> {
    let (tokens, video, valid) = observe(model, batch);
    let posterior = model.posterior(video.clone(), valid);
    let prior = model.prior(video);
    let labels = batch.labels.as_ref().expect("every segment has its label");
    let text = model.encode_labels(labels);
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
    let partners = other_episodes(&batch.segments);
    let bc_shuffled = bc_with(shuffled(posterior.mu.clone(), &partners));
    let bc_text_shuffled = bc_with(shuffled(text.mu.clone(), &partners));
    batch
        .segments
        .iter()
        .enumerate()
        .map(|(i, s)| SegmentPoint {
            episode: s.episode,
            start: s.start,
            len: s.len,
            labeled: corpus.sampling().is_labeled(s.episode),
            bc: bc[i],
            kl: kl[i],
            r: r_ratio(bc[i], kl[i]),
            bc_prior: bc_prior[i],
            bc_shuffled: bc_shuffled[i],
            bc_text: bc_text[i],
            bc_text_shuffled: bc_text_shuffled[i],
            bc_first: (s.start == 0 && s.len > 0).then_some(first[i]),
            kl_text: kl_text[i],
        })
        .collect()
}

/// For each segment, the next one in the batch (cyclically) from another episode; itself
/// when the batch holds a single episode.
fn other_episodes(segments: &[Segment]) -> Vec<usize> {
    let n = segments.len();
    (0..n)
        .map(|i| {
            (1..n)
                .map(|k| (i + k) % n)
                .find(|&j| segments[j].episode != segments[i].episode)
                .unwrap_or(i)
        })
        .collect()
}

/// Row i gets row `partners[i]`.
fn shuffled(z: Tensor<2>, partners: &[usize]) -> Tensor<2> {
    let index: Vec<i64> = partners.iter().map(|&j| j as i64).collect();
    let index = Tensor::from_data(
        burn::tensor::TensorData::new(index, [partners.len()]),
        &z.device(),
    );
    z.select(0, index)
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
    /// BC per action under another episode's sentence's mean.
    #[serde(default)]
    pub bc_text_shuffled: f32,
    /// Mean -log pi(a_0 | o_0, z) under the posterior's mean.
    pub bc_first: f32,
    /// Mean KL(posterior || prior), nats per segment.
    pub kl: f32,
    /// Mean KL(text || posterior), nats per segment.
    pub kl_text: f32,
    /// Mean R = BC/(BC+KL).
    pub r: f32,
    /// BC per action of the scored actions' own frequencies, when an action is one
    /// categorical choice (Atari's): what a policy that reads neither its frames nor its
    /// latent can reach at best.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bc_frequencies: Option<f32>,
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
            bc_text_shuffled: per_action(|p| p.bc_text_shuffled),
            bc_first: firsts.iter().sum::<f32>() / firsts.len().max(1) as f32,
            kl: mean(|p| p.kl),
            kl_text: mean(|p| p.kl_text),
            r: mean(|p| p.r),
            bc_frequencies: None,
        }
    }

    /// [`SpectrumSummary::of`] with the BC of the actions' frequencies, read from `corpus`
    /// (the points' episodes are its indices).
    pub fn scored(points: &[&SegmentPoint], corpus: &dyn Demonstrations) -> Self {
        Self {
            bc_frequencies: frequency_bc(points, corpus),
            ..Self::of(points.iter().copied())
        }
    }
}

/// The points of each group of `corpus` (an Atari game; none when it has no groups).
pub fn by_group<'a>(
    points: &'a [SegmentPoint],
    corpus: &dyn Demonstrations,
) -> BTreeMap<&'static str, Vec<&'a SegmentPoint>> {
    let mut groups = BTreeMap::<&str, Vec<&SegmentPoint>>::new();
    for p in points {
        if let Some(g) = corpus.group(p.episode) {
            groups.entry(g).or_default().push(p);
        }
    }
    groups
}

/// -log of each scored step's action frequency among all scored steps, per action: the
/// lowest BC that a policy blind to its frames and latent can reach on them. None unless
/// every action is one categorical choice, or when no step is scored.
pub fn frequency_bc(points: &[&SegmentPoint], corpus: &dyn Demonstrations) -> Option<f32> {
    let mut counts = BTreeMap::<usize, f64>::new();
    for p in points {
        for t in p.start..p.start + p.len {
            *counts
                .entry(corpus.discrete_action(p.episode, t)?)
                .or_default() += 1.0;
        }
    }
    let n: f64 = counts.values().sum();
    let nats: f64 = counts.values().map(|&c| -c * (c / n).ln()).sum();
    (n > 0.0).then(|| (nats / n) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_long_episode_gives_at_most_max_segments_spread_over_it() {
        assert_eq!(starts(200, 8, Coverage::Whole).len(), 25);
        let long = starts(1500, 8, Coverage::Whole);
        assert_eq!(long.len(), MAX_SEGMENTS);
        assert_eq!(
            (long[0], *long.last().unwrap()),
            (0, 1496),
            "first and last segment"
        );
        assert!(long.windows(2).all(|w| w[1] - w[0] >= 8), "no overlaps");
    }

    fn segment(episode: usize) -> Segment {
        Segment {
            episode,
            start: 0,
            len: 1,
            mirror: false,
        }
    }

    #[test]
    fn whole_coverage_tiles_an_episode_and_first_takes_its_start() {
        assert_eq!(starts(17, 8, Coverage::Whole), vec![0, 8, 16]);
        assert_eq!(starts(16, 8, Coverage::Whole), vec![0, 8]);
        assert_eq!(starts(3, 8, Coverage::Whole), vec![0]);
        assert_eq!(starts(17, 8, Coverage::First), vec![0]);
    }

    #[test]
    fn a_shuffled_latent_always_comes_from_another_episode() {
        // Two segments of episode 4 side by side: each skips its twin.
        let segments: Vec<Segment> = [4, 4, 7, 9, 9].into_iter().map(segment).collect();
        assert_eq!(other_episodes(&segments), vec![2, 2, 3, 0, 0]);
        // A batch of one episode has no other to borrow from.
        assert_eq!(other_episodes(&[segment(1), segment(1)]), vec![0, 1]);
    }

    /// Episodes of one categorical action per step, episode k in group `groups[k]`.
    struct Played {
        actions: Vec<Vec<usize>>,
        groups: Vec<&'static str>,
        sampling: crate::train::batch::Sampling,
    }

    impl Played {
        fn new(actions: Vec<Vec<usize>>, groups: Vec<&'static str>) -> Self {
            let mut sampling = crate::train::batch::Sampling::default();
            for a in &actions {
                sampling.push(a.len(), false);
            }
            Self {
                actions,
                groups,
                sampling,
            }
        }
    }

    impl Demonstrations for Played {
        fn sampling(&self) -> &crate::train::batch::Sampling {
            &self.sampling
        }

        fn batch(
            &self,
            _: Vec<Segment>,
            _: usize,
            _: &[f32],
            _: usize,
            _: &ModelConfig,
            _: &Device,
        ) -> Batch {
            unreachable!("the frequencies read actions only")
        }

        fn group(&self, episode: usize) -> Option<&'static str> {
            Some(self.groups[episode])
        }

        fn discrete_action(&self, episode: usize, t: usize) -> Option<usize> {
            Some(self.actions[episode][t])
        }
    }

    fn point(episode: usize, start: usize, len: usize) -> SegmentPoint {
        SegmentPoint {
            episode,
            start,
            len,
            labeled: false,
            bc: 0.0,
            kl: 0.0,
            r: 0.0,
            bc_prior: 0.0,
            bc_shuffled: 0.0,
            bc_text: 0.0,
            bc_text_shuffled: 0.0,
            bc_first: None,
            kl_text: 0.0,
        }
    }

    #[test]
    fn the_frequencies_bc_is_the_entropy_of_the_scored_steps_actions() {
        let played = Played::new(vec![vec![0, 0, 5, 5], vec![0, 5, 9, 9]], vec!["a", "b"]);
        // Steps 1..3 of episode 0 and 0..4 of episode 1: actions 0, 5, 0, 5, 9, 9 (a third each).
        let points = [point(0, 1, 2), point(1, 0, 4)];
        let refs: Vec<&SegmentPoint> = points.iter().collect();
        let bc = frequency_bc(&refs, &played).unwrap();
        assert!((bc - 3f32.ln()).abs() < 1e-6, "{bc}");
        // One action throughout costs nothing.
        assert_eq!(frequency_bc(&[&point(0, 0, 2)], &played), Some(0.0));
        assert_eq!(frequency_bc(&[], &played), None, "no step scored");
    }

    #[test]
    fn points_split_by_group_and_each_group_has_its_own_frequencies() {
        let played = Played::new(
            vec![vec![0, 0], vec![1, 1], vec![0, 1]],
            vec!["pong", "pong", "breakout"],
        );
        let points = [point(0, 0, 2), point(1, 0, 2), point(2, 0, 2)];
        let groups = by_group(&points, &played);
        assert_eq!(
            groups.keys().copied().collect::<Vec<_>>(),
            ["breakout", "pong"]
        );
        assert_eq!(groups["pong"].len(), 2);
        let pong = SpectrumSummary::scored(&groups["pong"], &played);
        assert_eq!(pong.segments, 2);
        assert!((pong.bc_frequencies.unwrap() - 2f32.ln()).abs() < 1e-6);
    }
}
