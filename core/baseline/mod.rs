//! Baselines that bound the agent from above: a policy given the simulator's true state
//! instead of pixels and an instruction ([`state_policy`]), trained and evaluated as GROOT-2
//! is (same demonstrations and held-out split, same action head and schedule, same
//! evaluation layouts), so that the gap between the oracle and the agent splits into what
//! perception costs and what the policy costs.

pub mod state_policy;

use burn::module::Module;
use burn::tensor::Device;
use rayon::prelude::*;

use crate::env::Environment;
use crate::env::tabletop::tasks::Family;
use crate::env::tabletop::{MAX_STEPS, Tabletop, TabletopConfig, TaskSpec};
use crate::eval::{FamilyResult, Score, eval_seed, moved_the_named_block};
use crate::model::action::Bins;
use crate::model::{ModelConfig, TrainConfig};
use crate::train::optim::learning_rate;
pub use state_policy::{STEP_FEATURES, StatePolicy, StateSteps, step_features, with_history};

/// The state policy's size and training.
#[derive(Clone, Debug)]
pub struct StatePolicyOptions {
    /// Earlier steps read besides the current one.
    pub history: usize,
    /// Width of each hidden layer.
    pub width: usize,
    /// Hidden layers.
    pub depth: usize,
    /// Optimiser steps.
    pub steps: usize,
    /// Steps (state, action pairs) per batch.
    pub batch: usize,
    /// Held-out BC is measured every this many steps (and at the last).
    pub val_every: usize,
}

/// Held-out BC per step at one training step.
#[derive(Clone, Debug, serde::Serialize)]
pub struct HeldOutBc {
    /// 0-based index of the last step taken.
    pub step: usize,
    /// -log pi(a | s), both axes summed, averaged over every held-out step.
    pub bc: f32,
    /// The same on the training batch of that step.
    pub train_bc: f32,
}

/// Trains a state policy on `training` by behaviour cloning, AdamW on `train`'s schedule
/// (its lr, warm-up, cosine, weight decay, clip and seed), scoring `held_out` as it goes.
pub fn train_state_policy(
    training: &StateSteps,
    held_out: &StateSteps,
    options: &StatePolicyOptions,
    model: &ModelConfig,
    train: &TrainConfig,
    device: &Device,
    mut on_step: impl FnMut(usize, f32),
) -> anyhow::Result<(StatePolicy, Vec<HeldOutBc>)> {
    anyhow::ensure!(!training.is_empty(), "no training steps");
    anyhow::ensure!(!held_out.is_empty(), "no held-out steps");
    let autodiff = device.clone().autodiff();
    autodiff.seed(train.seed);
    let mut policy = StatePolicy::new(
        options.history,
        options.width,
        options.depth,
        model,
        &autodiff,
    );
    let mut optimizer = train.optimizer();
    let mut rng = state_policy::rng(train.seed);
    let mut curve = Vec::new();
    for step in 0..options.steps {
        let picks = training.draw(options.batch, &mut rng);
        let (x, actions) = training.batch(&picks, options.history, &autodiff);
        let loss = policy.bc(x, actions);
        let train_bc = loss.clone().into_scalar::<f32>();
        let grads = burn::optim::GradientsParams::from_grads(loss.backward(), &policy);
        let lr = learning_rate(train, step);
        policy = optimizer.step(lr, policy, grads, train.clip_norm).0;
        on_step(step, train_bc);
        if (step + 1) % options.val_every == 0 || step + 1 == options.steps {
            let bc = held_out_bc(&policy.valid(), held_out, options.history, device);
            curve.push(HeldOutBc { step, bc, train_bc });
        }
    }
    Ok((policy.valid(), curve))
}

/// Rows scored together when measuring held-out BC.
const SCORE_BATCH: usize = 4096;

/// Mean BC per step over every step of `steps`.
pub fn held_out_bc(
    policy: &StatePolicy,
    steps: &StateSteps,
    history: usize,
    device: &Device,
) -> f32 {
    let all = steps.every_step();
    let mut total = 0.0f64;
    for chunk in all.chunks(SCORE_BATCH) {
        let (x, actions) = steps.batch(chunk, history, device);
        total += policy.bc(x, actions).into_scalar::<f32>() as f64 * chunk.len() as f64;
    }
    (total / all.len() as f64) as f32
}

