//! A state-input policy: the true positions of the effector and the blocks and the task's
//! moved block and goal, through an MLP into the same categorical action head as GROOT-2's,
//! trained by behaviour cloning on the same demonstrations. It reads no pixels and needs no
//! instruction encoder, so its BC and closed-loop success say how much of the pixel agent's
//! gap to the oracle is perception and instruction reading: if this policy fails too, the
//! action target or the horizon is what limits the agent.

use burn::module::Module;
use burn::nn::{Linear, LinearConfig};
use burn::tensor::activation::relu;
use burn::tensor::{Device, Int, Tensor, TensorData};
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rapier2d::glamx::Vec2;

use crate::data::Dataset;
use crate::env::tabletop::blocks::Block;
use crate::env::tabletop::board::{X_MAX, X_MIN, Y_MAX};
use crate::env::tabletop::physics::SimState;
use crate::env::tabletop::scene::Scene;
use crate::env::tabletop::tasks::{Family, Objective, Task};
use crate::model::action::{ActionHead, Bins};
use crate::model::{AXES, ModelConfig};

/// Floats describing one step: the effector (2); each of the eight blocks' position (2) and
/// yaw as cos, sin (2), zeros for a block not on the table; the moved block (one-hot, 8); the
/// family (one-hot, 5); the moved block's goal and the way there from the block (2 + 2).
pub const STEP_FEATURES: usize = 2 + 4 * Block::ALL.len() + Block::ALL.len() + 5 + 4;

/// `p` in board units: x and y each in [-1, 1] over the workspace.
fn board_units(p: Vec2) -> [f32; 2] {
    let (mid, half) = ((X_MIN + X_MAX) / 2.0, (X_MAX - X_MIN) / 2.0);
    [(p.x - mid) / half, p.y / Y_MAX]
}

/// What the policy reads of one step: `now` and `start` are the table now and at reset.
pub fn step_features(
    blocks: &[Block],
    now: &SimState,
    start: &SimState,
    task: &Task,
) -> [f32; STEP_FEATURES] {
    let mut f = [0.0f32; STEP_FEATURES];
    let (now_scene, start_scene) = (Scene::new(blocks, now), Scene::new(blocks, start));
    f[..2].copy_from_slice(&board_units(now.effector));
    for &block in blocks {
        let k = 2 + 4 * block_index(block);
        f[k..k + 2].copy_from_slice(&board_units(now_scene.position(block)));
        let yaw = now_scene.yaw(block);
        (f[k + 2], f[k + 3]) = (yaw.cos(), yaw.sin());
    }
    let moved = task.moved_block();
    let base = 2 + 4 * Block::ALL.len();
    f[base + block_index(moved)] = 1.0;
    let family = Family::ALL
        .iter()
        .position(|&x| x == task.family())
        .expect("a family");
    f[base + Block::ALL.len() + family] = 1.0;
    let goal = board_units(task.goal(&now_scene, &start_scene));
    let at = board_units(now_scene.position(moved));
    let k = base + Block::ALL.len() + 5;
    f[k..k + 2].copy_from_slice(&goal);
    (f[k + 2], f[k + 3]) = (goal[0] - at[0], goal[1] - at[1]);
    f
}

fn block_index(block: Block) -> usize {
    Block::ALL
        .iter()
        .position(|&b| b == block)
        .expect("every block is in Block::ALL")
}

/// The policy's input at step `t` of an episode whose steps' features are `steps`: the last
/// `history + 1` steps' features, oldest first, the first step repeated before the start.
pub fn with_history(steps: &[[f32; STEP_FEATURES]], t: usize, history: usize, out: &mut Vec<f32>) {
    for back in (0..=history).rev() {
        out.extend_from_slice(&steps[t.saturating_sub(back)]);
    }
}

/// The MLP and GROOT-2's action head.
#[derive(Module, Debug)]
pub struct StatePolicy {
    layers: Vec<Linear>,
    head: ActionHead,
}

