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

    /// One query per row attending to its row's context, unmasked, as [`Attention::forward`]
    /// computes it but with the keys and values never projected: with one query,
    /// q.(W_k x + b_k) = x.(W_k q) + q.b_k and sum_j a_j (W_v x_j + b_v) = W_v (sum_j a_j x_j)
    /// + b_v, so each row costs about 3 d^2 instead of 2 n d^2 (pre-fusion: z over a frame's
    /// n patches).
    ///
    /// # Shapes
    /// - x: `[rows, 1, d_model]`; context: `[rows, n, d_model]` -> `[rows, 1, d_model]`
    pub fn attend_one(&self, x: Tensor<3>, context: Tensor<3>) -> Tensor<3> {
        let [rows, _, d] = x.dims();
        let (h, dh) = (self.heads, d / self.heads);
        let q = self.query.forward(x).reshape([rows, h, dh]); // [rows, heads, d_head]
        // Per head, W_k's block [d, d_head] applied to q: u [heads, rows, d].
        let blocks = |w: Tensor<2>| w.reshape([d, h, dh]).permute([1, 0, 2]); // [heads, d, d_head]
        let u = q
            .clone()
            .swap_dims(0, 1)
            .matmul(blocks(self.key.weight.val()).swap_dims(1, 2));
        let mut scores = context.clone().matmul(u.permute([1, 2, 0])); // [rows, n, heads]
        if let Some(b) = &self.key.bias {
            let offset = (q.clone() * b.val().reshape([1, h, dh])).sum_dim(2); // [rows, heads, 1]
            scores = scores + offset.swap_dims(1, 2);
        }
        let weights = softmax(scores.div_scalar((dh as f32).sqrt()), 1); // over the n keys
        let pooled = weights.swap_dims(1, 2).matmul(context); // [rows, heads, d]
        let mut out = pooled
            .swap_dims(0, 1)
            .matmul(blocks(self.value.weight.val())) // [heads, rows, d_head]
            .swap_dims(0, 1)
            .reshape([rows, 1, d]);
        if let Some(b) = &self.value.bias {
            out = out + b.val().reshape([1, 1, d]);
        }
        self.output.forward(out)
    }

    /// Attention of each token over itself alone: the softmax of one score is 1, so the
    /// output is `W_o (W_v x + b_v) + b_o` whatever the query, key, bias and scale (the
    /// decoder with memory 0, whose mask leaves each step only its own key).
    ///
    /// # Shapes
    /// - x: `[batch, time, d_model]` -> `[batch, time, d_model]`
    pub fn attend_self(&self, x: Tensor<3>) -> Tensor<3> {
        self.output.forward(self.value.forward(x))
    }

    fn split(&self, x: Tensor<3>) -> Tensor<4> {
        let [batch, time, d_model] = x.dims();
        x.reshape([batch, time, self.heads, d_model / self.heads])
            .swap_dims(1, 2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::Distribution;

    #[test]
    fn one_query_attention_equals_attention_through_projected_keys_and_values() {
        let device = Device::flex().autodiff();
        let attn = Attention::new(16, 4, &device);
        let x = Tensor::<3>::random([5, 1, 16], Distribution::Normal(0.0, 1.0), &device);
        let context =
            Tensor::<3>::random([5, 9, 16], Distribution::Normal(0.0, 1.0), &device).require_grad();
        let (ours, plain) = (
            attn.attend_one(x.clone(), context.clone()),
            attn.forward(x, context.clone(), None),
        );
        let close = |a: Tensor<3>, b: Tensor<3>| {
            let (a, b) = (
                a.try_into_vec_as::<f32>().unwrap(),
                b.try_into_vec_as::<f32>().unwrap(),
            );
            a.iter()
                .zip(&b)
                .all(|(x, y)| (x - y).abs() < 1e-5 * (1.0 + y.abs()))
        };
        assert!(close(ours.clone(), plain.clone()), "outputs");
        let w = Tensor::<3>::random([5, 1, 16], Distribution::Normal(0.0, 1.0), &device);
        let g_ours = (ours * w.clone()).sum().backward();
        let g_plain = (plain * w).sum().backward();
        assert!(
            close(
                context.grad(&g_ours).unwrap(),
                context.grad(&g_plain).unwrap()
            ),
            "context"
        );
        let (a, b) = (
            attn.key.weight.grad(&g_ours).unwrap(),
            attn.key.weight.grad(&g_plain).unwrap(),
        );
        assert!(close(a.unsqueeze_dim(0), b.unsqueeze_dim(0)), "key weights");
        let (a, b) = (
            attn.value.weight.grad(&g_ours).unwrap(),
            attn.value.weight.grad(&g_plain).unwrap(),
        );
        assert!(
            close(a.unsqueeze_dim(0), b.unsqueeze_dim(0)),
            "value weights"
        );
    }
}
