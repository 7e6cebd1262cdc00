//! Inference: encode an instruction to a Gaussian over z, then act one observation at a time
//! through the decoder's memory (O(memory) work per step, never the whole history).

use anyhow::{bail, ensure};
use burn::tensor::activation::softmax;
use burn::tensor::{Bool, Device, Int, Tensor, TensorData};
use rand::Rng;

use super::Groot;
use super::action::{AXES, Bins};
use super::backbone::patchify;
use super::config::ModelConfig;
use super::decoder::Memory;
use super::gaussian::Gaussian;
use super::text::WordPieces;
use crate::env::Frame;

/// A Gaussian over z as plain numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct Latent {
    /// Mean, `z_dim` floats.
    pub mu: Vec<f32>,
    /// Log-variance, `z_dim` floats.
    pub log_var: Vec<f32>,
}

/// pi(a_t | o_<=t, z): a categorical distribution over the bins of each action axis (the
/// tabletop's two, or Atari's one, whose bins are ALE's action numbers).
#[derive(Clone, Debug, PartialEq)]
pub struct ActionDistribution {
    /// Probabilities of each bin, per axis (each sums to 1).
    pub probs: Vec<Vec<f32>>,
    /// The log-probabilities the probabilities came from, per axis.
    pub log_probs: Vec<Vec<f32>>,
    /// The binning, to turn bins back into actions.
    pub bins: Bins,
}

/// How a tabletop action is read off pi(a_t | o_<=t, z) in a rollout.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Decoding {
    /// The most probable bin's centre on each axis.
    #[default]
    Mode,
    /// The expected bin centre on each axis.
    Mean,
}

impl ActionDistribution {
    /// The most probable bin's centre on each tabletop axis.
    pub fn mode(&self) -> [f32; AXES] {
        std::array::from_fn(|a| self.bins.center(argmax(&self.probs[a])))
    }

    /// The expected bin centre on each tabletop axis.
    pub fn mean(&self) -> [f32; AXES] {
        std::array::from_fn(|a| {
            let p = &self.probs[a];
            p.iter()
                .enumerate()
                .map(|(i, q)| q * self.bins.center(i))
                .sum()
        })
    }

    /// The action `how` reads off the distribution.
    pub fn decode(&self, how: Decoding) -> [f32; AXES] {
        match how {
            Decoding::Mode => self.mode(),
            Decoding::Mean => self.mean(),
        }
    }

    /// A sampled bin's centre on each tabletop axis.
    pub fn sample(&self, rng: &mut impl Rng) -> [f32; AXES] {
        std::array::from_fn(|a| self.bins.center(draw(&self.probs[a], rng)))
    }

    /// A bin of the first axis drawn from the distribution restricted to `allowed` (Atari: a
    /// game's minimal action set, in ALE's numbers); the most probable allowed bin when
    /// `greedy`.
    pub fn choose_among(&self, allowed: &[usize], greedy: bool, rng: &mut impl Rng) -> usize {
        let p: Vec<f32> = allowed.iter().map(|&a| self.probs[0][a]).collect();
        let k = if greedy {
            argmax(&p)
        } else {
            let total: f32 = p.iter().sum();
            let scaled: Vec<f32> = p.iter().map(|q| q / total.max(f32::MIN_POSITIVE)).collect();
            draw(&scaled, rng)
        };
        allowed[k]
    }
}

/// An index drawn with probabilities `p` (summing to 1; the last absorbs rounding).
fn draw(p: &[f32], rng: &mut impl Rng) -> usize {
    let mut u: f32 = rng.random();
    p.iter()
        .position(|&q| {
            u -= q;
            u <= 0.0
        })
        .unwrap_or(p.len() - 1)
}

/// A loaded model, ready to encode instructions and act. Cloning is cheap (tensors are
/// shared), so each worker thread can hold its own.
#[derive(Clone)]
pub struct Agent {
    model: Groot,
    config: ModelConfig,
    tokenizer: WordPieces,
    device: Device,
    z: Option<Tensor<2>>,
    memory: Memory,
    steps: usize,
}

impl Agent {
    /// Wraps a model (on a device without autodiff).
    pub fn new(model: Groot, config: ModelConfig, tokenizer: WordPieces, device: Device) -> Self {
        Self {
            model,
            config,
            tokenizer,
            device,
            z: None,
            memory: Memory::default(),
            steps: 0,
        }
    }

    /// The run's tokenizer.
    pub fn tokenizer(&self) -> &WordPieces {
        &self.tokenizer
    }

    /// The model's sizes.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// The model itself.
    pub fn model(&self) -> &Groot {
        &self.model
    }

