//! The categorical action head: each axis of the tabletop's 2-D delta is discretised into
//! `action_bins` uniform bins over [-action_range, action_range], so that
//! BC = -log pi(a_t | o_<=t, z) is a true negative log-likelihood. Atari's one axis is
//! already discrete: its bins are ALE's action numbers.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::log_softmax;
use burn::tensor::{Device, Tensor};

pub use super::config::AXES;
use super::config::ModelConfig;

/// Linear logits for every axis and bin.
#[derive(Module, Debug)]
pub struct ActionHead {
    logits: Linear,
    axes: usize,
    bins: usize,
}

impl ActionHead {
    /// A head for `config.action_bins` bins on each of `config.action_axes` axes.
    pub fn new(config: &ModelConfig, device: &Device) -> Self {
        let outputs = config.action_axes * config.action_bins;
        Self {
            logits: LinearConfig::new(config.d_model, outputs).init(device),
            axes: config.action_axes,
            bins: config.action_bins,
        }
    }

    /// Log-probabilities of every bin.
    ///
    /// # Shapes
    /// - x: `[batch, time, d_model]` -> `[batch, time, axes, bins]`
    pub fn forward(&self, x: Tensor<3>) -> Tensor<4> {
        let [batch, time, _] = x.dims();
        log_softmax(
            self.logits
                .forward(x)
                .reshape([batch, time, self.axes, self.bins]),
            3,
        )
    }
}

/// The uniform binning of one action axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bins {
    /// Bins per axis.
    pub count: usize,
    /// Half-width of the binned range.
    pub range: f32,
}

impl Bins {
    /// The binning `config` asks for.
    pub fn of(config: &ModelConfig) -> Self {
        Self {
            count: config.action_bins,
            range: config.action_range,
        }
    }

    /// The nearest bin to `value` (clipped to the range).
    pub fn index(&self, value: f32) -> usize {
        let unit = (value.clamp(-self.range, self.range) + self.range) / (2.0 * self.range);
        ((unit * (self.count - 1) as f32).round() as usize).min(self.count - 1)
    }

    /// The value at the centre of bin `index`.
    pub fn center(&self, index: usize) -> f32 {
        -self.range + 2.0 * self.range * index as f32 / (self.count - 1) as f32
    }
}