impl StatePolicy {
    /// `depth` hidden layers of `width` on `history + 1` steps' features; the head's bins are
    /// `model`'s.
    pub fn new(
        history: usize,
        width: usize,
        depth: usize,
        model: &ModelConfig,
        device: &Device,
    ) -> Self {
        let mut layers = Vec::new();
        let mut inputs = STEP_FEATURES * (history + 1);
        for _ in 0..depth {
            layers.push(LinearConfig::new(inputs, width).init(device));
            inputs = width;
        }
        let head_config = ModelConfig {
            d_model: width,
            ..model.clone()
        };
        Self {
            layers,
            head: ActionHead::new(&head_config, device),
        }
    }

    /// Log-probabilities of every bin of every axis.
    ///
    /// # Shapes
    /// - x: `[batch, inputs]` -> `[batch, axes, bins]`
    pub fn forward(&self, x: Tensor<2>) -> Tensor<3> {
        let mut h = x;
        for layer in &self.layers {
            h = relu(layer.forward(h));
        }
        let [batch, width] = h.dims();
        let log_probs = self.head.forward(h.reshape([batch, 1, width])); // [batch, 1, axes, bins]
        let [_, _, axes, bins] = log_probs.dims();
        log_probs.reshape([batch, axes, bins])
    }

    /// -log pi(a | s) summed over the axes, averaged over the batch; `actions` are bin
    /// indices `[batch, axes]`.
    pub fn bc(&self, x: Tensor<2>, actions: Tensor<2, Int>) -> Tensor<1> {
        let picked = self.forward(x).gather(2, actions.unsqueeze_dim(2)); // [batch, axes, 1]
        picked.sum_dims_squeeze::<1, usize>(&[1, 2]).neg().mean()
    }

    /// The most probable bin's centre on each axis, for each row of `x`.
    pub fn act(&self, x: Tensor<2>, bins: Bins) -> Vec<[f32; AXES]> {
        let best: Vec<i64> = self
            .forward(x)
            .argmax(2)
            .try_into_vec_as::<i64>()
            .expect("integer bins");
        best.chunks(AXES)
            .map(|c| std::array::from_fn(|a| bins.center(c[a] as usize)))
            .collect()
    }
}

/// Every step of some episodes: features, and actions as bin indices.
pub struct StateSteps {
    /// Each episode's steps' features.
    pub episodes: Vec<Vec<[f32; STEP_FEATURES]>>,
    /// Each episode's actions, binned.
    pub actions: Vec<Vec<[i64; AXES]>>,
}

impl StateSteps {
    /// Reads episodes `indices` of `dataset`, binning actions by `bins`.
    pub fn load(dataset: &Dataset, indices: &[usize], bins: Bins) -> anyhow::Result<Self> {
        let blocks = dataset.manifest().block_set.blocks();
        let mut out = Self {
            episodes: Vec::with_capacity(indices.len()),
            actions: Vec::with_capacity(indices.len()),
        };
        for &i in indices {
            let e = dataset.episode(i)?;
            let start = e.state(0)?;
            let task = &e.record.task;
            let mut feats = Vec::with_capacity(e.length());
            let mut acts = Vec::with_capacity(e.length());
            for t in 0..e.length() {
                feats.push(step_features(blocks, &e.state(t)?, &start, task));
                acts.push(e.action(t).map(|v| bins.index(v) as i64));
            }
            out.episodes.push(feats);
            out.actions.push(acts);
        }
        Ok(out)
    }

    /// Steps held.
    pub fn len(&self) -> usize {
        self.episodes.iter().map(Vec::len).sum()
    }

    /// Whether no step is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The inputs and actions of `picks` ((episode, step) pairs) as tensors.
    pub fn batch(
        &self,
        picks: &[(usize, usize)],
        history: usize,
        device: &Device,
    ) -> (Tensor<2>, Tensor<2, Int>) {
        let inputs = STEP_FEATURES * (history + 1);
        let mut x = Vec::with_capacity(picks.len() * inputs);
        let mut a = Vec::with_capacity(picks.len() * AXES);
        for &(e, t) in picks {
            with_history(&self.episodes[e], t, history, &mut x);
            a.extend(self.actions[e][t]);
        }
        (
            Tensor::from_data(TensorData::new(x, [picks.len(), inputs]), device),
            Tensor::from_data(TensorData::new(a, [picks.len(), AXES]), device),
        )
    }

