//! The causal Transformer-XL decoder. Each layer caches the keys and values of the last
//! `memory` steps, and every step attends to itself and that memory with a learned bias per
//! head and relative distance. Training runs a whole segment as one chunk; inference runs
//! chunks of one step, reusing the cache, so a step costs O(memory), not O(t). With memory 0
//! each step sees only its own observation (no history to copy the last action from).

use burn::module::{Module, Param};
use burn::nn::LayerNorm;
use burn::tensor::{Bool, Device, Int, Tensor, TensorData};

use super::attention::KeyValue;
use super::backbone::learned;
use super::block::Block;
use super::config::ModelConfig;
use crate::kernels::norm::{layer_norm, layer_norm_config};

/// One decoder layer: a block and its relative-position bias `[heads, memory + 1]`.
#[derive(Module, Debug)]
pub struct DecoderLayer {
    block: Block,
    bias: Param<Tensor<2>>,
}

/// The Transformer-XL stack.
#[derive(Module, Debug)]
pub struct Decoder {
    layers: Vec<DecoderLayer>,
    norm: LayerNorm,
    memory: usize,
}

/// The cached keys and values of each layer, `[batch, heads, len, d_head]`, where `len` is
/// at most the configured memory. Empty before the first step.
#[derive(Clone, Debug, Default)]
pub struct Memory {
    layers: Vec<KeyValue>,
}

impl Memory {
    /// Steps cached (0 when empty).
    pub fn len(&self) -> usize {
        self.layers.first().map_or(0, |kv| kv.key.dims()[2])
    }

    /// Whether nothing is cached yet.
    pub fn is_empty(&self) -> bool {
        self.layers.is_empty()
    }

    /// The memory of batch rows `rows` only, in that order.
    pub fn rows(&self, rows: &[usize]) -> Self {
        let Some(first) = self.layers.first() else {
            return Self::default();
        };
        let index = row_index(rows, &first.key.device());
        let pick = |t: &Tensor<4>| t.clone().select(0, index.clone());
        Self {
            layers: self
                .layers
                .iter()
                .map(|kv| KeyValue {
                    key: pick(&kv.key),
                    value: pick(&kv.value),
                })
                .collect(),
        }
    }
}

/// Batch rows as an index tensor for `select`.
pub(super) fn row_index(rows: &[usize], device: &Device) -> Tensor<1, Int> {
    Tensor::from_data(
        TensorData::new(rows.iter().map(|&r| r as i64).collect(), [rows.len()]),
        device,
    )
}

impl Decoder {
    /// A decoder sized by `config`.
    pub fn new(config: &ModelConfig, device: &Device) -> Self {
        let d = config.d_model;
        let layer = || DecoderLayer {
            block: Block::new(d, config.heads, config.mlp_ratio, device),
            bias: learned([config.heads, config.memory + 1], device),
        };
        Self {
            layers: (0..config.decoder_layers).map(|_| layer()).collect(),
            norm: layer_norm_config(d).init(device),
            memory: config.memory,
        }
    }

    /// Decodes a chunk of steps that follows `memory`.
    ///
    /// # Shapes
    /// - x: `[batch, chunk, d_model]`, the pre-fused tokens x^z
    /// - returns `[batch, chunk, d_model]` and the memory after the chunk
    pub fn forward(&self, x: Tensor<3>, memory: &Memory) -> (Tensor<3>, Memory) {
        if self.memory == 0 {
            return (self.forward_own_step(x), Memory::default());
        }
        self.forward_with_memory(x, memory)
    }

    /// With memory 0 the mask leaves each step its own key only, so each layer's attention
    /// is exactly `W_o W_v h` (see `Attention::attend_self`): no scores, bias or mask.
    fn forward_own_step(&self, mut x: Tensor<3>) -> Tensor<3> {
        for layer in &self.layers {
            let h = layer_norm(&layer.block.norm_attn, x.clone());
            x = x + layer.block.attn.attend_self(h);
            x = layer.block.feed_forward(x);
        }
        layer_norm(&self.norm, x)
    }

