//! Model and training configuration: plain serde structs that mirror the TOML files in
//! assets/configs/. Every size of the model comes from here; `config_file` reads them.

use anyhow::ensure;
use serde::{Deserialize, Serialize};

/// A whole config file: `[model]` and `[train]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    /// Sizes of every module.
    pub model: ModelConfig,
    /// Objective, optimiser and schedule.
    pub train: TrainConfig,
}

/// Sizes of the GROOT-2 modules (paper appendix A, scaled).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// Frame side in pixels (frames are square).
    pub image_size: usize,
    /// ViT patch side in pixels; must divide `image_size` (8 for the conv stem).
    pub patch_size: usize,
    /// How a patch becomes a token (see [`Stem`]).
    #[serde(default)]
    pub stem: Stem,
    /// Width of the conv stem's first layer (unused by the linear stem).
    #[serde(default = "default_stem_width")]
    pub stem_width: usize,
    /// Width of every token.
    pub d_model: usize,
    /// Attention heads in every transformer; must divide `d_model`.
    pub heads: usize,
    /// Hidden width of every MLP, as a multiple of `d_model`.
    pub mlp_ratio: usize,
    /// Blocks of the vision backbone.
    pub vit_layers: usize,
    /// Blocks of the text transformer (trained from scratch).
    pub text_layers: usize,
    /// Blocks of the non-causal instruction encoder.
    pub encoder_layers: usize,
    /// Blocks of the causal Transformer-XL decoder.
    pub decoder_layers: usize,
    /// Dimension of the latent z.
    pub z_dim: usize,
    /// Longest sentence, in word pieces; longer ones are truncated.
    pub text_max_len: usize,
    /// Longest instruction video, in frames; longer ones are subsampled evenly.
    pub video_max_len: usize,
    /// Frames the posterior e(z | o_1:N) sees: this many spread evenly over the whole
    /// episode, first and last frame included, in training and in evaluation alike. 0: the
    /// posterior sees the training segment itself (at most
    /// `video_max_len` frames of a reference video).
    #[serde(default)]
    pub posterior_frames: usize,
    /// Add a linear readout of the whole patch grid to each pre-fused token (not in the
    /// paper, which pools frames only by cross-attention from z). With it and board-centred
    /// pixels the cpu config's BC left the actions' marginal entropy within 400 steps; without
    /// both it had not after 1,200. Which of the two mattered was not measured.
    #[serde(default)]
    pub spatial_readout: bool,
    /// Each video token x^v is a linear readout of the whole patch grid instead of the
    /// paper's spatial mean: without a ViT layer after the conv stem, the mean of its local
    /// features says what is on the board but not where.
    #[serde(default)]
    pub spatial_video: bool,
    /// Outputs of a linear head that predicts, from each frame's patch grid, the board
    /// positions of the effector and of every block (2 + 2 x blocks: 18 for eight blocks);
    /// 0 for none. An auxiliary loss, not in the paper: it gives the backbone a dense signal
    /// about where things are, which behaviour cloning alone gives it slowly.
    #[serde(default)]
    pub state_targets: usize,
    /// A linear head on the policy's hidden state (not in the paper) that predicts, at every
    /// step, where the demonstration's moved block is now and where it ends up (4 normalised
    /// coordinates, [`crate::model::GOAL_TARGETS`]). The moved block is the one the episode
    /// displaces most, read off its first and last stored states: no label is used. It asks
    /// the policy, in the layout before it, for the two things an instruction names, and asks
    /// the posterior (which sees the last frame) to carry where the block went.
    #[serde(default)]
    pub goal_head: bool,
    /// A linear head on z itself (not in the paper) that names the block the demonstration
    /// moves ([`crate::model::BLOCK_CLASSES`]-way, cross-entropy): the sentence's latent on
    /// labeled segments, the posterior's sample on unlabeled ones. A probe of the 20,000-step
    /// demo found its sentence latents name the block no better than chance (15.2% against
    /// 11.6% for the commonest block), so nothing in z told the policy which block to push.
    #[serde(default)]
    pub block_head: bool,
    /// Lead a video's instruction tokens with x^v_N - x^v_1, the change between its last and
    /// first frame (not in the paper). After the encoder's LayerNorm the change, small beside
    /// what every frame of an episode shares, is as loud as a frame: what a video asks for is
    /// what changed. A one-frame video (the prior's) has a zero change. Needs
    /// `posterior_frames > 0`.
    #[serde(default)]
    pub change_token: bool,
    /// Give labels (sentences, and returns on Atari) an encoder of their own (same shape)
    /// instead of sharing the video's (the paper shares one). With one encoder the alignment term, although the label's
    /// Gaussian is stop-gradiented, moves the weights the sentences go through too, and the
    /// cheapest way to align is every latent alike: within 250 steps the sentences' latents
    /// collapsed onto one point with the videos' (KL(text || video) 0.2, docs/design.md §5.3).
    #[serde(default)]
    pub separate_text_encoder: bool,
    /// Modulate the patch tokens by z before pre-fusion pools them (FiLM, as RT-1 conditions
    /// its image tokens on the instruction; not in the paper): channels scaled by 1 + gamma(z)
    /// and shifted by beta(z), so the spatial readout can see where what z names is.
    #[serde(default)]
    pub film: bool,
    /// Initial log-variance of every Gaussian the encoder outputs (the bias of its head; 0:
    /// unit variance, burn's default). Negative starts z nearly deterministic, so that the
    /// policy can learn to read z before sampling noise drowns it (not in the paper).
    #[serde(default)]
    pub log_var_init: f32,
    /// Transformer-XL memory: each step attends to itself and this many previous steps (0:
    /// to itself only, a policy without history).
    pub memory: usize,
    /// Axes of the categorical action head: 2 for the tabletop's (x, y) delta, 1 for Atari's
    /// one discrete action (an ALE action number, so every game shares one head).
    #[serde(default = "default_action_axes")]
    pub action_axes: usize,
    /// Bins per action axis of the categorical action head (Atari: ALE's 18 actions).
    pub action_bins: usize,
    /// Actions are clipped to [-action_range, action_range] per axis before binning.
    pub action_range: f32,
}

