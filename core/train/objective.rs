//! The two objectives of GROOT-2 (paper eqs. 2-4) and the ablations of docs/design.md §6.1.
//!
//! Per segment, sums over its steps (as in the paper, not means):
//! - unlabeled: L_dem = sum_t -log pi(a_t | o_<=t, z), z ~ e(z|o_1:N), + beta1 KL(e(z|o_1:N) || e(z|o_1))
//!   (KL taken as max(KL, free_bits) when the config grants free bits)
//! - labeled:   L_lab = sum_t -log pi(a_t | o_<=t, z), z ~ e(z|w),     + beta2 (-E_{z~sg[e(z|w)]} log e(z|o_1:N))
//!
//! The batch loss is the mean over its segments, so each objective is weighted by its share
//! of the batch, which is the dataset's ratio (paper figure 3).

use burn::tensor::{Bool, Tensor};

use super::batch::Batch;
use crate::model::{Groot, Memory, Objective, TrainConfig};

/// What the KL term of an unlabeled segment is taken against.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum KlTarget {
    /// e(z | o_1), the learned first-frame prior (GROOT-2).
    Prior,
    /// N(0, I) (GROOT-1 style, eq. 1 with k = 0).
    Standard,
    /// No KL (the autoencoder ablation).
    None,
}

impl Objective {
    fn kl_target(self) -> KlTarget {
        match self {
            _ if self.trains_prior() => KlTarget::Prior,
            Objective::SelfSupervised => KlTarget::Standard,
            // no_l_dem's autoencoder, unconditioned BC; language_only samples no unlabeled
            // segment.
            _ => KlTarget::None,
        }
    }
}

/// The loss of one batch and its terms per segment.
pub struct Terms {
    /// The scalar to minimise.
    pub loss: Tensor<1>,
    /// BC of each segment: summed NLL of its actions, `[batch]`.
    pub bc: Tensor<1>,
    /// KL of each unlabeled segment (segments `labeled..`), when the objective has one.
    pub kl: Option<Tensor<1>>,
    /// Alignment NLL of each labeled segment (segments `..labeled`).
    pub align_nll: Option<Tensor<1>>,
    /// Summed squared error of the state head over each segment's steps, when it has one.
    pub state: Option<Tensor<1>>,
    /// Summed squared error of the goal head over each segment's steps, when it has one.
    pub goal: Option<Tensor<1>>,
    /// -log p(moved block | z) of each segment, when the model has a block head.
    pub block: Option<Tensor<1>>,
}

/// Computes the objective on a batch at optimiser step `step` (which sets the betas' warm-up).
pub fn terms(
    model: &Groot,
    batch: &Batch,
    objective: Objective,
    train: &TrainConfig,
    step: usize,
) -> Terms {
    let scale = super::optim::beta_scale(train, step);
    let [n, _] = batch.valid.dims();
    let (tokens, video, video_valid) = observe(model, batch);
    let (z, kl, align_nll) = if objective == Objective::Unconditioned {
        (batch.eps.zeros_like(), None, None)
    } else {
        latents(model, batch, video, video_valid, objective)
    };
    let state = state_error(model, &tokens, batch);
    let block = block_error(model, &z, batch);
    let (hidden, _) = model.policy_hidden(z, tokens, &Memory::default()); // [n, time, d_model]
    let goal = goal_error(model, &hidden, batch);
    let bc = behaviour_cloning(model.act(hidden), batch);
    // The mean over segments of each segment's L_dem or L_lab.
    let mut total = bc.clone().sum();
    if let Some(align) = &align_nll {
        total = total + align.clone().sum().mul_scalar(train.beta2 * scale);
    }
    if let Some(kl) = &kl {
        let charged = kl.clone().clamp_min(train.free_bits);
        total = total + charged.sum().mul_scalar(train.beta1 * scale);
    }
    if let Some(state) = &state {
        total = total + state.clone().sum().mul_scalar(train.state_weight);
    }
    if let Some(goal) = &goal {
        total = total + goal.clone().sum().mul_scalar(train.goal_weight);
    }
    if let Some(block) = &block {
        total = total + block.clone().sum().mul_scalar(train.block_weight);
    }
    Terms {
        loss: total.div_scalar(n as f32),
        bc,
        kl,
        align_nll,
        state,
        goal,
        block,
    }
}

/// The auxiliary block loss (not in the paper): -log p(moved block | z) per segment, `[batch]`.
fn block_error(model: &Groot, z: &Tensor<2>, batch: &Batch) -> Option<Tensor<1>> {
    let moved = batch.moved_blocks.clone()?;
    let log_probs = model.predict_block(z.clone())?; // [batch, BLOCK_CLASSES]
    Some(
        log_probs
            .gather(1, moved.unsqueeze_dim(1))
            .squeeze_dim(1)
            .neg(),
    )
}

