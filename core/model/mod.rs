//! The GROOT-2 model (paper appendix A; docs/design.md §5): a vision backbone (a conv stem
//! or ViT patches, then optional ViT blocks), a text transformer and a return MLP feeding
//! the instruction encoder (sentences through an encoder of their own when the config asks)
//! that outputs a Gaussian over z; pre-fusion of z with each frame; a causal
//! Transformer-XL decoder; a categorical action head.

pub mod action;
pub mod agent;
pub mod attention;
pub mod backbone;
pub mod block;
pub mod config;
pub mod config_file;
pub mod decoder;
pub mod encoder;
pub mod fusion;
pub mod gaussian;
pub mod text;
pub mod weights;

use burn::module::Module;
use burn::tensor::{Bool, Device, Int, Tensor};

pub use action::{AXES, ActionHead, Bins};
pub use agent::Agent;
pub use config::{Config, ModelConfig, Objective, Stem, TrainConfig};
pub use decoder::Memory;
pub use encoder::Modality;
pub use gaussian::Gaussian;
pub use text::WordPieces;

use backbone::Backbone;
use block::Mlp;
use decoder::Decoder;
use encoder::InstructionEncoder;
use fusion::PreFusion;
use text::TextEncoder;

/// Outputs of the goal head (`ModelConfig::goal_head`): the moved block's normalised (x, y)
/// now, then where the episode leaves it.
pub const GOAL_TARGETS: usize = 4;
/// Classes of the block head (`ModelConfig::block_head`): the tabletop's most blocks.
pub const BLOCK_CLASSES: usize = 8;

/// A batch of labels, as the encoder reads them: tokenized sentences, or desired returns.
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)] // one per batch: boxing would buy nothing
pub enum Labels {
    /// Word-piece ids and their validity, `[batch, len]` each.
    Text(Tensor<2, Int>, Tensor<2, Bool>),
    /// Normalised returns, `[batch]`.
    Return(Tensor<1>),
}

impl Labels {
    /// Labels in the batch.
    pub fn len(&self) -> usize {
        match self {
            Labels::Text(ids, _) => ids.dims()[0],
            Labels::Return(r) => r.dims()[0],
        }
    }

    /// Whether the batch has no labels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// All of GROOT-2's learned modules.
#[derive(Module, Debug)]
pub struct Groot {
    backbone: Backbone,
    text: TextEncoder,
    returns: Mlp,
    encoder: InstructionEncoder,
    /// The labels' own encoder (sentences and returns), when the config separates them
    /// (`separate_text_encoder`).
    text_encoder: Option<InstructionEncoder>,
    pre_fusion: PreFusion,
    decoder: Decoder,
    action_head: ActionHead,
    state_head: Option<burn::nn::Linear>,
    goal_head: Option<burn::nn::Linear>,
    block_head: Option<burn::nn::Linear>,
    video_readout: Option<burn::nn::Linear>,
    /// Whether a video's instruction tokens lead with its change token (`change_token`).
    change_token: bool,
    /// Whether the prior is N(0, I) rather than e(z | o_1) (see [`Groot::with_prior_of`]).
    standard_prior: bool,
}

impl Groot {
    /// A freshly initialised model; `vocab` is the tokenizer's vocabulary size.
    pub fn new(config: &ModelConfig, vocab: usize, device: &Device) -> Self {
        let d = config.d_model;
        Self {
            backbone: Backbone::new(config, device),
            text: TextEncoder::new(config, vocab, device),
            returns: Mlp::new(1, d * config.mlp_ratio, d, device),
            encoder: InstructionEncoder::new(config, device),
            text_encoder: config
                .separate_text_encoder
                .then(|| InstructionEncoder::new(config, device)),
            pre_fusion: PreFusion::new(config, device),
            decoder: Decoder::new(config, device),
            action_head: ActionHead::new(config, device),
            state_head: (config.state_targets > 0).then(|| {
                burn::nn::LinearConfig::new(config.patches() * d, config.state_targets).init(device)
            }),
            goal_head: config
                .goal_head
                .then(|| burn::nn::LinearConfig::new(d, GOAL_TARGETS).init(device)),
            block_head: config
                .block_head
                .then(|| burn::nn::LinearConfig::new(config.z_dim, BLOCK_CLASSES).init(device)),
            video_readout: config
                .spatial_video
                .then(|| burn::nn::LinearConfig::new(config.patches() * d, d).init(device)),
            change_token: config.change_token,
            standard_prior: false,
        }
    }

