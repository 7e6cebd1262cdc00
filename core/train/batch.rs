//! Training batches: fixed-length segments of episodes that inherit their episode's label,
//! labeled and unlabeled mixed in the dataset's ratio (docs/design.md §6.2).

use anyhow::ensure;
use burn::tensor::{Bool, Device, Int, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::data::dataset::{Dataset, Episode};
use crate::env::tabletop::board::{X_MAX, X_MIN, Y_MAX};
use crate::env::tabletop::mirror::{mirror_action, mirror_frame, mirror_instruction};
use crate::env::tabletop::physics::BLOCK_STATE_LEN;
use crate::env::tabletop::physics::SimState;
use crate::model::backbone::patchify;
use crate::model::{AXES, Bins, GOAL_TARGETS, Labels, ModelConfig, Objective, WordPieces};
use crate::seed::{derive, normal};
use rapier2d::glamx::Vec2;

/// The board's middle and half-height along x, for the state targets.
const BOARD_X_MID: f32 = (X_MIN + X_MAX) / 2.0;
const BOARD_X_HALF: f32 = (X_MAX - X_MIN) / 2.0;

/// Seed stream of batch sampling.
const STREAM_BATCH: u64 = 0xba7c;

/// Demonstrations held in memory for training and scoring: a tabletop [`Corpus`] or an
/// Atari one (`train::atari::AtariCorpus`). Batches of either feed the same objective.
pub trait Demonstrations: Sync {
    /// Which episodes are labeled, and their lengths: what sampling needs.
    fn sampling(&self) -> &Sampling;

    /// Builds the tensors of a batch of segments; the first `labeled` carry their labels.
    fn batch(
        &self,
        segments: Vec<Segment>,
        labeled: usize,
        eps: &[f32],
        time: usize,
        model: &ModelConfig,
        device: &Device,
    ) -> Batch;

    /// Whether segments may be mirrored (see [`Corpus::with_mirrored_sentences`]).
    fn can_mirror(&self) -> bool {
        false
    }

    /// Episodes held.
    fn episodes(&self) -> usize {
        self.sampling().len()
    }

    /// The group whose scores validation also reports apart (an Atari episode's game); None
    /// when the demonstrations are scored only together.
    fn group(&self, _episode: usize) -> Option<&'static str> {
        None
    }

    /// The action taken at step `t` of `episode` when it is one categorical choice (Atari's),
    /// for the actions' frequencies that a policy reading nothing but its game matches.
    fn discrete_action(&self, _episode: usize, _t: usize) -> Option<usize> {
        None
    }

    /// How many of `batch` segments train through their label under `objective`.
    fn labeled_per_batch(&self, objective: Objective, batch: usize) -> anyhow::Result<usize> {
        self.sampling().labeled_per_batch(objective, batch)
    }

    /// The segments of training step `step` (see [`Sampling::sample`]), mirrored only where
    /// the demonstrations can be.
    #[allow(clippy::too_many_arguments)]
    fn sample(
        &self,
        seed: u64,
        step: usize,
        objective: Objective,
        batch: usize,
        time: usize,
        z_dim: usize,
        mirror: bool,
    ) -> anyhow::Result<(Vec<Segment>, usize, Vec<f32>)> {
        ensure!(
            !mirror || self.can_mirror(),
            "mirrored segments need the corpus's mirrored sentences (tabletop data only)"
        );
        let sampling = self.sampling();
        sampling.sample(seed, step, objective, batch, time, z_dim, mirror)
    }
}

/// The episodes' lengths and label split, which is all that sampling segments reads.
#[derive(Clone, Debug, Default)]
pub struct Sampling {
    /// Steps (actions) of each episode.
    steps: Vec<usize>,
    labeled: Vec<usize>,
    unlabeled: Vec<usize>,
}

impl Sampling {
    /// Records episode `steps` long, labeled or not, as the next episode.
    pub fn push(&mut self, steps: usize, labeled: bool) {
        let k = self.steps.len();
        self.steps.push(steps);
        if labeled {
            self.labeled.push(k)
        } else {
            self.unlabeled.push(k)
        }
    }

    /// Episodes held.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// Whether no episode is held.
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// Steps of episode `i`.
    pub fn steps(&self, i: usize) -> usize {
        self.steps[i]
    }

    /// Whether episode `i`'s label is visible.
    pub fn is_labeled(&self, i: usize) -> bool {
        self.labeled.binary_search(&i).is_ok()
    }