/// BC per step of a policy that reads nothing: each axis's bin frequencies over every step
/// of `training` (add-one smoothed), scored on every step of `held_out`. What the state
/// policy must beat to be reading the state at all.
pub fn frequency_bc(training: &StateSteps, held_out: &StateSteps, bins: usize) -> f32 {
    let mut counts = vec![vec![1.0f64; bins]; crate::model::AXES];
    for actions in &training.actions {
        for a in actions {
            for (axis, &bin) in a.iter().enumerate() {
                counts[axis][bin as usize] += 1.0;
            }
        }
    }
    let log_p: Vec<Vec<f64>> = counts
        .iter()
        .map(|c| {
            let total: f64 = c.iter().sum();
            c.iter().map(|n| (n / total).ln()).collect()
        })
        .collect();
    let (mut nll, mut steps) = (0.0f64, 0usize);
    for actions in &held_out.actions {
        for a in actions {
            nll -= a
                .iter()
                .enumerate()
                .map(|(axis, &bin)| log_p[axis][bin as usize])
                .sum::<f64>();
            steps += 1;
        }
    }
    (nll / steps.max(1) as f64) as f32
}

/// Rolls the state policy out on `episodes` evaluation layouts per family (those `groot
/// eval` poses at `seed`), every episode stepped together, each action the most probable
/// bin on each axis.
pub fn evaluate_state_policy(
    policy: &StatePolicy,
    history: usize,
    bins: Bins,
    tabletop: &TabletopConfig,
    families: &[Family],
    episodes: usize,
    seed: u64,
    device: &Device,
) -> anyhow::Result<Vec<FamilyResult>> {
    let jobs: Vec<(Family, usize)> = families
        .iter()
        .flat_map(|&f| (0..episodes).map(move |i| (f, i)))
        .collect();
    let mut envs = jobs
        .par_iter()
        .map(|&(family, index)| {
            let mut env = Tabletop::new(tabletop.clone())?;
            env.reset(eval_seed(seed, family, index), TaskSpec::Family(family))?;
            Ok(env)
        })
        .collect::<anyhow::Result<Vec<Tabletop>>>()?;
    let blocks = tabletop.block_set.blocks();
    let features = |env: &Tabletop| {
        let state = env.save();
        step_features(blocks, &state.sim, &state.start, &state.task)
    };
    let mut histories: Vec<Vec<_>> = envs.iter().map(|e| vec![features(e)]).collect();
    let mut success = vec![false; envs.len()];
    let mut running: Vec<usize> = (0..envs.len()).collect();
    for _ in 0..MAX_STEPS.min(tabletop.max_steps) {
        if running.is_empty() {
            break;
        }
        let mut x = Vec::new();
        for &e in &running {
            with_history(&histories[e], histories[e].len() - 1, history, &mut x);
        }
        let inputs = STEP_FEATURES * (history + 1);
        let x = burn::tensor::Tensor::from_data(
            burn::tensor::TensorData::new(x, [running.len(), inputs]),
            device,
        );
        let actions = policy.act(x, bins);
        let mut still = Vec::new();
        for (&e, &a) in running.iter().zip(&actions) {
            let outcome = envs[e].advance(a);
            if outcome.done {
                success[e] = outcome.success;
            } else {
                histories[e].push(features(&envs[e]));
                still.push(e);
            }
        }
        running = still;
    }
    for &e in &running {
        success[e] = envs[e].success();
    }
    Ok(families
        .iter()
        .map(|&family| {
            let mine: Vec<usize> = (0..jobs.len()).filter(|&k| jobs[k].0 == family).collect();
            let count = |pick: &dyn Fn(usize) -> bool| Score {
                successes: mine.iter().filter(|&&k| pick(k)).count(),
                episodes: mine.len(),
            };
            FamilyResult {
                family,
                score: count(&|k| success[k]),
                named: count(&|k| moved_the_named_block(&envs[k])),
            }
        })
        .collect())
}