    fn forward_with_memory(&self, mut x: Tensor<3>, memory: &Memory) -> (Tensor<3>, Memory) {
        let [batch, chunk, _] = x.dims();
        let past = memory.len();
        let (distance, mask) = self.window(past, chunk, batch, &x.device());
        let mut next = Memory::default();
        for (l, layer) in self.layers.iter().enumerate() {
            let h = layer_norm(&layer.block.norm_attn, x.clone());
            let fresh = layer.block.attn.key_value(h.clone());
            let kv = match memory.layers.get(l) {
                Some(old) => KeyValue {
                    key: Tensor::cat(vec![old.key.clone(), fresh.key], 2),
                    value: Tensor::cat(vec![old.value.clone(), fresh.value], 2),
                },
                None => fresh,
            };
            let [heads, _] = layer.bias.dims();
            let keys = past + chunk;
            let bias = layer
                .bias
                .val()
                .select(1, distance.clone())
                .reshape([heads, chunk, keys]);
            x = x + layer
                .block
                .attn
                .attend(h, &kv, Some(bias), Some(mask.clone()));
            x = layer.block.feed_forward(x);
            if self.memory > 0 {
                next.layers.push(self.keep_last(kv));
            }
        }
        (layer_norm(&self.norm, x), next)
    }

    /// Clamped distances (flattened `[chunk, keys]`) and the mask `[batch, chunk, keys]`
    /// hiding keys in the future or more than `memory` steps back.
    fn window(
        &self,
        past: usize,
        chunk: usize,
        batch: usize,
        device: &Device,
    ) -> (Tensor<1, Int>, Tensor<3, Bool>) {
        let keys = past + chunk;
        let mut distance = Vec::with_capacity(chunk * keys);
        let mut hidden = Vec::with_capacity(chunk * keys);
        for i in 0..chunk {
            for j in 0..keys {
                let d = (past + i) as i64 - j as i64;
                distance.push(d.clamp(0, self.memory as i64));
                hidden.push(d < 0 || d > self.memory as i64);
            }
        }
        let distance = Tensor::from_data(TensorData::new(distance, [chunk * keys]), device);
        let mask = Tensor::<3, Bool>::from_data(TensorData::new(hidden, [1, chunk, keys]), device)
            .expand([batch, chunk, keys]);
        (distance, mask)
    }

    fn keep_last(&self, kv: KeyValue) -> KeyValue {
        let len = kv.key.dims()[2];
        if len <= self.memory {
            return kv;
        }
        let start = len - self.memory;
        KeyValue {
            key: kv.key.narrow(2, start, self.memory),
            value: kv.value.narrow(2, start, self.memory),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::Config;

    #[test]
    fn with_memory_0_each_step_attending_to_itself_equals_full_masked_attention() {
        let mut config = Config::parse(include_str!("../../assets/configs/tiny.toml"))
            .unwrap()
            .model;
        config.memory = 0;
        let device = Device::flex();
        let decoder = Decoder::new(&config, &device);
        let d = config.d_model;
        let values: Vec<f32> = (0..3 * 5 * d)
            .map(|i| ((i * 37 % 101) as f32 / 50.0) - 1.0)
            .collect();
        let x = Tensor::<3>::from_data(TensorData::new(values, [3, 5, d]), &device);
        let (fast, memory) = decoder.forward(x.clone(), &Memory::default());
        let (full, _) = decoder.forward_with_memory(x, &Memory::default());
        assert!(memory.is_empty());
        let (fast, full) = (
            fast.try_into_vec_as::<f32>().unwrap(),
            full.try_into_vec_as::<f32>().unwrap(),
        );
        let worst = fast
            .iter()
            .zip(&full)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f32::max);
        assert!(worst < 1e-5, "the shortcut differs by {worst}");
    }
}
