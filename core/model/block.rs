//! The pre-norm transformer block every transformer here is built from, and its MLP.

use burn::module::Module;
use burn::nn::{LayerNorm, Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Bool, Device, Tensor};

use super::attention::Attention;
use crate::kernels::norm::{layer_norm, layer_norm_config};

/// Two linear layers with a ReLU between. ReLU, not GELU: burn's erf-based GELU costs more
/// than the matmuls around it on the CPU (docs/design.md §2).
#[derive(Module, Debug)]
pub struct Mlp {
    up: Linear,
    down: Linear,
}

impl Mlp {
    /// `d_in` -> `d_hidden` -> `d_out`.
    pub fn new(d_in: usize, d_hidden: usize, d_out: usize, device: &Device) -> Self {
        Self {
            up: LinearConfig::new(d_in, d_hidden).init(device),
            down: LinearConfig::new(d_hidden, d_out).init(device),
        }
    }

    /// Applies the MLP to the last dimension.
    pub fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        self.down.forward(relu(self.up.forward(x)))
    }
}

/// Pre-norm self-attention block: `x + attn(ln(x))`, then `x + mlp(ln(x))`.
#[derive(Module, Debug)]
pub struct Block {
    /// Norm before attention.
    pub norm_attn: LayerNorm,
    /// Self-attention.
    pub attn: Attention,
    norm_mlp: LayerNorm,
    mlp: Mlp,
}

impl Block {
    /// A block of width `d_model`.
    pub fn new(d_model: usize, heads: usize, mlp_ratio: usize, device: &Device) -> Self {
        Self {
            norm_attn: layer_norm_config(d_model).init(device),
            attn: Attention::new(d_model, heads, device),
            norm_mlp: layer_norm_config(d_model).init(device),
            mlp: Mlp::new(d_model, d_model * mlp_ratio, d_model, device),
        }
    }

    /// Self-attention over the whole sequence.
    ///
    /// # Shapes
    /// - x: `[batch, time, d_model]`; mask: `[batch, time, time]`, true = hidden
    pub fn forward(&self, x: Tensor<3>, mask: Option<Tensor<3, Bool>>) -> Tensor<3> {
        let h = layer_norm(&self.norm_attn, x.clone());
        let x = x + self.attn.forward(h.clone(), h, mask);
        self.feed_forward(x)
    }

    /// The second half of the block, for callers that do their own attention.
    pub fn feed_forward(&self, x: Tensor<3>) -> Tensor<3> {
        x.clone() + self.mlp.forward(layer_norm(&self.norm_mlp, x))
    }
}

/// A stack of blocks with a final norm.
#[derive(Module, Debug)]
pub struct Stack {
    blocks: Vec<Block>,
    norm: LayerNorm,
}

impl Stack {
    /// `layers` blocks of width `d_model`.
    pub fn new(
        layers: usize,
        d_model: usize,
        heads: usize,
        mlp_ratio: usize,
        device: &Device,
    ) -> Self {
        Self {
            blocks: (0..layers)
                .map(|_| Block::new(d_model, heads, mlp_ratio, device))
                .collect(),
            norm: layer_norm_config(d_model).init(device),
        }
    }

    /// All blocks, then the norm.
    pub fn forward(&self, mut x: Tensor<3>, mask: Option<Tensor<3, Bool>>) -> Tensor<3> {
        for block in &self.blocks {
            x = block.forward(x, mask.clone());
        }
        layer_norm(&self.norm, x)
    }
}

/// Key-padding mask: `[batch, time]` validity -> `[batch, time, time]`, true where the key
/// is padding.
pub fn padding_mask(valid: Tensor<2, Bool>) -> Tensor<3, Bool> {
    let [batch, time] = valid.dims();
    valid
        .bool_not()
        .unsqueeze_dim::<3>(1)
        .expand([batch, time, time])
}
