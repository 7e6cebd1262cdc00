//! Diagonal Gaussians over z, and the closed forms the objectives need.

use burn::tensor::Tensor;

/// ln(2π).
const LN_2PI: f32 = 1.837_877_1;

/// Bounds on the log-variance the encoder head may produce; they keep exp() finite early in
/// training and are far outside the range a trained encoder uses.
pub const LOG_VAR_MIN: f32 = -12.0;
/// See [`LOG_VAR_MIN`].
pub const LOG_VAR_MAX: f32 = 8.0;

/// A batch of diagonal Gaussians: mean and log-variance, `[batch, z_dim]` each.
#[derive(Clone, Debug)]
pub struct Gaussian {
    /// Mean.
    pub mu: Tensor<2>,
    /// Log-variance.
    pub log_var: Tensor<2>,
}

impl Gaussian {
    /// The standard normal, shaped like `self`.
    pub fn standard_like(&self) -> Self {
        Self {
            mu: self.mu.zeros_like(),
            log_var: self.log_var.zeros_like(),
        }
    }

    /// The reparameterised sample `mu + sigma * eps`, with `eps ~ N(0, I)` given.
    pub fn sample(&self, eps: Tensor<2>) -> Tensor<2> {
        self.mu.clone() + self.log_var.clone().mul_scalar(0.5).exp() * eps
    }

    /// The same distributions with gradients stopped (the paper's sg[.]).
    pub fn detach(&self) -> Self {
        Self {
            mu: self.mu.clone().detach(),
            log_var: self.log_var.clone().detach(),
        }
    }

    /// Rows `start..end` of the batch.
    pub fn rows(&self, start: usize, end: usize) -> Self {
        Self {
            mu: self.mu.clone().slice(start..end),
            log_var: self.log_var.clone().slice(start..end),
        }
    }

    /// KL(self || other) per row, in nats: `[batch]`.
    pub fn kl(&self, other: &Gaussian) -> Tensor<1> {
        let var_ratio = (self.log_var.clone() - other.log_var.clone()).exp();
        let mean_term = (self.mu.clone() - other.mu.clone()).square() / other.log_var.clone().exp();
        let per_dim = (var_ratio + mean_term - (self.log_var.clone() - other.log_var.clone()))
            .sub_scalar(1.0)
            .mul_scalar(0.5);
        per_dim.sum_dim(1).squeeze_dim(1)
    }

    /// `-E_{z ~ target}[log self(z)]` per row, in closed form: the cross-entropy of `self`
    /// under samples of `target` (eq. 3's alignment term, with `target = sg[e(z|w)]`).
    pub fn expected_nll(&self, target: &Gaussian) -> Tensor<1> {
        let var = self.log_var.clone().exp();
        let sq = (target.mu.clone() - self.mu.clone()).square() + target.log_var.clone().exp();
        let per_dim = (self.log_var.clone().add_scalar(LN_2PI) + sq / var).mul_scalar(0.5);
        per_dim.sum_dim(1).squeeze_dim(1)
    }

    /// `log self(z)` per row, for given points `z`: `[batch]`.
    pub fn log_prob(&self, z: Tensor<2>) -> Tensor<1> {
        let var = self.log_var.clone().exp();
        let per_dim = ((z - self.mu.clone()).square() / var
            + self.log_var.clone().add_scalar(LN_2PI))
        .mul_scalar(-0.5);
        per_dim.sum_dim(1).squeeze_dim(1)
    }
}