    /// e(z | o_1:N) of a reference video, through the frames training's posterior saw
    /// (`ModelConfig::posterior_indices`: spread over the whole video, last frame included).
    pub fn encode_video(&self, frames: &[Frame]) -> anyhow::Result<Latent> {
        ensure!(!frames.is_empty(), "the reference video has no frames");
        let picked = self.config.posterior_indices(frames.len());
        let chosen: Vec<&Frame> = picked.iter().map(|&i| &frames[i]).collect();
        let tokens = self.model.observe(self.patches(&chosen)?);
        let video = self.model.video_tokens(tokens, 1);
        let valid = Tensor::<2, Bool>::full([1, chosen.len()], true, &self.device);
        Ok(to_latent(&self.model.posterior(video, valid)))
    }

    /// e(z | o_1), the prior given a first frame.
    pub fn encode_prior(&self, frame: &Frame) -> anyhow::Result<Latent> {
        let tokens = self.model.observe(self.patches(&[frame])?);
        Ok(to_latent(
            &self.model.prior(self.model.video_tokens(tokens, 1)),
        ))
    }

    /// e(z | w) of a sentence.
    pub fn encode_text(&self, text: &str) -> anyhow::Result<Latent> {
        let ids = self.tokenizer.encode(text, self.config.text_max_len)?;
        let len = ids.len();
        let ids: Vec<i64> = ids.into_iter().map(i64::from).collect();
        let ids = Tensor::<2, Int>::from_data(TensorData::new(ids, [1, len]), &self.device);
        let valid = Tensor::<2, Bool>::full([1, len], true, &self.device);
        Ok(to_latent(&self.model.encode_text(ids, valid)))
    }

    /// e(z | r) of a desired return.
    pub fn encode_return(&self, value: f32) -> Latent {
        let r = Tensor::<1>::from_data(TensorData::new(vec![value], [1]), &self.device);
        to_latent(&self.model.encode_return(r))
    }

    /// Starts an episode conditioned on `z` (usually a latent's mean).
    pub fn reset(&mut self, z: &[f32]) -> anyhow::Result<()> {
        ensure!(
            z.len() == self.config.z_dim,
            "z has {} numbers, the model expects {}",
            z.len(),
            self.config.z_dim
        );
        self.z = Some(Tensor::from_data(
            TensorData::new(z.to_vec(), [1, z.len()]),
            &self.device,
        ));
        self.memory = Memory::default();
        self.steps = 0;
        Ok(())
    }

    /// Steps taken since the last reset.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The action distribution at the next observation, advancing the decoder memory.
    pub fn step(&mut self, observation: &Frame) -> anyhow::Result<ActionDistribution> {
        let Some(z) = self.z.clone() else {
            bail!("Agent::step before Agent::reset")
        };
        let (log_probs, memory) = self.act(z, &[observation], &self.memory)?;
        self.memory = memory;
        self.steps += 1;
        Ok(self.distributions(log_probs).remove(0))
    }

    /// Starts one lane per z: episodes that step together, one batched forward per step
    /// (evaluation), each lane with its own z and memory.
    pub fn lanes(&self, zs: &[Vec<f32>]) -> anyhow::Result<Lanes<'_>> {
        ensure!(!zs.is_empty(), "no lanes to start");
        for z in zs {
            ensure!(
                z.len() == self.config.z_dim,
                "z has {} numbers, the model expects {}",
                z.len(),
                self.config.z_dim
            );
        }
        let flat: Vec<f32> = zs.concat();
        let z = Tensor::from_data(
            TensorData::new(flat, [zs.len(), self.config.z_dim]),
            &self.device,
        );
        Ok(Lanes {
            agent: self,
            z,
            memory: Memory::default(),
        })
    }

    /// pi(a | o, z) of one step for each row of `z` and its observation, after `memory`.
    fn act(
        &self,
        z: Tensor<2>,
        observations: &[&Frame],
        memory: &Memory,
    ) -> anyhow::Result<(Tensor<4>, Memory)> {
        let tokens = self.model.observe(self.patches(observations)?);
        Ok(self.model.policy(z, tokens, memory))
    }

    /// The action distribution of each row of `log_probs` (`[rows, 1, axes, bins]`).
    fn distributions(&self, log_probs: Tensor<4>) -> Vec<ActionDistribution> {
        let bins = Bins::of(&self.config);
        let probs: Vec<f32> = softmax(log_probs.clone(), 3)
            .try_into_vec_as::<f32>()
            .expect("f32");
        let logs: Vec<f32> = log_probs.try_into_vec_as::<f32>().expect("f32");
        let (n, axes) = (bins.count, self.config.action_axes);
        let row = |values: &[f32], r: usize| -> Vec<Vec<f32>> {
            (0..axes)
                .map(|a| values[(r * axes + a) * n..(r * axes + a + 1) * n].to_vec())
                .collect()
        };
        (0..probs.len() / (axes * n))
            .map(|r| ActionDistribution {
                probs: row(&probs, r),
                log_probs: row(&logs, r),
                bins,
            })
            .collect()
    }

    /// Patches of frames, checked against the model's image size.
    pub fn patches(&self, frames: &[&Frame]) -> anyhow::Result<Tensor<3>> {
        let size = self.config.image_size;
        for f in frames {
            ensure!(
                f.width as usize == size && f.height as usize == size,
                "frame is {}x{}, the model expects {size}x{size}",
                f.width,
                f.height
            );
        }
        let rgb: Vec<&[u8]> = frames.iter().map(|f| f.rgb.as_slice()).collect();
        let data = patchify(&rgb, size, self.config.input_patch());
        let [patches, dim] = self.config.input_shape();
        let shape = [frames.len(), patches, dim];
        Ok(Tensor::from_data(
            TensorData::new(data, shape),
            &self.device,
        ))
    }
}

