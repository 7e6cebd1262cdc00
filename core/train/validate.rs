//! Held-out validation (docs/design.md §7.1): every run holds out episodes of its dataset (disjoint
//! layouts), and every `val_every` steps scores them and a same-sized probe of its training
//! episodes with the spectrum's measures over every step: BC under the posterior, the prior,
//! the sentence, a shuffled posterior and a shuffled sentence, BC at t = 0,
//! KL(posterior || prior) and KL(text || posterior).

use std::collections::BTreeMap;
use std::path::Path;

use burn::module::Module;
use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use super::batch::Demonstrations;
use super::spectrum::{Coverage, SegmentPoint, SpectrumSummary, by_group, spectrum};
use crate::model::{Config, Groot};
use crate::run::VALIDATION_LOG;

/// Training episodes scored beside the held-out ones (at most).
const TRAINING_PROBE: usize = 200;
/// Segments per forward pass while scoring.
const SCORE_BATCH: usize = 32;

/// One line of validation.jsonl.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValidationLine {
    /// The 0-based index of the last training step taken (as in metrics.jsonl).
    pub step: usize,
    /// `validation` (held-out episodes) or `training` (a probe of the training episodes).
    pub split: String,
    /// Every scored segment.
    pub all: SpectrumSummary,
    /// Segments of episodes whose label is visible.
    pub labeled: SpectrumSummary,
    /// Segments of the others.
    pub unlabeled: SpectrumSummary,
    /// Every segment of each group (an Atari game), when the demonstrations have groups.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub groups: BTreeMap<String, SpectrumSummary>,
}

impl ValidationLine {
    /// Summarises points scored on `corpus` (their episodes are its indices).
    pub fn of(
        step: usize,
        split: &str,
        points: &[SegmentPoint],
        corpus: &dyn Demonstrations,
    ) -> Self {
        let summary = |keep: &dyn Fn(&SegmentPoint) -> bool| {
            let kept: Vec<&SegmentPoint> = points.iter().filter(|p| keep(p)).collect();
            SpectrumSummary::scored(&kept, corpus)
        };
        Self {
            step,
            split: split.into(),
            all: summary(&|_| true),
            labeled: summary(&|p| p.labeled),
            unlabeled: summary(&|p| !p.labeled),
            groups: by_group(points, corpus)
                .into_iter()
                .map(|(g, kept)| (g.to_string(), SpectrumSummary::scored(&kept, corpus)))
                .collect(),
        }
    }
}

/// The held-out episodes in memory.
pub struct Validation {
    held_out: Option<Box<dyn Demonstrations>>,
}

impl Validation {
    /// Scores `held_out` (None when the split holds none out).
    pub fn new(held_out: Option<Box<dyn Demonstrations>>) -> Self {
        Self { held_out }
    }

    /// Scores the held-out episodes and a probe of the training ones, on `device` (without
    /// autodiff): every step of each, in training's segment length (BC at t = 0 apart).
    pub fn score(
        &self,
        model: &Groot,
        training: &dyn Demonstrations,
        config: &Config,
        step: usize,
        device: &Device,
    ) -> Vec<ValidationLine> {
        let model = model.valid();
        let len = config.train.segment;
        let score = |corpus: &dyn Demonstrations, episodes: &[usize]| {
            spectrum(
                &model,
                &config.model,
                corpus,
                episodes,
                len,
                Coverage::Whole,
                SCORE_BATCH,
                device,
            )
        };
        let mut lines = Vec::new();
        if let Some(held) = &self.held_out {
            let all: Vec<usize> = (0..held.episodes()).collect();
            lines.push(ValidationLine::of(
                step,
                "validation",
                &score(held.as_ref(), &all),
                held.as_ref(),
            ));
        }
        let stride = training.episodes().div_ceil(TRAINING_PROBE).max(1);
        let probe: Vec<usize> = (0..training.episodes()).step_by(stride).collect();
        lines.push(ValidationLine::of(
            step,
            "training",
            &score(training, &probe),
            training,
        ));
        lines
    }
}

/// Reads a run's validation.jsonl (lines that do not parse are skipped; none for old runs).
pub fn read_validation(run: &Path) -> Vec<ValidationLine> {
    std::fs::read_to_string(run.join(VALIDATION_LOG))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}