    /// The model whose prior is the one `objective` trains: e(z | o_1) where L_dem's KL trains
    /// it, else N(0, I): the self-supervised ELBO's own prior (GROOT-1, k = 0), and for the
    /// objectives that train no prior a fixed one whose mean, z = 0, is the unconditioned
    /// baseline's latent, rather than an untrained encoder's. A run's "no instruction" and
    /// its KL are read against this prior.
    pub fn with_prior_of(mut self, objective: Objective) -> Self {
        self.standard_prior = !objective.trains_prior();
        self
    }

    /// The auxiliary state head's prediction of each frame's normalised positions (see
    /// `ModelConfig::state_targets`), when the model has one.
    ///
    /// # Shapes
    /// - patch_tokens: `[frames, patches, d_model]` -> `[frames, state_targets]`
    pub fn predict_state(&self, patch_tokens: Tensor<3>) -> Option<Tensor<2>> {
        let head = self.state_head.as_ref()?;
        let [frames, patches, d] = patch_tokens.dims();
        Some(head.forward(patch_tokens.reshape([frames, patches * d])))
    }

    /// Log-probabilities of which block the demonstration moves, from z (see
    /// `ModelConfig::block_head`), when the model has a block head.
    ///
    /// # Shapes
    /// - z: `[batch, z_dim]` -> `[batch, BLOCK_CLASSES]`
    pub fn predict_block(&self, z: Tensor<2>) -> Option<Tensor<2>> {
        let head = self.block_head.as_ref()?;
        Some(burn::tensor::activation::log_softmax(head.forward(z), 1))
    }

    /// The goal head's prediction, at each step, of the moved block's position now and at the
    /// episode's end (see `ModelConfig::goal_head`), when the model has one.
    ///
    /// # Shapes
    /// - hidden: `[batch, chunk, d_model]` (from [`Self::policy_hidden`]) -> `[batch * chunk, GOAL_TARGETS]`
    pub fn predict_goal(&self, hidden: Tensor<3>) -> Option<Tensor<2>> {
        let head = self.goal_head.as_ref()?;
        let [batch, chunk, d] = hidden.dims();
        Some(head.forward(hidden.reshape([batch * chunk, d])))
    }

    /// Patch tokens x^o of each frame.
    ///
    /// # Shapes
    /// - patches: `[frames, patches, patch_dim]` -> `[frames, patches, d_model]`
    pub fn observe(&self, patches: Tensor<3>) -> Tensor<3> {
        self.backbone.forward(patches)
    }

    /// Video tokens x^v: the spatial mean of each frame's patch tokens, or a linear readout
    /// of the whole grid in its place when the config asks for it (`spatial_video`).
    ///
    /// # Shapes
    /// - patch_tokens: `[batch * time, patches, d_model]` -> `[batch, time, d_model]`
    pub fn video_tokens(&self, patch_tokens: Tensor<3>, batch: usize) -> Tensor<3> {
        let [frames, patches, d] = patch_tokens.dims();
        let x = match &self.video_readout {
            Some(readout) => readout.forward(patch_tokens.reshape([frames, 1, patches * d])),
            None => patch_tokens.mean_dim(1), // [frames, 1, d]
        };
        x.reshape([batch, frames / batch, d])
    }

    /// The posterior e(z | o_1:N) over a video.
    ///
    /// # Shapes
    /// - video: `[batch, time, d_model]`; valid: `[batch, time]`
    pub fn posterior(&self, video: Tensor<3>, valid: Tensor<2, Bool>) -> Gaussian {
        let (video, valid) = self.with_change(video, valid);
        self.encoder.forward(video, valid, Modality::Video)
    }

    /// The prior e(z | o_1): the same encoder on the first frame only (whose change token,
    /// when the config has one, is zero: a one-frame video shows no change); N(0, I) for a
    /// model trained without a learned prior ([`Groot::with_prior_of`]).
    pub fn prior(&self, video: Tensor<3>) -> Gaussian {
        let [batch, _, d] = video.dims();
        let first = video.slice([0..batch, 0..1, 0..d]);
        let valid = Tensor::<2, Bool>::full([batch, 1], true, &first.device());
        let prior = self.posterior(first, valid);
        match self.standard_prior {
            true => prior.standard_like(),
            false => prior,
        }
    }

    /// The video's tokens led by x^v_N - x^v_1 when the config asks for a change token
    /// (every frame valid: `posterior_frames > 0`).
    fn with_change(
        &self,
        video: Tensor<3>,
        valid: Tensor<2, Bool>,
    ) -> (Tensor<3>, Tensor<2, Bool>) {
        if !self.change_token {
            return (video, valid);
        }
        let [batch, time, d] = video.dims();
        let first = video.clone().slice([0..batch, 0..1, 0..d]);
        let last = video.clone().slice([0..batch, time - 1..time, 0..d]);
        let lead = Tensor::<2, Bool>::full([batch, 1], true, &video.device());
        (
            Tensor::cat(vec![last - first, video], 1),
            Tensor::cat(vec![lead, valid], 1),
        )
    }

