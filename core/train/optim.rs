//! The learning-rate and beta schedules, and per-parameter gradient norms. The optimiser,
//! AdamW with the global gradient-norm clip, is `super::adamw`.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::GradientsParams;
use burn::tensor::Tensor;

use crate::model::{Groot, TrainConfig};

/// The share of beta1 and beta2 in force at `step` (0-based): linear from 0 to 1 over
/// `beta_warmup` steps.
pub fn beta_scale(train: &TrainConfig, step: usize) -> f32 {
    if train.beta_warmup == 0 {
        return 1.0;
    }
    (step as f32 / train.beta_warmup as f32).min(1.0)
}

/// The learning rate at `step` (0-based): linear from lr/warmup up to lr, then constant, or
/// with `decay_steps` a half cosine from lr down to `lr_final` at `decay_steps`.
pub fn learning_rate(train: &TrainConfig, step: usize) -> f64 {
    if step < train.warmup || train.decay_steps == 0 {
        return train.lr * ((step + 1) as f64 / train.warmup as f64).min(1.0);
    }
    let span = (train.decay_steps - train.warmup) as f64;
    let progress = ((step - train.warmup) as f64 / span).min(1.0);
    let cosine = 0.5 * (1.0 + (std::f64::consts::PI * progress).cos());
    train.lr_final + (train.lr - train.lr_final) * cosine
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Config;

    #[test]
    fn the_learning_rate_warms_up_then_follows_a_half_cosine_to_its_final_value() {
        let mut train = Config::parse(include_str!("../../assets/configs/tiny.toml"))
            .unwrap()
            .train;
        (train.lr, train.warmup, train.lr_final) = (1e-3, 10, 1e-4);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(
            close(learning_rate(&train, 0), 1e-4),
            "warm-up starts at lr / warmup"
        );
        assert!(
            close(learning_rate(&train, 50), 1e-3),
            "constant without decay"
        );
        train.decay_steps = 110;
        assert!(
            close(learning_rate(&train, 9), 1e-3),
            "the warm-up's last step"
        );
        assert!(
            close(learning_rate(&train, 10), 1e-3),
            "the decay starts at lr"
        );
        assert!(
            close(learning_rate(&train, 60), 5.5e-4),
            "half way: the mean"
        );
        assert!(close(learning_rate(&train, 110), 1e-4));
        assert!(
            close(learning_rate(&train, 500), 1e-4),
            "lr_final after the decay"
        );
        assert!(learning_rate(&train, 30) > learning_rate(&train, 31));
    }
}