/// How the backbone turns pixels into patch tokens.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stem {
    /// ViT's linear patch embedding.
    #[default]
    Linear,
    /// Three strided convolutions with ReLUs (5x5 / 2, 3x3 / 2, 3x3 / 2; widths `stem_width`,
    /// `2 stem_width`, `d_model`): an `image_size / 8` grid of tokens, so `patch_size` must be
    /// 8. Not in the paper (CLIP's ViT/32): overlapping, weight-shared filters localise small
    /// blocks from few episodes, where a linear embedding from scratch memorises layouts.
    Conv,
}

fn default_stem_width() -> usize {
    32
}

/// Action axes of the tabletop (x, y).
pub const AXES: usize = 2;

fn default_action_axes() -> usize {
    AXES
}

/// The most parameters a model may have: 2 GB of f32 (paper.toml has about 0.4 G).
pub const MAX_PARAMS: usize = 1 << 29;

/// The conv stem's total stride: three stride-2 layers.
pub const CONV_STRIDE: usize = 8;

/// Which terms of the objective are on (the ablations of docs/design.md §6.1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Objective {
    /// GROOT-2: L_dem on unlabeled segments, L_lab on labeled ones (eq. 4).
    Full,
    /// Without L_lab: labeled segments are trained with L_dem, their labels unused.
    NoLLab,
    /// Without L_dem's constraint: unlabeled segments get BC from the posterior and no KL
    /// (the autoencoder of the paper's ablation); labeled segments keep L_lab.
    NoLDem,
    /// GROOT-1 style: labels ignored, every segment gets the VAE ELBO of eq. 1 with a
    /// standard-normal prior (k = 0).
    SelfSupervised,
    /// Labeled segments only, with L_lab; unlabeled segments are not sampled.
    LanguageOnly,
    /// Behaviour cloning with z = 0: no instruction at all.
    Unconditioned,
}

