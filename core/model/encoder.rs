//! The instruction encoder e(z|c): one non-causal transformer for every modality, each
//! token marked with a learned [VID], [TXT] or [RET] embedding, ending in a diagonal
//! Gaussian over z. The prior e(z|o_1) is this same encoder on the first frame alone.

use burn::module::{Module, Param};
use burn::nn::{Linear, LinearConfig};
use burn::tensor::{Bool, Device, Tensor, TensorData};

use super::backbone::learned;
use super::block::{Stack, padding_mask};
use super::config::ModelConfig;
use super::gaussian::{Gaussian, LOG_VAR_MAX, LOG_VAR_MIN};

/// The modality an instruction comes in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Modality {
    /// A video: one token per frame (the spatial mean of its patch tokens).
    Video = 0,
    /// A sentence: one token per word piece.
    Text = 1,
    /// A desired return: one token.
    Return = 2,
}

/// Markers, positions, a summary token read out by the Gaussian head, and the blocks.
#[derive(Module, Debug)]
pub struct InstructionEncoder {
    markers: Param<Tensor<2>>,
    position: Param<Tensor<2>>,
    summary: Param<Tensor<2>>,
    stack: Stack,
    head: Linear,
}

impl InstructionEncoder {
    /// An encoder sized by `config`.
    pub fn new(config: &ModelConfig, device: &Device) -> Self {
        let d = config.d_model;
        let max_len =
            config.video_max_len.max(config.text_max_len) + usize::from(config.change_token);
        Self {
            markers: learned([3, d], device),
            position: learned([max_len, d], device),
            summary: learned([1, d], device),
            stack: Stack::new(
                config.encoder_layers,
                d,
                config.heads,
                config.mlp_ratio,
                device,
            ),
            head: gaussian_head(config, device),
        }
    }

    /// e(z | tokens).
    ///
    /// # Shapes
    /// - tokens: `[batch, len, d_model]`; valid: `[batch, len]` (false on padding)
    /// - returns mu and log-variance, `[batch, z_dim]` each
    pub fn forward(
        &self,
        tokens: Tensor<3>,
        valid: Tensor<2, Bool>,
        modality: Modality,
    ) -> Gaussian {
        let [batch, len, d] = tokens.dims();
        let m = modality as usize;
        let marker = self.markers.val().slice(m..m + 1).unsqueeze_dim::<3>(0);
        let position = self.position.val().slice(0..len).unsqueeze_dim(0);
        let x = tokens + marker + position;
        let summary = self
            .summary
            .val()
            .unsqueeze_dim::<3>(0)
            .expand([batch, 1, d]);
        let x = Tensor::cat(vec![summary, x], 1); // [batch, 1 + len, d]
        let valid = Tensor::cat(
            vec![
                Tensor::<2, Bool>::full([batch, 1], true, &valid.device()),
                valid,
            ],
            1,
        );
        let out = self.stack.forward(x, Some(padding_mask(valid)));
        let params = self
            .head
            .forward(out.slice([0..batch, 0..1]).squeeze_dim::<2>(1));
        let [mu, log_var] = split_half(params);
        Gaussian {
            mu,
            log_var: log_var.clamp(LOG_VAR_MIN, LOG_VAR_MAX),
        }
    }
}

/// The linear head to (mu, log-variance), its log-variance biases at `log_var_init`.
fn gaussian_head(config: &ModelConfig, device: &Device) -> Linear {
    let mut head = LinearConfig::new(config.d_model, 2 * config.z_dim).init(device);
    if config.log_var_init != 0.0 {
        let z = config.z_dim;
        let bias = head.bias.take().expect("Linear has a bias by default");
        let mut values = bias.val().try_into_vec_as::<f32>().expect("a float bias");
        values[z..].fill(config.log_var_init);
        let start = Tensor::from_data(TensorData::new(values, [2 * z]), device);
        head.bias = Some(Param::from_tensor(start));
    }
    head
}

fn split_half(x: Tensor<2>) -> [Tensor<2>; 2] {
    let [batch, width] = x.dims();
    let half = width / 2;
    [
        x.clone().slice([0..batch, 0..half]),
        x.slice([0..batch, half..width]),
    ]
}