    /// The fraction of episodes whose label is visible.
    pub fn label_fraction(&self) -> f64 {
        self.labeled.len() as f64 / self.steps.len() as f64
    }

    /// How many of `batch` segments train through their label under `objective`.
    pub fn labeled_per_batch(&self, objective: Objective, batch: usize) -> anyhow::Result<usize> {
        let count = match objective {
            Objective::LanguageOnly => batch,
            Objective::Full | Objective::NoLDem => {
                let n = (batch as f64 * self.label_fraction()).round() as usize;
                if self.labeled.is_empty() {
                    0
                } else {
                    n.max(1).min(batch)
                }
            }
            _ => 0,
        };
        ensure!(
            count == 0 || !self.labeled.is_empty(),
            "objective {objective:?} needs labeled episodes, and this split has none"
        );
        ensure!(
            count == batch || !self.unlabeled.is_empty() || uses_all(objective),
            "this split labels every episode: use a label fraction below 1 or objective language_only"
        );
        Ok(count)
    }

    /// The segments of training step `step`, how many lead labeled, and `batch * z_dim`
    /// noise draws: deterministic in (seed, step), so a resumed run
    /// sees the same batches as an uninterrupted one. With `mirror`, each segment is
    /// mirrored with probability 1/2 (check [`Demonstrations::can_mirror`] first).
    #[allow(clippy::too_many_arguments)]
    pub fn sample(
        &self,
        seed: u64,
        step: usize,
        objective: Objective,
        batch: usize,
        time: usize,
        z_dim: usize,
        mirror: bool,
    ) -> anyhow::Result<(Vec<Segment>, usize, Vec<f32>)> {
        let labeled = self.labeled_per_batch(objective, batch)?;
        let mut rng = ChaCha8Rng::seed_from_u64(derive(seed, STREAM_BATCH, step as u64));
        let mut segments = Vec::with_capacity(batch);
        for b in 0..batch {
            let episode = if b < labeled {
                self.labeled[rng.random_range(0..self.labeled.len())]
            } else if uses_all(objective) {
                rng.random_range(0..self.steps.len())
            } else {
                self.unlabeled[rng.random_range(0..self.unlabeled.len())]
            };
            let length = self.steps[episode];
            let start = rng.random_range(0..=length.saturating_sub(time));
            segments.push(Segment {
                episode,
                start,
                len: time.min(length - start),
                mirror: false,
            });
        }
        let eps = (0..batch * z_dim).map(|_| normal(&mut rng)).collect();
        if mirror {
            // Drawn after everything else, so turning mirroring on changes nothing but it.
            for s in &mut segments {
                s.mirror = rng.random::<bool>();
            }
        }
        Ok((segments, labeled, eps))
    }
}

/// Where each frame of a batch comes from, (segment, observation), None for padding: every
/// segment's `time` policy frames, then (when the posterior spreads its frames over the
/// episode) every segment's posterior frames; and the policy frames' validity and BC mask.
pub(crate) struct Rows {
    pub rows: Vec<(usize, Option<usize>)>,
    pub valid: Vec<bool>,
    pub mask: Vec<f32>,
}

impl Rows {
    pub(crate) fn of(
        segments: &[Segment],
        time: usize,
        model: &ModelConfig,
        sampling: &Sampling,
    ) -> Self {
        let n = segments.len();
        let mut out = Self {
            rows: Vec::with_capacity(n * (time + model.posterior_frames)),
            valid: Vec::with_capacity(n * time),
            mask: Vec::with_capacity(n * time),
        };
        for (k, s) in segments.iter().enumerate() {
            for t in 0..time {
                let inside = t < s.len;
                out.rows.push((k, inside.then_some(s.start + t)));
                out.valid.push(inside);
                out.mask.push(if inside { 1.0 } else { 0.0 });
            }
        }
        if model.posterior_frames > 0 {
            for (k, s) in segments.iter().enumerate() {
                let frames = sampling.steps(s.episode) + 1;
                let picked = model.posterior_indices(frames).into_iter();
                out.rows.extend(picked.map(|t| (k, Some(t))));
            }
        }
        out
    }
}

/// The backbone's input `[frames, patches, patch_dim]` from each row's RGB bytes.
pub(crate) fn patch_tensor(frames: &[Vec<u8>], model: &ModelConfig, device: &Device) -> Tensor<3> {
    let frames: Vec<&[u8]> = frames.iter().map(Vec::as_slice).collect();
    let patches = patchify(&frames, model.image_size, model.input_patch());
    let [per_frame, patch_dim] = model.input_shape();
    Tensor::from_data(
        TensorData::new(patches, [frames.len(), per_frame, patch_dim]),
        device,
    )
}

