//! Layer norm as one parallel pass forward and one backward on the CPU.
//!
//! burn-flex 0.22 has a fused, parallel layer norm, but burn's autodiff does not know it: in
//! training it decomposes layer norm into a mean, a subtraction, a square, a second mean,
//! a square root, a division, a product and a sum, each a serial pass over the tokens, and
//! as many again backward. Here the forward is Flex's fused kernel and the backward is one
//! parallel pass over the rows, which recomputes each row's mean and 1/std and gives
//!   dx = (g - mean(g) - x^ mean(g x^)) / std,  g = dy gamma,  x^ = (x - mean) / std,
//! with the column sums of dy x^ and dy (gamma's and beta's gradients) collected per task in
//! order. It is a burn backend extension on Flex and Autodiff<Flex>; other devices, and a
//! layer norm without beta, use burn's.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::ops::ModuleOps;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Backend, Dispatch, Flex, backend_extension};
use burn::nn::{LayerNorm, LayerNormConfig};
use burn::tensor::Tensor;
use rayon::prelude::*;

use super::conv::{add_in_order, contiguous_f32, flex_tensor, on_flex};

/// Every layer norm's epsilon (burn's default), which burn's `LayerNorm` keeps private.
pub const EPSILON: f64 = 1e-5;

/// A layer norm over `d` features with [`EPSILON`]; the model makes every one through this.
pub fn layer_norm_config(d: usize) -> LayerNormConfig {
    LayerNormConfig::new(d).with_epsilon(EPSILON)
}

/// Rows per parallel task of the backward. Fixed, so that gamma's and beta's gradients add
/// in the same order whatever the threads.
const ROWS: usize = 256;

/// Layer norm over the last axis as a burn backend extension.
#[backend_extension(Autodiff, Flex)]
pub trait NormBackend: Backend {
    /// `(x - mean) / sqrt(var + epsilon) * gamma + beta` over the last axis of `x`.
    fn layer_norm_last(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        epsilon: f64,
    ) -> FloatTensor<Self>;
}

impl NormBackend for Flex {
    fn layer_norm_last(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        epsilon: f64,
    ) -> FloatTensor<Self> {
        Flex::layer_norm(x.to_contiguous(), gamma, Some(beta), epsilon)
    }
}

/// The gradients of layer norm's input, gamma and beta, given its input `x` (rows of
/// `gamma.len()`) and the output's gradient `dy`.
pub fn layer_norm_backward(
    x: &[f32],
    gamma: &[f32],
    dy: &[f32],
    epsilon: f32,
) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let d = gamma.len();
    let mut dx = vec![0.0f32; x.len()];
    let (gammas, betas): (Vec<Vec<f32>>, Vec<Vec<f32>>) = dx
        .par_chunks_mut(ROWS * d)
        .zip(x.par_chunks(ROWS * d).zip(dy.par_chunks(ROWS * d)))
        .map(|(dx, (x, dy))| {
            let (mut d_gamma, mut d_beta) = (vec![0.0f32; d], vec![0.0f32; d]);
            let (mut xhat, mut g) = (vec![0.0f32; d], vec![0.0f32; d]);
            for ((dx, x), dy) in dx
                .chunks_exact_mut(d)
                .zip(x.chunks_exact(d))
                .zip(dy.chunks_exact(d))
            {
                let mean = sum8(x) / d as f32;
                for (c, x) in xhat.iter_mut().zip(x) {
                    *c = x - mean;
                }
                let rstd = 1.0 / (dot8(&xhat, &xhat) / d as f32 + epsilon).sqrt();
                for (c, ((g, dy), gamma)) in xhat.iter_mut().zip(g.iter_mut().zip(dy).zip(gamma)) {
                    *c *= rstd;
                    *g = dy * gamma;
                }
                let mean_g = sum8(&g) / d as f32;
                let mean_gx = dot8(&g, &xhat) / d as f32;
                for (((dx, g), c), (dy, (dg, db))) in dx
                    .iter_mut()
                    .zip(&g)
                    .zip(&xhat)
                    .zip(dy.iter().zip(d_gamma.iter_mut().zip(d_beta.iter_mut())))
                {
                    *dx = (g - mean_g - c * mean_gx) * rstd;
                    *dg += dy * c;
                    *db += dy;
                }
            }
            (d_gamma, d_beta)
        })
        .unzip();
    (dx, add_in_order(&gammas, d), add_in_order(&betas, d))
}