impl Objective {
    /// Whether the objective trains the learned prior e(z | o_1), through L_dem's KL (full,
    /// no_l_lab). The others leave it as initialised: the self-supervised ELBO takes its KL
    /// to N(0, I), no_l_dem and unconditioned take none, language_only sees no unlabeled
    /// segment.
    pub fn trains_prior(self) -> bool {
        matches!(self, Objective::Full | Objective::NoLLab)
    }
}

/// Objective, optimiser and schedule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// Which terms of the loss are on.
    pub objective: Objective,
    /// Frames per training segment (paper: 128).
    pub segment: usize,
    /// Segments per batch.
    pub batch: usize,
    /// Peak learning rate.
    pub lr: f64,
    /// Linear warm-up steps from `lr / warmup` to `lr`.
    pub warmup: usize,
    /// AdamW decoupled weight decay (paper: 0.001).
    pub weight_decay: f32,
    /// AdamW epsilon (burn's default 1e-5 differs from PyTorch's 1e-8).
    pub epsilon: f32,
    /// Weight of KL(posterior || prior) in L_dem (eq. 2).
    pub beta1: f32,
    /// Weight of the alignment NLL in L_lab (eq. 3).
    pub beta2: f32,
    /// Steps over which beta1 and beta2 ramp linearly from 0 to their values (0: from the
    /// first step). Not in the paper: at this scale both terms otherwise pin the posterior
    /// to the prior before the policy has learnt to read z (docs/design.md §5.3).
    #[serde(default)]
    pub beta_warmup: usize,
    /// Free bits (Kingma et al. 2016): nats of KL(posterior || prior) per unlabeled segment
    /// that cost nothing, i.e. the KL term is beta1 * max(KL, free_bits) (0: the paper's
    /// beta1 * KL). Not in the paper: below it the posterior may carry the task for free
    /// while the policy learns to read it.
    #[serde(default)]
    pub free_bits: f32,
    /// Global gradient-norm clip (over all parameters together, as PyTorch's).
    pub clip_norm: f32,
    /// Steps between checkpoints.
    pub checkpoint_every: usize,
    /// Seed of initialisation and of batch sampling.
    pub seed: u64,
    /// Fraction of episodes whose label is visible; absent means the dataset's own split.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub label_fraction: Option<f64>,
    /// Episodes held out of training for validation (seeded by the dataset's seed, so every
    /// run on one dataset holds out the same ones); at most a fifth of the dataset.
    #[serde(default = "default_val_episodes")]
    pub val_episodes: usize,
    /// Steps between validation passes (and after the last step).
    #[serde(default = "default_val_every")]
    pub val_every: usize,
    /// Weight of the auxiliary state loss (summed squared error of the normalised positions
    /// over a segment's steps) when the model has a state head.
    #[serde(default = "default_state_weight")]
    pub state_weight: f32,
    /// Weight of the auxiliary goal loss (summed squared error of the goal head's four
    /// normalised coordinates over a segment's steps) when the model has a goal head.
    #[serde(default = "default_state_weight")]
    pub goal_weight: f32,
    /// Weight of the block head's cross-entropy (nats per segment) when the model has one.
    #[serde(default = "default_state_weight")]
    pub block_weight: f32,
    /// Train on the exact left-right mirror of each sampled segment with probability 1/2
    /// (frames, states, actions and the words left/right swapped).
    #[serde(default)]
    pub mirror: bool,
    /// Cosine decay of the learning rate, from `lr` at the end of the warm-up to `lr_final`
    /// at this step (and `lr_final` after it); 0 keeps `lr` constant.
    #[serde(default)]
    pub decay_steps: usize,
    /// Where the cosine decay ends.
    #[serde(default)]
    pub lr_final: f64,
}

