//! Pre-fusion (paper appendix A): per step, cross-attention with z as the query and the
//! frame's patch tokens as keys and values pools the frame into one latent-fused token.

use burn::module::Module;
use burn::nn::{LayerNorm, Linear, LinearConfig};
use burn::tensor::{Device, Tensor};

use super::attention::Attention;
use super::config::ModelConfig;
use crate::kernels::norm::{layer_norm, layer_norm_config};

/// x^z_t = XATTN(q = z; kv = x^o_t), with the query kept as a residual and, when the config
/// asks for them, a linear readout of the whole patch grid added (see `spatial_readout`) and
/// the patch tokens modulated by z first (see `film`).
#[derive(Module, Debug)]
pub struct PreFusion {
    query: Linear,
    norm_kv: LayerNorm,
    attn: Attention,
    spatial: Option<Linear>,
    film: Option<Film>,
    norm: LayerNorm,
}

/// FiLM (Perez et al. 2018, as RT-1 conditions its image tokens on the instruction): every
/// patch token's channels scaled by 1 + gamma(z) and shifted by beta(z). Both maps start at
/// zero, so a fresh model fuses exactly as without FiLM.
#[derive(Module, Debug)]
pub struct Film {
    gamma: Linear,
    beta: Linear,
}

impl Film {
    fn new(z_dim: usize, d: usize, device: &Device) -> Self {
        let zero = || {
            LinearConfig::new(z_dim, d)
                .with_initializer(burn::nn::Initializer::Zeros)
                .init(device)
        };
        Self {
            gamma: zero(),
            beta: zero(),
        }
    }

    /// # Shapes
    /// - z: `[batch, z_dim]`; tokens: `[batch * time, patches, d_model]`, `time` frames per z
    fn forward(&self, z: Tensor<2>, tokens: Tensor<3>) -> Tensor<3> {
        let [batch, _] = z.dims();
        let [frames, _, d] = tokens.dims();
        let per_frame = |t: Tensor<2>| {
            t.unsqueeze_dim::<3>(1)
                .expand([batch, frames / batch, d])
                .reshape([frames, 1, d])
        };
        let gamma = per_frame(self.gamma.forward(z.clone()));
        let beta = per_frame(self.beta.forward(z));
        tokens.clone() + tokens * gamma + beta
    }
}

impl PreFusion {
    /// Cross-attention from `z_dim` to `d_model`.
    pub fn new(config: &ModelConfig, device: &Device) -> Self {
        let d = config.d_model;
        Self {
            query: LinearConfig::new(config.z_dim, d).init(device),
            norm_kv: layer_norm_config(d).init(device),
            attn: Attention::new(d, config.heads, device),
            spatial: config
                .spatial_readout
                .then(|| LinearConfig::new(config.patches() * d, d).init(device)),
            film: config.film.then(|| Film::new(config.z_dim, d, device)),
            norm: layer_norm_config(d).init(device),
        }
    }

    /// One token per frame.
    ///
    /// # Shapes
    /// - z: `[batch, z_dim]`; patch_tokens: `[batch * time, patches, d_model]`
    /// - returns `[batch, time, d_model]`
    pub fn forward(&self, z: Tensor<2>, patch_tokens: Tensor<3>) -> Tensor<3> {
        let [batch, _] = z.dims();
        let [frames, _, d] = patch_tokens.dims();
        let time = frames / batch;
        let q = self
            .query
            .forward(z.clone())
            .unsqueeze_dim::<3>(1)
            .expand([batch, time, d]);
        let q = q.reshape([frames, 1, d]);
        let [_, patches, _] = patch_tokens.dims();
        let mut kv = layer_norm(&self.norm_kv, patch_tokens);
        if let Some(film) = &self.film {
            kv = film.forward(z, kv);
        }
        let mut x = q.clone() + self.attn.attend_one(q, kv.clone()); // [batch * time, 1, d]
        if let Some(spatial) = &self.spatial {
            x = x + spatial.forward(kv.reshape([frames, 1, patches * d]));
        }
        layer_norm(&self.norm, x.reshape([batch, time, d]))
    }
}