/// A tabletop dataset held in memory for training.
pub struct Corpus {
    episodes: Vec<Episode>,
    /// Word-piece ids of each episode's instruction.
    tokens: Vec<Vec<u32>>,
    /// Word-piece ids of each instruction's left-right mirror (left and right swapped);
    /// empty unless [`Corpus::with_mirrored_sentences`] was called.
    mirrored_tokens: Vec<Vec<u32>>,
    sampling: Sampling,
}

/// Where one segment of a batch comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Segment {
    /// Episode index.
    pub episode: usize,
    /// First step.
    pub start: usize,
    /// Steps (actions) in the segment; the rest of the row is padding.
    pub len: usize,
    /// Whether the segment is trained as its exact left-right mirror.
    pub mirror: bool,
}

/// One batch, labeled segments first.
pub struct Batch {
    /// Segments in the batch.
    pub segments: Vec<Segment>,
    /// How many leading segments train through their label (L_lab).
    pub labeled: usize,
    /// `[batch * (time + posterior_frames), patches, patch_dim]`: every segment's `time`
    /// frames, then every segment's posterior frames.
    pub patches: Tensor<3>,
    /// Frames per segment the posterior sees (`ModelConfig::posterior_frames`), spread over
    /// the whole episode; 0 when it sees the segment itself.
    pub posterior_frames: usize,
    /// `[batch, time]`: false on padding.
    pub valid: Tensor<2, Bool>,
    /// `[batch, time]`: 1 where the step counts in BC.
    pub step_mask: Tensor<2>,
    /// `[batch, time, action_axes]`: the action bins.
    pub actions: Tensor<3, Int>,
    /// The labels of the `labeled` leading segments (None when no segment is labeled).
    pub labels: Option<Labels>,
    /// `[batch, z_dim]` standard-normal noise for the reparameterised samples.
    pub eps: Tensor<2>,
    /// `[batch * time, state_targets]`: the normalised board positions of each policy
    /// frame's effector and blocks, when the model has a state head.
    pub state_targets: Option<Tensor<2>>,
    /// `[batch * time, GOAL_TARGETS]`: the normalised position of the episode's moved block
    /// at each policy frame and at the episode's end, when the model has a goal head.
    pub goal_targets: Option<Tensor<2>>,
    /// The block each segment's episode moves most (an index into its block set), when the
    /// model has a block head: `[batch]`.
    pub moved_blocks: Option<Tensor<1, Int>>,
}

impl Corpus {
    /// Loads every episode of `dataset` and tokenizes its instruction.
    pub fn load(
        dataset: &Dataset,
        tokenizer: &WordPieces,
        model: &ModelConfig,
    ) -> anyhow::Result<Self> {
        let all: Vec<usize> = (0..dataset.len()).collect();
        Self::load_episodes(dataset, tokenizer, model, &all)
    }

    /// Loads the dataset's episodes `indices` (corpus episode k is dataset episode
    /// `indices[k]`) and tokenizes their instructions.
    pub fn load_episodes(
        dataset: &Dataset,
        tokenizer: &WordPieces,
        model: &ModelConfig,
        indices: &[usize],
    ) -> anyhow::Result<Self> {
        let shape = dataset.shape();
        ensure!(
            shape.width == model.image_size && shape.height == model.image_size,
            "{}: frames are {}x{}, the config's image_size is {}",
            dataset.dir().display(),
            shape.width,
            shape.height,
            model.image_size
        );
        ensure!(
            !indices.is_empty(),
            "{}: no episodes to load",
            dataset.dir().display()
        );
        ensure!(
            model.action_axes == AXES,
            "{}: tabletop actions have {AXES} axes, the config's action_axes is {}",
            dataset.dir().display(),
            model.action_axes
        );
        let positions = 2 * (1 + (shape.state_dim - 2) / BLOCK_STATE_LEN);
        ensure!(
            model.state_targets == 0 || model.state_targets == positions,
            "{}: the config's state_targets is {}, this dataset's effector and blocks make {positions}",
            dataset.dir().display(),
            model.state_targets
        );
        let mut corpus = Self {
            episodes: Vec::new(),
            tokens: Vec::new(),
            mirrored_tokens: Vec::new(),
            sampling: Sampling::default(),
        };
        for &i in indices {
            let episode = dataset.episode(i)?;
            ensure!(
                episode.length() >= 1,
                "{}: episode {i} has no steps",
                dataset.dir().display()
            );
            corpus
                .tokens
                .push(tokenizer.encode(&episode.record.instruction, model.text_max_len)?);
            corpus
                .sampling
                .push(episode.length(), episode.record.labeled);
            corpus.episodes.push(episode);
        }
        Ok(corpus)
    }

