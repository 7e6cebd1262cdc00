//! The vision backbone: a ViT over a frame's patches (paper: CLIP ViT/32, 7x7 patches).

use burn::module::{Module, Param};
use burn::nn::{Linear, LinearConfig};
use burn::tensor::{Device, Distribution, Tensor};

use super::block::Stack;
use super::config::ModelConfig;

/// Patch embedding, learned positions and a stack of non-causal blocks.
#[derive(Module, Debug)]
pub struct Backbone {
    patch_embed: Linear,
    position: Param<Tensor<2>>,
    stack: Stack,
}

impl Backbone {
    /// A ViT sized by `config`.
    pub fn new(config: &ModelConfig, device: &Device) -> Self {
        let d = config.d_model;
        Self {
            patch_embed: LinearConfig::new(config.patch_dim(), d).init(device),
            position: learned([config.patches(), d], device),
            stack: Stack::new(config.vit_layers, d, config.heads, config.mlp_ratio, device),
        }
    }

    /// Patch tokens of each frame.
    ///
    /// # Shapes
    /// - patches: `[frames, patches, patch_dim]` (normalised RGB, see [`patchify`])
    /// - returns `[frames, patches, d_model]`
    pub fn forward(&self, patches: Tensor<3>) -> Tensor<3> {
        let x = self.patch_embed.forward(patches) + self.position.val().unsqueeze_dim(0);
        self.stack.forward(x, None)
    }
}

/// A learned table initialised like ViT's position embeddings (N(0, 0.02)).
pub fn learned(shape: [usize; 2], device: &Device) -> Param<Tensor<2>> {
    Param::from_tensor(Tensor::random(
        shape,
        Distribution::Normal(0.0, 0.02),
        device,
    ))
}

/// Pixels are centred and scaled so that patch embeddings start near unit scale.
const PIXEL_MEAN: f32 = 0.2;
/// See [`PIXEL_MEAN`].
const PIXEL_STD: f32 = 0.1;

/// Cuts RGB frames (u8, row-major `H x W x 3` each) into flattened patches, normalised ((v/255 - 0.5) / 0.25):
/// `frames * patches * patch_dim` floats, patches in raster order, pixels in raster order
/// within a patch.
pub fn patchify(frames: &[&[u8]], size: usize, patch: usize) -> Vec<f32> {
    let per_side = size / patch;
    let mut out = Vec::with_capacity(frames.len() * size * size * 3);
    for frame in frames {
        assert_eq!(
            frame.len(),
            size * size * 3,
            "frame is not {size}x{size} RGB"
        );
        for py in 0..per_side {
            for px in 0..per_side {
                for y in py * patch..(py + 1) * patch {
                    let row =
                        &frame[(y * size + px * patch) * 3..(y * size + (px + 1) * patch) * 3];
                    out.extend(
                        row.iter()
                            .map(|&v| (v as f32 / 255.0 - PIXEL_MEAN) / PIXEL_STD),
                    );
                }
            }
        }
    }
    out
}