fn default_val_episodes() -> usize {
    200
}

fn default_state_weight() -> f32 {
    1.0
}

fn default_val_every() -> usize {
    200
}

impl Config {
    /// The TOML text of this config.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("configs are plain data")
    }

    /// Rejects sizes the modules cannot be built with, before anything is allocated.
    pub fn check(&self) -> anyhow::Result<()> {
        let m = &self.model;
        self.check_bounds()?;
        ensure!(
            m.patch_size > 0 && m.image_size.is_multiple_of(m.patch_size),
            "image_size {} is not a multiple of patch_size {}",
            m.image_size,
            m.patch_size
        );
        ensure!(
            m.stem == Stem::Linear || (m.patch_size == CONV_STRIDE && m.stem_width > 0),
            "the conv stem needs patch_size {CONV_STRIDE} (got {}) and a positive stem_width",
            m.patch_size
        );
        ensure!(
            m.heads > 0 && m.d_model.is_multiple_of(m.heads),
            "d_model {} is not a multiple of heads {}",
            m.d_model,
            m.heads
        );
        ensure!(
            m.z_dim > 0 && m.mlp_ratio > 0,
            "z_dim and mlp_ratio must be positive"
        );
        ensure!(
            m.action_bins >= 2,
            "action_bins must be at least 2, got {}",
            m.action_bins
        );
        ensure!(m.action_range > 0.0, "action_range must be positive");
        ensure!(
            m.video_max_len >= 1 && m.text_max_len >= 3,
            "video_max_len and text_max_len must be positive (text_max_len >= 3)"
        );
        let t = &self.train;
        ensure!(
            t.segment >= 2 && t.segment <= m.video_max_len,
            "segment {} must be in 2..=video_max_len ({})",
            t.segment,
            m.video_max_len
        );
        ensure!(t.batch >= 1, "batch must be positive");
        ensure!(
            t.lr > 0.0 && t.warmup >= 1,
            "lr and warmup must be positive"
        );
        ensure!(
            t.decay_steps == 0 || (t.decay_steps > t.warmup && (0.0..=t.lr).contains(&t.lr_final)),
            "decay_steps must be 0 or past the warm-up, and lr_final within 0..=lr"
        );
        ensure!(
            t.clip_norm > 0.0 && t.checkpoint_every >= 1 && t.val_every >= 1,
            "clip_norm, checkpoint_every and val_every must be positive"
        );
        Ok(())
    }

    /// Every size within a bound a 2-core CPU or one GPU could hold, named in the error.
    fn check_bounds(&self) -> anyhow::Result<()> {
        let (m, t) = (&self.model, &self.train);
        let sizes: [(&str, usize, usize, usize); 20] = [
            ("image_size", m.image_size, 1, 1024),
            ("patch_size", m.patch_size, 1, 1024),
            ("stem_width", m.stem_width, 0, 1024),
            ("d_model", m.d_model, 1, 4096),
            ("heads", m.heads, 1, 64),
            ("mlp_ratio", m.mlp_ratio, 1, 16),
            ("vit_layers", m.vit_layers, 0, 64),
            ("text_layers", m.text_layers, 0, 64),
            ("encoder_layers", m.encoder_layers, 0, 64),
            ("decoder_layers", m.decoder_layers, 0, 64),
            ("z_dim", m.z_dim, 1, 4096),
            ("text_max_len", m.text_max_len, 3, 4096),
            ("video_max_len", m.video_max_len, 1, 4096),
            ("posterior_frames", m.posterior_frames, 0, m.video_max_len),
            ("state_targets", m.state_targets, 0, 1024),
            ("memory", m.memory, 0, 4096),
            ("action_axes", m.action_axes, 1, 8),
            ("action_bins", m.action_bins, 2, 1024),
            ("batch", t.batch, 1, 65_536),
            ("val_episodes", t.val_episodes, 0, 1_000_000),
        ];
        for (name, value, low, high) in sizes {
            ensure!(
                (low..=high).contains(&value),
                "{name} = {value} is outside {low}..={high}"
            );
        }
        ensure!(
            m.action_range.is_finite()
                && t.lr.is_finite()
                && t.beta1.is_finite()
                && t.beta2.is_finite(),
            "action_range, lr, beta1 and beta2 must be finite"
        );
        ensure!(
            !m.change_token || m.posterior_frames > 0,
            "change_token needs posterior_frames > 0 (a video whose every frame is valid)"
        );
        ensure!(
            t.free_bits.is_finite() && t.free_bits >= 0.0,
            "free_bits = {} must be a finite number of nats >= 0",
            t.free_bits
        );
        for (name, weight) in [
            ("state_weight", t.state_weight),
            ("goal_weight", t.goal_weight),
            ("block_weight", t.block_weight),
        ] {
            ensure!(
                weight.is_finite() && weight >= 0.0,
                "{name} = {weight} must be a finite weight >= 0"
            );
        }
        Ok(())
    }
}

