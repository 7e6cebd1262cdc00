//! The vision backbone: a ViT over a frame's patches (paper: CLIP ViT/32, 7x7 patches).

use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{Linear, LinearConfig, PaddingConfig2d};
use burn::tensor::{Device, Distribution, Tensor};

use super::block::Stack;
use super::config::{ModelConfig, Stem};
use crate::kernels::conv::conv2d_nhwc;

/// Patch embedding (or the conv stem), learned positions and a stack of non-causal blocks.
#[derive(Module, Debug)]
pub struct Backbone {
    patch_embed: Option<Linear>,
    conv: Vec<Conv2d>,
    position: Param<Tensor<2>>,
    stack: Stack,
    image_size: usize,
}

impl Backbone {
    /// A ViT sized by `config`.
    pub fn new(config: &ModelConfig, device: &Device) -> Self {
        let d = config.d_model;
        let (patch_embed, conv) = match config.stem {
            Stem::Linear => (
                Some(LinearConfig::new(config.patch_dim(), d).init(device)),
                Vec::new(),
            ),
            Stem::Conv => (None, conv_stem(config.stem_width, d, device)),
        };
        Self {
            patch_embed,
            conv,
            position: learned([config.patches(), d], device),
            stack: Stack::new(config.vit_layers, d, config.heads, config.mlp_ratio, device),
            image_size: config.image_size,
        }
    }

    /// Patch tokens of each frame.
    ///
    /// # Shapes
    /// - patches: `[frames, patches, patch_dim]` (normalised RGB, see [`patchify`]); for the
    ///   conv stem `[frames, 1, image_size^2 * 3]`, each frame whole
    /// - returns `[frames, patches, d_model]`
    pub fn forward(&self, patches: Tensor<3>) -> Tensor<3> {
        let x = self.embed(patches) + self.position.val().unsqueeze_dim(0);
        self.stack.forward(x, None)
    }

    /// Each patch's token before positions.
    fn embed(&self, patches: Tensor<3>) -> Tensor<3> {
        if let Some(linear) = &self.patch_embed {
            return linear.forward(patches);
        }
        let [frames, _, _] = patches.dims();
        let size = self.image_size;
        // Frames arrive channels-last (H x W x 3), which is the layout conv2d_nhwc takes.
        let mut x = patches.reshape([frames, size, size, 3]);
        for conv in &self.conv {
            x = conv2d_nhwc(conv, x, conv.kernel_size[0] / 2, true);
        }
        let [_, h, w, d] = x.dims();
        x.reshape([frames, h * w, d]) // raster order
    }
}

/// 5x5 / 2, 3x3 / 2 and 3x3 / 2 convolutions, padded to halve the side each time.
fn conv_stem(width: usize, d: usize, device: &Device) -> Vec<Conv2d> {
    let layer = |from: usize, to: usize, kernel: usize| {
        let pad = kernel / 2;
        Conv2dConfig::new([from, to], [kernel, kernel])
            .with_stride([2, 2])
            .with_padding(PaddingConfig2d::Explicit(pad, pad, pad, pad))
            .init(device)
    };
    vec![
        layer(3, width, 5),
        layer(width, 2 * width, 3),
        layer(2 * width, d, 3),
    ]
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

/// Cuts RGB frames (u8, row-major `H x W x 3` each) into flattened patches, normalised
/// ((v/255 - PIXEL_MEAN) / PIXEL_STD):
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Config;
    use burn::tensor::TensorData;

    fn conv_config() -> ModelConfig {
        let text = include_str!("../../assets/configs/tiny.toml").replace(
            "image_size = 16",
            "image_size = 64\nstem = \"conv\"\nstem_width = 4",
        );
        Config::parse(&text).unwrap().model
    }

    /// The conv stem's tokens of a frame, `[64][d]`, before positions.
    fn tokens(backbone: &Backbone, frame: &[u8], device: &Device) -> Vec<Vec<f32>> {
        let data = patchify(&[frame], 64, 64);
        let x = Tensor::from_data(TensorData::new(data, [1, 1, 64 * 64 * 3]), device);
        let out = backbone.embed(x); // [1, 64, d]
        let d = out.dims()[2];
        let flat = out.try_into_vec_as::<f32>().unwrap();
        flat.chunks(d).map(|c| c.to_vec()).collect()
    }

    #[test]
    fn conv_stem_tokens_are_a_raster_grid_that_moves_with_the_image() {
        let config = conv_config();
        let device = Device::flex();
        let backbone = Backbone::new(&config, &device);
        let frame: Vec<u8> = (0..64 * 64 * 3).map(|i| ((i * 7919) % 251) as u8).collect();
        // The same frame moved 8 pixels right (its first 8 columns refilled).
        let mut moved = vec![30u8; frame.len()];
        for y in 0..64 {
            for x in 8..64 {
                for c in 0..3 {
                    moved[(y * 64 + x) * 3 + c] = frame[(y * 64 + x - 8) * 3 + c];
                }
            }
        }
        let (before, after) = (
            tokens(&backbone, &frame, &device),
            tokens(&backbone, &moved, &device),
        );
        assert_eq!(before.len(), 64);
        // Token (r, k) sees pixels 8k-8..=8k+8 of each axis: those away from the border and
        // from the refilled columns move by exactly one grid column.
        for r in 1..=6 {
            for k in 1..=5 {
                let (a, b) = (&before[r * 8 + k], &after[r * 8 + k + 1]);
                let worst = a
                    .iter()
                    .zip(b)
                    .map(|(x, y)| (x - y).abs())
                    .fold(0.0, f32::max);
                assert!(worst < 1e-4, "token ({r}, {k}) differs by {worst}");
            }
        }
        assert_ne!(
            before[8 + 1],
            after[8 + 1],
            "a grid cell that saw new pixels"
        );
    }
}