    /// Tokenizes every instruction's left-right mirror, for mirrored segments.
    pub fn with_mirrored_sentences(
        mut self,
        tokenizer: &WordPieces,
        model: &ModelConfig,
    ) -> anyhow::Result<Self> {
        self.mirrored_tokens = self
            .episodes
            .iter()
            .map(|e| {
                let sentence = mirror_instruction(&e.record.instruction);
                tokenizer.encode(&sentence, model.text_max_len)
            })
            .collect::<anyhow::Result<_>>()?;
        Ok(self)
    }

    /// Episodes held.
    pub fn len(&self) -> usize {
        self.episodes.len()
    }

    /// Whether no episode is held.
    pub fn is_empty(&self) -> bool {
        self.episodes.is_empty()
    }

    /// The fraction of episodes whose label is visible.
    pub fn label_fraction(&self) -> f64 {
        self.sampling.label_fraction()
    }

    /// An episode.
    pub fn episode(&self, i: usize) -> &Episode {
        &self.episodes[i]
    }

    /// Builds the tensors of a batch of segments.
    pub fn batch(
        &self,
        segments: Vec<Segment>,
        labeled: usize,
        eps: &[f32],
        time: usize,
        model: &ModelConfig,
        device: &Device,
    ) -> Batch {
        let n = segments.len();
        let bins = Bins::of(model);
        let mut actions = Vec::with_capacity(n * time * AXES);
        for s in &segments {
            let e = &self.episodes[s.episode];
            for t in 0..time {
                let a = match (t < s.len, s.mirror) {
                    (false, _) => [0.0; AXES],
                    (true, false) => e.action(s.start + t),
                    (true, true) => mirror_action(e.action(s.start + t)),
                };
                actions.extend(a.iter().map(|&v| bins.index(v) as i64));
            }
        }
        let Rows { rows, valid, mask } = Rows::of(&segments, time, model, &self.sampling);
        let posterior_frames = model.posterior_frames;
        let state_targets = (model.state_targets > 0)
            .then(|| self.state_targets(&segments, time, model.state_targets, device));
        let goal_targets = model
            .goal_head
            .then(|| self.goal_targets(&segments, time, device));
        let moved_blocks = model
            .block_head
            .then(|| self.moved_blocks(&segments, device));
        let frames = self.frames(&segments, &rows, model.image_size);
        Batch {
            labeled,
            patches: patch_tensor(&frames, model, device),
            posterior_frames,
            valid: Tensor::from_data(TensorData::new(valid, [n, time]), device),
            step_mask: Tensor::from_data(TensorData::new(mask, [n, time]), device),
            actions: Tensor::from_data(TensorData::new(actions, [n, time, AXES]), device),
            labels: self.text(&segments[..labeled], device),
            eps: Tensor::from_data(TensorData::new(eps.to_vec(), [n, model.z_dim]), device),
            state_targets,
            goal_targets,
            moved_blocks,
            segments,
        }
    }

    /// Effector then blocks, (x, y) each, scaled to [-1, 1] over the board; y negated for
    /// mirrored segments; zeros on padding (masked out of the loss).
    fn state_targets(
        &self,
        segments: &[Segment],
        time: usize,
        count: usize,
        device: &Device,
    ) -> Tensor<2> {
        let mut out = Vec::with_capacity(segments.len() * time * count);
        for s in segments {
            let e = &self.episodes[s.episode];
            for t in 0..time {
                let state = (t < s.len).then(|| e.state(s.start + t).ok()).flatten();
                let mut row = vec![0.0f32; count];
                if let Some(state) = state {
                    let points = std::iter::once(state.effector)
                        .chain(state.blocks.iter().map(|b| b.position));
                    for (k, p) in points.take(count / 2).enumerate() {
                        row[2 * k..2 * k + 2].copy_from_slice(&board_coordinates(p, s.mirror));
                    }
                }
                out.extend(row);
            }
        }
        Tensor::from_data(TensorData::new(out, [segments.len() * time, count]), device)
    }

