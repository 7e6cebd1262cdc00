//! Multi-head attention written out, so that the decoder can attend over cached keys and
//! values (its Transformer-XL memory) and add a learned relative-position bias.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::softmax;
use burn::tensor::{Bool, Device, Tensor};

/// Masked scores get this instead of -inf, so that a fully masked row stays finite.
const MASKED: f32 = -1.0e9;

/// Multi-head attention with separate query, key, value and output projections.
#[derive(Module, Debug)]
pub struct Attention {
    query: Linear,
    key: Linear,
    value: Linear,
    output: Linear,
    heads: usize,
}

/// Keys and values already split into heads: `[batch, heads, time, d_head]` each.
#[derive(Clone, Debug)]
pub struct KeyValue {
    /// Projected keys.
    pub key: Tensor<4>,
    /// Projected values.
    pub value: Tensor<4>,
}

impl Attention {
    /// Projections for `d_model`-wide tokens split into `heads`.
    pub fn new(d_model: usize, heads: usize, device: &Device) -> Self {
        let linear = || LinearConfig::new(d_model, d_model).init(device);
        Self {
            query: linear(),
            key: linear(),
            value: linear(),
            output: linear(),
            heads,
        }
    }

    /// Keys and values of `context`.
    ///
    /// # Shapes
    /// - context: `[batch, time, d_model]` -> `[batch, heads, time, d_head]` twice
    pub fn key_value(&self, context: Tensor<3>) -> KeyValue {
        KeyValue {
            key: self.split(self.key.forward(context.clone())),
            value: self.split(self.value.forward(context)),
        }
    }

    /// Attention of `x` over `context`.
    ///
    /// # Shapes
    /// - x: `[batch, time_q, d_model]`, context: `[batch, time_k, d_model]`
    /// - mask: `[batch, time_q, time_k]`, true where a key is hidden from a query
    pub fn forward(
        &self,
        x: Tensor<3>,
        context: Tensor<3>,
        mask: Option<Tensor<3, Bool>>,
    ) -> Tensor<3> {
        let kv = self.key_value(context);
        self.attend(x, &kv, None, mask)
    }

    /// Attention of `x` over already projected keys and values, with an optional additive
    /// bias on the scores.
    ///
    /// # Shapes
    /// - x: `[batch, time_q, d_model]`; kv: `[batch, heads, time_k, d_head]`
    /// - bias: `[heads, time_q, time_k]`; mask: `[batch, time_q, time_k]` (true = hidden)
    pub fn attend(
        &self,
        x: Tensor<3>,
        kv: &KeyValue,
        bias: Option<Tensor<3>>,
        mask: Option<Tensor<3, Bool>>,
    ) -> Tensor<3> {
        let [batch, time_q, d_model] = x.dims();
        let d_head = d_model / self.heads;
        let q = self.split(self.query.forward(x)); // [batch, heads, time_q, d_head]
        let mut scores = q
            .matmul(kv.key.clone().swap_dims(2, 3))
            .div_scalar((d_head as f32).sqrt()); // [batch, heads, time_q, time_k]
        if let Some(bias) = bias {
            scores = scores + bias.unsqueeze_dim(0);
        }
        if let Some(mask) = mask {
            let shape = scores.dims();
            scores = scores.mask_fill(mask.unsqueeze_dim::<4>(1).expand(shape), MASKED);
        }
        let out = softmax(scores, 3).matmul(kv.value.clone()); // [batch, heads, time_q, d_head]
        let out = out.swap_dims(1, 2).reshape([batch, time_q, d_model]);
        self.output.forward(out)
    }

    fn split(&self, x: Tensor<3>) -> Tensor<4> {
        let [batch, time, d_model] = x.dims();
        x.reshape([batch, time, self.heads, d_model / self.heads])
            .swap_dims(1, 2)
    }
}
