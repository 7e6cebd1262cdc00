//! AdamW with the paper's weight decay, a linear warm-up, and a global gradient-norm clip.
//! burn's own `GradientClippingConfig::Norm` clips each tensor separately; PyTorch's
//! `clip_grad_norm_`, which the paper's code uses, clips the norm over all of them.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{AdamWConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::Tensor;

use crate::model::{Groot, TrainConfig};

/// AdamW as configured (PyTorch's betas; weight decay and epsilon set explicitly, since
/// burn's defaults differ).
pub fn adamw(train: &TrainConfig) -> ModuleOptimizer {
    AdamWConfig::new()
        .with_beta_1(0.9)
        .with_beta_2(0.999)
        .with_epsilon(train.epsilon)
        .with_weight_decay(train.weight_decay)
        .init()
}

/// The share of beta1 and beta2 in force at `step` (0-based): linear from 0 to 1 over
/// `beta_warmup` steps.
pub fn beta_scale(train: &TrainConfig, step: usize) -> f32 {
    if train.beta_warmup == 0 {
        return 1.0;
    }
    (step as f32 / train.beta_warmup as f32).min(1.0)
}

/// The learning rate at `step` (0-based): linear from lr/warmup up to lr, then constant.
pub fn learning_rate(train: &TrainConfig, step: usize) -> f64 {
    train.lr * ((step + 1) as f64 / train.warmup as f64).min(1.0)
}

/// Scales all gradients together so that their global L2 norm is at most `max_norm`;
/// returns the norm before clipping.
pub fn clip_global_norm(model: &Groot, grads: &mut GradientsParams, max_norm: f32) -> f32 {
    let mut squares = SumSquares { grads, total: 0.0 };
    model.visit(&mut squares);
    let norm = squares.total.sqrt() as f32;
    if norm > max_norm {
        let mut scale = Scale {
            grads,
            factor: max_norm / (norm + 1e-6),
        };
        model.visit(&mut scale);
    }
    norm
}

struct SumSquares<'a> {
    grads: &'a GradientsParams,
    total: f64,
}

impl ModuleVisitor for SumSquares<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            self.total += g.square().sum().into_scalar::<f32>() as f64;
        }
    }
}

struct Scale<'a> {
    grads: &'a mut GradientsParams,
    factor: f32,
}

impl ModuleVisitor for Scale<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.remove::<D>(param.id) {
            self.grads.register(param.id, g.mul_scalar(self.factor));
        }
    }
}

/// The L2 norm of each parameter's gradient, by module path (`backbone.stack...weight`);
/// parameters without a gradient are absent.
pub fn grad_norms(model: &Groot, grads: &GradientsParams) -> Vec<(String, f32)> {
    let mut visitor = Norms {
        grads,
        path: Vec::new(),
        out: Vec::new(),
    };
    model.visit(&mut visitor);
    visitor.out
}

struct Norms<'a> {
    grads: &'a GradientsParams,
    path: Vec<String>,
    out: Vec<(String, f32)>,
}

impl ModuleVisitor for Norms<'_> {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = self.grads.get::<D>(param.id) {
            let norm = g.square().sum().into_scalar::<f32>().sqrt();
            self.out.push((self.path.join("."), norm));
        }
    }
}