impl TrainConfig {
    /// The optimiser this config trains with: AdamW with its epsilon and weight decay.
    pub fn optimizer(&self) -> crate::kernels::AdamW {
        crate::kernels::AdamW::new(self.epsilon as f32, self.weight_decay as f32)
    }
}

impl ModelConfig {
    /// Patches per frame.
    pub fn patches(&self) -> usize {
        (self.image_size / self.patch_size).pow(2)
    }

    /// Floats per patch (RGB).
    pub fn patch_dim(&self) -> usize {
        self.patch_size * self.patch_size * 3
    }

    /// The side of the pixel squares [`patchify`](super::backbone::patchify) cuts for the
    /// backbone: a patch for the linear stem, the whole frame for the conv stem.
    pub fn input_patch(&self) -> usize {
        match self.stem {
            Stem::Linear => self.patch_size,
            Stem::Conv => self.image_size,
        }
    }

    /// The shape `[patches, floats]` of one frame's backbone input.
    pub fn input_shape(&self) -> [usize; 2] {
        let side = self.input_patch();
        [(self.image_size / side).pow(2), side * side * 3]
    }

    /// An upper bound on the model's parameter count (within a few percent of it), from the
    /// sizes alone: what building it would allocate, known before anything is built.
    pub fn param_estimate(&self, vocab: usize) -> u128 {
        let n = |x: usize| x as u128;
        let flag = |b: bool| u128::from(b);
        let (d, z, mlp) = (n(self.d_model), n(self.z_dim), n(self.mlp_ratio));
        let linear = |from: u128, to: u128| from * to + to;
        let block = 4 * linear(d, d) + linear(d, mlp * d) + linear(mlp * d, d) + 4 * d;
        let encoders = 1 + flag(self.separate_text_encoder);
        let blocks = n(self.vit_layers)
            + n(self.text_layers)
            + encoders * n(self.encoder_layers)
            + n(self.decoder_layers);
        let stem = match self.stem {
            Stem::Linear => linear(n(self.patch_dim()), d),
            Stem::Conv => {
                let w = n(self.stem_width);
                linear(25 * 3, w) + linear(9 * w, 2 * w) + linear(9 * 2 * w, d)
            }
        };
        let grid = linear(n(self.patches()) * d, d);
        let encoder = (4 + n(self.video_max_len.max(self.text_max_len) + 1)) * d + linear(d, 2 * z);
        let pre_fusion = linear(z, d) * (1 + 2 * flag(self.film))
            + 4 * linear(d, d)
            + flag(self.spatial_readout) * grid
            + 4 * d;
        blocks * block
            + 2 * d * (4 + encoders) // the stacks' and decoder's final norms
            + stem
            + n(self.patches()) * d
            + n(vocab) * d
            + n(self.text_max_len) * d
            + encoders * encoder
            + linear(1, mlp * d) + linear(mlp * d, d) // the return MLP
            + pre_fusion
            + n(self.decoder_layers) * n(self.heads) * n(self.memory + 1)
            + linear(d, n(self.action_axes * self.action_bins))
            + flag(self.state_targets > 0) * linear(n(self.patches()) * d, n(self.state_targets))
            + flag(self.goal_head) * linear(d, n(super::GOAL_TARGETS))
            + flag(self.block_head) * linear(n(self.z_dim), n(super::BLOCK_CLASSES))
            + flag(self.spatial_video) * grid
    }