    /// Each segment's moved block (0 where the episode's states cannot tell, which stored
    /// episodes always can).
    fn moved_blocks(&self, segments: &[Segment], device: &Device) -> Tensor<1, Int> {
        let blocks: Vec<i64> = segments
            .iter()
            .map(|s| {
                let e = &self.episodes[s.episode];
                let end = e.state(e.length()).ok();
                end.and_then(|end| moved_block(e, &end)).unwrap_or(0) as i64
            })
            .collect();
        Tensor::from_data(TensorData::new(blocks, [segments.len()]), device)
    }

    /// The moved block's position at each step, then at the episode's end, scaled as the
    /// state targets (y negated for mirrored segments); zeros on padding.
    fn goal_targets(&self, segments: &[Segment], time: usize, device: &Device) -> Tensor<2> {
        let mut out = Vec::with_capacity(segments.len() * time * GOAL_TARGETS);
        for s in segments {
            let e = &self.episodes[s.episode];
            let end = e.state(e.length()).ok();
            let block = end.as_ref().and_then(|end| moved_block(e, end));
            for t in 0..time {
                let mut row = [0.0f32; GOAL_TARGETS];
                let now = (t < s.len).then(|| e.state(s.start + t).ok()).flatten();
                if let (Some(b), Some(now), Some(end)) = (block, now, &end) {
                    row[..2].copy_from_slice(&board_coordinates(now.blocks[b].position, s.mirror));
                    row[2..].copy_from_slice(&board_coordinates(end.blocks[b].position, s.mirror));
                }
                out.extend(row);
            }
        }
        Tensor::from_data(
            TensorData::new(out, [segments.len() * time, GOAL_TARGETS]),
            device,
        )
    }

    /// The RGB bytes of each (segment, observation) row: stored or rendered, mirrored where
    /// the segment is (the image mirror of the recorded frame, exact by construction; the
    /// physics is not mirror-exact under rapier, so mirrored episodes are never re-simulated),
    /// blank for padding. Rendered in parallel.
    fn frames(
        &self,
        segments: &[Segment],
        rows: &[(usize, Option<usize>)],
        size: usize,
    ) -> Vec<Vec<u8>> {
        rows.par_iter()
            .map(|&(k, t)| match t {
                None => vec![0u8; size * size * 3],
                Some(t) => {
                    let s = &segments[k];
                    let frame = self.episodes[s.episode].frame(t);
                    if s.mirror {
                        mirror_frame(&frame).rgb
                    } else {
                        frame.rgb
                    }
                }
            })
            .collect()
    }

    fn text(&self, segments: &[Segment], device: &Device) -> Option<Labels> {
        if segments.is_empty() {
            return None;
        }
        let tokens = |s: &Segment| {
            if s.mirror {
                &self.mirrored_tokens[s.episode]
            } else {
                &self.tokens[s.episode]
            }
        };
        let len = segments.iter().map(|s| tokens(s).len()).max().unwrap_or(1);
        let (mut ids, mut valid) = (Vec::new(), Vec::new());
        for s in segments {
            let t = tokens(s);
            for i in 0..len {
                ids.push(t.get(i).map_or(0, |&v| v as i64));
                valid.push(i < t.len());
            }
        }
        Some(Labels::Text(
            Tensor::from_data(TensorData::new(ids, [segments.len(), len]), device),
            Tensor::from_data(TensorData::new(valid, [segments.len(), len]), device),
        ))
    }
}

impl Demonstrations for Corpus {
    fn sampling(&self) -> &Sampling {
        &self.sampling
    }

    fn batch(
        &self,
        segments: Vec<Segment>,
        labeled: usize,
        eps: &[f32],
        time: usize,
        model: &ModelConfig,
        device: &Device,
    ) -> Batch {
        Corpus::batch(self, segments, labeled, eps, time, model, device)
    }

    fn can_mirror(&self) -> bool {
        self.mirrored_tokens.len() == self.episodes.len()
    }
}

/// The block the episode displaces most between its first and last state: the one its task
/// moves, read off the demonstration itself (no label).
pub fn moved_block(episode: &Episode, end: &SimState) -> Option<usize> {
    let start = episode.state(0).ok()?;
    end.most_moved_since(&start).map(|(k, _)| k)
}

/// A board point scaled to [-1, 1] over the board; y negated for a mirrored segment.
fn board_coordinates(p: Vec2, mirror: bool) -> [f32; 2] {
    let y = if mirror { -p.y } else { p.y };
    [(p.x - BOARD_X_MID) / BOARD_X_HALF, y / Y_MAX]
}

/// Whether the objective samples from every episode, labels unused.
fn uses_all(objective: Objective) -> bool {
    matches!(
        objective,
        Objective::NoLLab | Objective::SelfSupervised | Objective::Unconditioned
    )
}