/// The auxiliary state loss (not in the paper): per segment, the squared error of the
/// predicted normalised positions summed over its valid steps, `[batch]`.
fn state_error(model: &Groot, tokens: &Tensor<3>, batch: &Batch) -> Option<Tensor<1>> {
    let targets = batch.state_targets.clone()?;
    let predicted = model.predict_state(tokens.clone())?; // [n * time, targets]
    Some(squared_error(predicted, targets, batch))
}

/// The auxiliary goal loss (not in the paper): per segment, the squared error of the
/// predicted positions of the moved block now and at the end, summed over its valid steps.
fn goal_error(model: &Groot, hidden: &Tensor<3>, batch: &Batch) -> Option<Tensor<1>> {
    let targets = batch.goal_targets.clone()?;
    let predicted = model.predict_goal(hidden.clone())?; // [n * time, GOAL_TARGETS]
    Some(squared_error(predicted, targets, batch))
}

/// Squared error summed over outputs and valid steps: `[n * time, k]` twice -> `[batch]`.
fn squared_error(predicted: Tensor<2>, targets: Tensor<2>, batch: &Batch) -> Tensor<1> {
    let [n, time] = batch.valid.dims();
    let per_frame = (predicted - targets).square().sum_dim(1).reshape([n, time]);
    (per_frame * batch.step_mask.clone())
        .sum_dim(1)
        .squeeze_dim(1)
}

/// One backbone pass over every frame of the batch: the policy's patch tokens
/// `[n * time, patches, d_model]`, and the posterior's video tokens `[n, frames, d_model]`
/// with their validity (the segment itself, or the frames spread over its episode).
pub fn observe(model: &Groot, batch: &Batch) -> (Tensor<3>, Tensor<3>, Tensor<2, Bool>) {
    let [n, time] = batch.valid.dims();
    let tokens = model.observe(batch.patches.clone());
    if batch.posterior_frames == 0 {
        let video = model.video_tokens(tokens.clone(), n); // [n, time, d_model]
        return (tokens, video, batch.valid.clone());
    }
    let [frames, patches, d] = tokens.dims();
    let policy = tokens.clone().slice([0..n * time, 0..patches, 0..d]);
    let video = model.video_tokens(tokens.slice([n * time..frames, 0..patches, 0..d]), n);
    let valid = Tensor::<2, Bool>::full([n, batch.posterior_frames], true, &video.device());
    (policy, video, valid)
}

/// z for every segment (label latents first), the KL of the unlabeled ones and the
/// alignment NLL of the labeled ones.
fn latents(
    model: &Groot,
    batch: &Batch,
    video: Tensor<3>,
    video_valid: Tensor<2, Bool>,
    objective: Objective,
) -> (Tensor<2>, Option<Tensor<1>>, Option<Tensor<1>>) {
    let [n, time, d] = video.dims();
    let labeled = batch.labeled;
    let posterior = model.posterior(video.clone(), video_valid);
    let mut z = Vec::new();
    let mut align_nll = None;
    if let Some(labels) = &batch.labels {
        let label = model.encode_labels(labels);
        z.push(label.sample(batch.eps.clone().slice(0..labeled)));
        // eq. 3: alignment term, closed form for diagonal Gaussians; sg[] on the label.
        align_nll = Some(posterior.rows(0, labeled).expected_nll(&label.detach()));
    }
    let mut kl = None;
    if labeled < n {
        let unlabeled = posterior.rows(labeled, n);
        z.push(unlabeled.sample(batch.eps.clone().slice(labeled..n)));
        kl = match objective.kl_target() {
            KlTarget::Prior => {
                let prior = model.prior(video.slice([labeled..n, 0..time, 0..d]));
                Some(unlabeled.kl(&prior))
            }
            KlTarget::Standard => Some(unlabeled.kl(&unlabeled.standard_like())),
            KlTarget::None => None,
        };
    }
    (Tensor::cat(z, 0), kl, align_nll)
}

/// Summed -log pi(a_t | o_<=t, z) over the valid steps and both axes: `[batch]`.
pub fn behaviour_cloning(log_probs: Tensor<4>, batch: &Batch) -> Tensor<1> {
    (step_nll(log_probs, batch) * batch.step_mask.clone())
        .sum_dim(1)
        .squeeze_dim(1)
}

/// -log pi(a_t | o_<=t, z) of every step, both axes summed (padding included): `[batch, time]`.
pub fn step_nll(log_probs: Tensor<4>, batch: &Batch) -> Tensor<2> {
    let picked = log_probs.gather(3, batch.actions.clone().unsqueeze_dim(3)); // [n, time, axes, 1]
    picked.sum_dims_squeeze::<2, usize>(&[2, 3]).neg()
}

/// R = BC / (BC + KL) of one segment: 0 is mechanical imitation, 1 posterior collapse.
pub fn r_ratio(bc: f32, kl: f32) -> f32 {
    bc / (bc + kl)
}