/// The sum of `a[i] * b[i]`, in eight interleaved partial sums so that it vectorises (one
/// running sum must keep its order).
pub(crate) fn dot8(a: &[f32], b: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let (a8, b8) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = a8
        .remainder()
        .iter()
        .zip(b8.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (a, b) in a8.zip(b8) {
        for k in 0..8 {
            acc[k] += a[k] * b[k];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// The sum of `a`, as [`dot8`] sums.
pub(crate) fn sum8(a: &[f32]) -> f32 {
    let mut acc = [0.0f32; 8];
    let a8 = a.chunks_exact(8);
    let tail: f32 = a8.remainder().iter().sum();
    for a in a8 {
        for k in 0..8 {
            acc[k] += a[k];
        }
    }
    acc.iter().sum::<f32>() + tail
}

/// The backward of [`NormBackend::layer_norm_last`] on Flex: parents x, gamma, beta.
#[derive(Debug)]
struct LayerNormBackward;

impl Backward<Flex, 3> for LayerNormBackward {
    /// The input (contiguous), gamma and epsilon.
    type State = (FloatTensor<Flex>, FloatTensor<Flex>, f64);

    fn backward(
        self,
        ops: Ops<Self::State, 3>,
        grads: &mut Gradients,
        _checkpointer: &mut Checkpointer,
    ) {
        let [node_x, node_gamma, node_beta] = ops.parents;
        let dy = grads.consume::<Flex>(&ops.node).to_contiguous();
        let (x, gamma, epsilon) = ops.state;
        let gamma = gamma.to_contiguous();
        let shape = x.layout().shape().to_vec();
        let (dx, d_gamma, d_beta) = layer_norm_backward(
            contiguous_f32(&x),
            contiguous_f32(&gamma),
            contiguous_f32(&dy),
            epsilon as f32,
        );
        let d = d_gamma.len();
        if let Some(node) = node_x {
            grads.register::<Flex>(node.id, flex_tensor(dx, shape));
        }
        if let Some(node) = node_gamma {
            grads.register::<Flex>(node.id, flex_tensor(d_gamma, vec![d]));
        }
        if let Some(node) = node_beta {
            grads.register::<Flex>(node.id, flex_tensor(d_beta, vec![d]));
        }
    }
}

impl<C: CheckpointStrategy> NormBackend for Autodiff<Flex, C> {
    fn layer_norm_last(
        x: FloatTensor<Self>,
        gamma: FloatTensor<Self>,
        beta: FloatTensor<Self>,
        epsilon: f64,
    ) -> FloatTensor<Self> {
        let prepared = LayerNormBackward
            .prepare::<C>([x.node(), gamma.node(), beta.node()])
            .compute_bound()
            .stateful();
        match prepared {
            OpsKind::Tracked(prep) => {
                let input = x.primitive().to_contiguous();
                let g = gamma.primitive().clone();
                let y = Flex::layer_norm_last(
                    input.clone(),
                    g.clone(),
                    beta.primitive().clone(),
                    epsilon,
                );
                prep.finish((input, g, epsilon), y)
            }
            OpsKind::UnTracked(prep) => prep.finish(Flex::layer_norm_last(
                x.into_primitive(),
                gamma.into_primitive(),
                beta.into_primitive(),
                epsilon,
            )),
        }
    }
}

/// `norm` (made by [`layer_norm_config`]) applied over the last axis of `x`: through
/// [`NormBackend::layer_norm_last`] on Flex, through burn's `LayerNorm::forward` elsewhere
/// or without beta.
pub fn layer_norm<const D: usize>(norm: &LayerNorm, x: Tensor<D>) -> Tensor<D> {
    let Some(beta) = norm.beta.as_ref().filter(|_| on_flex(&x.device())) else {
        return norm.forward(x);
    };
    Tensor::from_dispatch(<Dispatch as NormBackend>::layer_norm_last(
        x.into_dispatch(),
        norm.gamma.val().into_dispatch(),
        beta.val().into_dispatch(),
        EPSILON,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::conv::tests::relative_error;
    use burn::module::Param;
    use burn::tensor::{Device, Distribution};

    /// Output and the gradients of x, gamma and beta against burn's decomposed layer norm,
    /// on 700 rows (three backward tasks) with gamma and beta far from 1 and 0.
    #[test]
    fn layer_norm_matches_burns_forward_and_backward() {
        let device = Device::flex().autodiff();
        let d = 24;
        let mut norm = layer_norm_config(d).init(&device);
        norm.gamma =
            Param::from_tensor(Tensor::random([d], Distribution::Normal(1.0, 0.5), &device));
        norm.beta = Some(Param::from_tensor(Tensor::random(
            [d],
            Distribution::Normal(0.0, 0.5),
            &device,
        )));
        let x = Tensor::<3>::random([7, 100, d], Distribution::Normal(0.3, 2.0), &device)
            .require_grad();
        let weights = Tensor::<3>::random([7, 100, d], Distribution::Normal(0.0, 1.0), &device);
        let ours = layer_norm(&norm, x.clone());
        let reference = norm.forward(x.clone());
        let e = relative_error(ours.clone(), reference.clone());
        assert!(e < 1e-5, "forward: {e}");
        let g_ours = (ours * weights.clone()).sum().backward();
        let g_ref = (reference * weights).sum().backward();
        let e = relative_error(x.grad(&g_ours).unwrap(), x.grad(&g_ref).unwrap());
        assert!(e < 1e-4, "x's gradient: {e}");
        let beta = norm.beta.as_ref().unwrap();
        for (name, a, b) in [
            (
                "gamma",
                norm.gamma.grad(&g_ours).unwrap(),
                norm.gamma.grad(&g_ref).unwrap(),
            ),
            (
                "beta",
                beta.grad(&g_ours).unwrap(),
                beta.grad(&g_ref).unwrap(),
            ),
        ] {
            let e = relative_error(a, b);
            assert!(e < 1e-4, "{name}'s gradient: {e}");
        }
    }

    #[test]
    fn without_autodiff_it_is_flexs_layer_norm() {
        let device = Device::flex();
        let norm = layer_norm_config(16).init(&device);
        let x = Tensor::<2>::random([50, 16], Distribution::Normal(-1.0, 3.0), &device);
        let e = relative_error(layer_norm(&norm, x.clone()), norm.forward(x));
        assert!(e < 1e-5, "{e}");
    }
}