    /// e(z | w_1:M) for tokenized sentences.
    ///
    /// # Shapes
    /// - ids, valid: `[batch, len]`
    pub fn encode_text(&self, ids: Tensor<2, Int>, valid: Tensor<2, Bool>) -> Gaussian {
        let words = self.text.forward(ids, valid.clone());
        let encoder = self.text_encoder.as_ref().unwrap_or(&self.encoder);
        encoder.forward(words, valid, Modality::Text)
    }

    /// e(z | r) for desired returns.
    ///
    /// # Shapes
    /// - returns: `[batch]`
    pub fn encode_return(&self, returns: Tensor<1>) -> Gaussian {
        let [batch] = returns.dims();
        let token = self.returns.forward(returns.reshape([batch, 1, 1]));
        let valid = Tensor::<2, Bool>::full([batch, 1], true, &token.device());
        let encoder = self.text_encoder.as_ref().unwrap_or(&self.encoder);
        encoder.forward(token, valid, Modality::Return)
    }

    /// e(z | c) for a batch of labels of either kind.
    pub fn encode_labels(&self, labels: &Labels) -> Gaussian {
        match labels {
            Labels::Text(ids, valid) => self.encode_text(ids.clone(), valid.clone()),
            Labels::Return(returns) => self.encode_return(returns.clone()),
        }
    }

    /// pi(a_t | o_<=t, z) for a chunk of steps following `memory`: log-probabilities of
    /// every action bin, and the memory after the chunk.
    ///
    /// # Shapes
    /// - z: `[batch, z_dim]`; patch_tokens: `[batch * chunk, patches, d_model]`
    /// - returns `[batch, chunk, action_axes, action_bins]`
    pub fn policy(
        &self,
        z: Tensor<2>,
        patch_tokens: Tensor<3>,
        memory: &Memory,
    ) -> (Tensor<4>, Memory) {
        let (hidden, memory) = self.policy_hidden(z, patch_tokens, memory);
        (self.act(hidden), memory)
    }

    /// The decoder's output that [`Self::policy`] reads its actions from, and the memory
    /// after the chunk.
    ///
    /// # Shapes
    /// - z: `[batch, z_dim]`; patch_tokens: `[batch * chunk, patches, d_model]`
    /// - returns `[batch, chunk, d_model]`
    pub fn policy_hidden(
        &self,
        z: Tensor<2>,
        patch_tokens: Tensor<3>,
        memory: &Memory,
    ) -> (Tensor<3>, Memory) {
        let fused = self.pre_fusion.forward(z, patch_tokens); // [batch, chunk, d_model]
        self.decoder.forward(fused, memory)
    }

    /// log pi(a | .) of every action bin from the policy's hidden state.
    ///
    /// # Shapes
    /// - hidden: `[batch, chunk, d_model]` -> `[batch, chunk, action_axes, action_bins]`
    pub fn act(&self, hidden: Tensor<3>) -> Tensor<4> {
        self.action_head.forward(hidden)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::TensorData;

    #[test]
    fn the_change_token_leads_with_the_last_frame_minus_the_first() {
        let text = include_str!("../../assets/configs/tiny.toml");
        let mut config = Config::parse(text).unwrap().model;
        config.change_token = true;
        let device = Device::flex();
        let model = Groot::new(&config, 8, &device);
        let d = config.d_model;
        let values: Vec<f32> = (0..2 * 3 * d)
            .map(|i| (i % 17) as f32 - 0.5 * (i / d) as f32)
            .collect();
        let video = Tensor::<3>::from_data(TensorData::new(values.clone(), [2, 3, d]), &device);
        let valid = Tensor::<2, Bool>::full([2, 3], true, &device);
        let (tokens, valid) = model.with_change(video, valid);
        assert_eq!(tokens.dims(), [2, 4, d]);
        assert!(valid.all().into_scalar::<bool>());
        let out = tokens.try_into_vec_as::<f32>().unwrap();
        for b in 0..2 {
            for c in 0..d {
                let frame = |t: usize| values[(b * 3 + t) * d + c];
                assert_eq!(out[b * 4 * d + c], frame(2) - frame(0));
                assert_eq!(out[(b * 4 + 1) * d + c], frame(0), "the frames follow");
            }
        }
    }
}