/// Episodes stepping together through one agent (see [`Agent::lanes`]).
pub struct Lanes<'a> {
    agent: &'a Agent,
    /// `[lanes, z_dim]`: each running lane's z.
    z: Tensor<2>,
    memory: Memory,
}

impl Lanes<'_> {
    /// Running lanes.
    pub fn len(&self) -> usize {
        self.z.dims()[0]
    }

    /// Whether every lane has been dropped.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// One step of every running lane, observation `i` for lane `i`: the same distributions
    /// as [`Agent::step`] on each alone.
    pub fn step(&mut self, observations: &[&Frame]) -> anyhow::Result<Vec<ActionDistribution>> {
        ensure!(
            observations.len() == self.len(),
            "{} observations for {} lanes",
            observations.len(),
            self.len()
        );
        let (log_probs, memory) = self.agent.act(self.z.clone(), observations, &self.memory)?;
        self.memory = memory;
        Ok(self.agent.distributions(log_probs))
    }

    /// Keeps lanes `rows` (indices among the running lanes, in order) and drops the rest.
    pub fn keep(&mut self, rows: &[usize]) {
        if rows.is_empty() {
            let z_dim = self.z.dims()[1];
            self.z = Tensor::zeros([0, z_dim], &self.z.device());
            self.memory = Memory::default();
            return;
        }
        let index = super::decoder::row_index(rows, &self.z.device());
        self.z = self.z.clone().select(0, index);
        self.memory = self.memory.rows(rows);
    }
}

fn to_latent(g: &Gaussian) -> Latent {
    Latent {
        mu: g.mu.try_to_vec_as::<f32>().expect("f32"),
        log_var: g.log_var.try_to_vec_as::<f32>().expect("f32"),
    }
}

fn argmax(p: &[f32]) -> usize {
    p.iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map_or(0, |(i, _)| i)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn tabletop(probs: [Vec<f32>; 2]) -> ActionDistribution {
        ActionDistribution {
            log_probs: probs
                .iter()
                .map(|p| p.iter().map(|q| q.ln()).collect())
                .collect(),
            probs: probs.to_vec(),
            bins: Bins {
                count: 5,
                range: 1.0,
            },
        }
    }

    #[test]
    fn the_mean_action_is_the_expected_bin_centre_and_the_mode_the_likeliest() {
        // Centres -1, -0.5, 0, 0.5, 1.
        let d = tabletop([vec![0.6, 0.0, 0.0, 0.0, 0.4], vec![0.0, 0.1, 0.2, 0.7, 0.0]]);
        let mean = d.decode(Decoding::Mean);
        assert!((mean[0] - -0.2).abs() < 1e-6, "{mean:?}");
        assert!((mean[1] - 0.3).abs() < 1e-6, "{mean:?}");
        assert_eq!(d.decode(Decoding::Mode), [-1.0, 0.5]);
    }

    #[test]
    fn choosing_among_allowed_actions_never_leaves_them() {
        let probs = vec![vec![0.5, 0.1, 0.3, 0.1]];
        let d = ActionDistribution {
            log_probs: vec![probs[0].iter().map(|p: &f32| p.ln()).collect()],
            probs,
            bins: Bins {
                count: 4,
                range: 1.0,
            },
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        assert_eq!(
            d.choose_among(&[1, 2, 3], true, &mut rng),
            2,
            "the most probable allowed"
        );
        let mut counts = [0usize; 4];
        for _ in 0..4000 {
            counts[d.choose_among(&[1, 3], false, &mut rng)] += 1;
        }
        assert_eq!(counts[0] + counts[2], 0, "only allowed actions");
        let share = counts[1] as f64 / 4000.0;
        assert!((share - 0.5).abs() < 0.04, "renormalised: {share}");
    }
}
