//! Pre-fusion (paper appendix A): per step, cross-attention with z as the query and the
//! frame's patch tokens as keys and values pools the frame into one latent-fused token.

use burn::module::Module;
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::tensor::{Device, Tensor};

use super::attention::Attention;
use super::config::ModelConfig;

/// x^z_t = XATTN(q = z; kv = x^o_t), with the query kept as a residual and, when the config
/// asks for it, a linear readout of the whole patch grid added (see `spatial_readout`).
#[derive(Module, Debug)]
pub struct PreFusion {
    query: Linear,
    norm_kv: LayerNorm,
    attn: Attention,
    spatial: Option<Linear>,
    norm: LayerNorm,
}

impl PreFusion {
    /// Cross-attention from `z_dim` to `d_model`.
    pub fn new(config: &ModelConfig, device: &Device) -> Self {
        let d = config.d_model;
        Self {
            query: LinearConfig::new(config.z_dim, d).init(device),
            norm_kv: LayerNormConfig::new(d).init(device),
            attn: Attention::new(d, config.heads, device),
            spatial: config
                .spatial_readout
                .then(|| LinearConfig::new(config.patches() * d, d).init(device)),
            norm: LayerNormConfig::new(d).init(device),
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
            .forward(z)
            .unsqueeze_dim::<3>(1)
            .expand([batch, time, d]);
        let q = q.reshape([frames, 1, d]);
        let [_, patches, _] = patch_tokens.dims();
        let kv = self.norm_kv.forward(patch_tokens);
        let mut x = q.clone() + self.attn.forward(q, kv.clone(), None); // [batch * time, 1, d]
        if let Some(spatial) = &self.spatial {
            x = x + spatial.forward(kv.reshape([frames, 1, patches * d]));
        }
        self.norm.forward(x.reshape([batch, time, d]))
    }
}