    /// `count` (episode, step) pairs drawn uniformly over every step.
    pub fn draw(&self, count: usize, rng: &mut ChaCha8Rng) -> Vec<(usize, usize)> {
        let total = self.len();
        let starts: Vec<usize> = self
            .episodes
            .iter()
            .scan(0, |s, e| {
                let at = *s;
                *s += e.len();
                Some(at)
            })
            .collect();
        (0..count)
            .map(|_| {
                let k = rng.random_range(0..total);
                let e = starts.partition_point(|&s| s <= k) - 1;
                (e, k - starts[e])
            })
            .collect()
    }

    /// Every (episode, step) pair, in order.
    pub fn every_step(&self) -> Vec<(usize, usize)> {
        (self.episodes.iter().enumerate())
            .flat_map(|(e, steps)| (0..steps.len()).map(move |t| (e, t)))
            .collect()
    }
}

/// The seeded generator of a training run's draws.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::tabletop::physics::BlockState;
    use crate::env::tabletop::tasks::{BlockToAbsoluteLocation, Location};

    fn table() -> (Vec<Block>, SimState) {
        let blocks = vec![Block::ALL[1], Block::ALL[4]];
        let state = SimState {
            blocks: vec![
                BlockState::at_rest(Vec2::new(0.2, -0.1), 0.0),
                BlockState::at_rest(Vec2::new(0.5, 0.2), std::f32::consts::FRAC_PI_2),
            ],
            effector: Vec2::new((X_MIN + X_MAX) / 2.0, 0.0),
        };
        (blocks, state)
    }

    #[test]
    fn features_place_each_block_by_name_and_the_goal_relative_to_the_moved_block() {
        let (blocks, state) = table();
        let task = Task::BlockToAbsoluteLocation(BlockToAbsoluteLocation {
            block: Block::ALL[4],
            location: Location::Center,
        });
        let f = step_features(&blocks, &state, &state, &task);
        let scene = Scene::new(&blocks, &state);
        assert_eq!(&f[..2], &[0.0, 0.0], "the effector at the board's centre");
        let at = |b: usize| 2 + 4 * b;
        assert_eq!(
            &f[at(1)..at(1) + 2],
            &board_units(scene.position(Block::ALL[1]))
        );
        assert_eq!(
            &f[at(4)..at(4) + 2],
            &board_units(scene.position(Block::ALL[4]))
        );
        assert!(
            (f[at(4) + 2]).abs() < 1e-6 && (f[at(4) + 3] - 1.0).abs() < 1e-6,
            "yaw pi/2"
        );
        assert!(
            f[at(0)..at(0) + 4].iter().all(|&v| v == 0.0),
            "a block not on the table"
        );
        let base = 2 + 4 * Block::ALL.len();
        let one_hot: Vec<usize> = (base..base + 13).filter(|&k| f[k] == 1.0).collect();
        assert_eq!(
            one_hot,
            vec![base + 4, base + Block::ALL.len() + 1],
            "moved block, family"
        );
        let goal = board_units(Location::Center.point());
        let k = base + 13;
        assert_eq!(&f[k..k + 2], &goal);
        let moved = board_units(scene.position(Block::ALL[4]));
        assert_eq!(&f[k + 2..k + 4], &[goal[0] - moved[0], goal[1] - moved[1]]);
    }

    #[test]
    fn history_is_oldest_first_and_repeats_the_first_step_before_the_start() {
        let steps: Vec<[f32; STEP_FEATURES]> = (0..3).map(|t| [t as f32; STEP_FEATURES]).collect();
        let mut out = Vec::new();
        with_history(&steps, 1, 2, &mut out);
        let firsts: Vec<f32> = out.chunks(STEP_FEATURES).map(|c| c[0]).collect();
        assert_eq!(firsts, vec![0.0, 0.0, 1.0]);
        out.clear();
        with_history(&steps, 2, 0, &mut out);
        assert_eq!(out.len(), STEP_FEATURES);
        assert_eq!(out[0], 2.0);
    }
}