    /// Refuses a model of more than [`MAX_PARAMS`] parameters (by [`Self::param_estimate`])
    /// before any of it is allocated.
    pub fn check_size(&self, vocab: usize) -> anyhow::Result<()> {
        let params = self.param_estimate(vocab);
        ensure!(
            params <= MAX_PARAMS as u128,
            "the model would have about {params} parameters, more than the {MAX_PARAMS} (2 GB of f32) groot builds"
        );
        Ok(())
    }

    /// Which of a video's `len` frames the posterior sees (see `posterior_frames`).
    pub fn posterior_indices(&self, len: usize) -> Vec<usize> {
        if self.posterior_frames == 0 {
            return subsample(len, self.video_max_len);
        }
        spread(len, self.posterior_frames)
    }
}

/// Exactly `count` indices spread evenly over `0..len`, first and last included (repeated
/// when `len < count`).
pub fn spread(len: usize, count: usize) -> Vec<usize> {
    if count == 1 || len <= 1 {
        return vec![0; count];
    }
    (0..count)
        .map(|i| (i * (len - 1) + (count - 1) / 2) / (count - 1))
        .collect()
}

/// Indices of at most `limit` frames spread evenly over `len` (all of them when `len <= limit`).
pub fn subsample(len: usize, limit: usize) -> Vec<usize> {
    if len <= limit {
        return (0..len).collect();
    }
    (0..limit)
        .map(|i| i * (len - 1) / (limit - 1).max(1))
        .collect()
}

/// Collapses a multi-line message (toml, store errors) onto one line.
pub(crate) fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn posterior_frames_spread_over_the_whole_video_first_and_last_included() {
        assert_eq!(spread(50, 8), vec![0, 7, 14, 21, 28, 35, 42, 49]);
        assert_eq!(spread(3, 5), vec![0, 1, 1, 2, 2]);
        assert_eq!(spread(1, 3), vec![0, 0, 0]);
        assert_eq!(spread(9, 1), vec![0]);
        assert_eq!(subsample(5, 8), vec![0, 1, 2, 3, 4]);
        assert_eq!(subsample(9, 3), vec![0, 4, 8]);
    }

    const TINY: &str = include_str!("../../assets/configs/tiny.toml");

    #[test]
    fn sizes_out_of_bounds_are_refused_by_name_before_anything_is_built() {
        for (line, bad) in [
            ("d_model = 32", "d_model = 0"),
            ("image_size = 16", "image_size = 65536"),
            ("vit_layers = 1", "vit_layers = 100000"),
            ("text_max_len = 24", "text_max_len = 100000000"),
            ("action_bins = 11", "action_bins = 1000000000"),
            ("memory = 6", "memory = 1000000000000000"),
            ("posterior_frames = 4", "posterior_frames = 17"),
        ] {
            let name = bad.split(' ').next().unwrap();
            let err = Config::parse(&TINY.replace(line, bad))
                .unwrap_err()
                .to_string();
            assert!(
                err.starts_with(name) && err.contains("outside"),
                "{bad}: {err}"
            );
        }
        for text in [
            TINY,
            include_str!("../../assets/configs/cpu.toml"),
            include_str!("../../assets/configs/paper.toml"),
            include_str!("../../assets/configs/atari.toml"),
        ] {
            Config::parse(text).unwrap();
        }
    }
}
