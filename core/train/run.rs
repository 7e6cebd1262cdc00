//! The resumable training loop. Batches depend only on (seed, step), checkpoints hold the
//! weights and the optimiser state, and metrics.jsonl is cut back to the checkpoint on
//! resume, so a run killed at any moment continues the same loss curve.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, bail, ensure};
use burn::optim::GradientsParams;
use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use super::atari::AtariCorpus;
use super::batch::{Corpus, Demonstrations};
use super::objective::{Terms, r_ratio, terms};
use super::optim::learning_rate;
use super::validate::Validation;
use crate::atomic::write_atomic;
use crate::data::atari::{AtariDataset, is_atari};
use crate::data::dataset::Dataset;
use crate::kernels::AdamW;
use crate::model::weights::load_weights;
use crate::model::{Config, Groot, WordPieces};
use crate::run::{
    CONFIG_FILE, HeldOut, INIT_FILE, METRICS_FILE, Run, TOKENIZER_FILE, TrainState, VALIDATION_LOG,
    WEIGHTS_FILE, load_optimizer, metrics_before, read_state, write_checkpoint,
};

/// What `groot train` was asked to do.
pub struct TrainOptions {
    /// The dataset directory.
    pub data: PathBuf,
    /// The config of a new run (None when resuming: the run's own is used).
    pub config: Option<Config>,
    /// The run directory.
    pub out: PathBuf,
    /// Train until this many steps have been taken in all.
    pub steps: usize,
    /// Continue the run in `out` from its last checkpoint.
    pub resume: bool,
    /// A new run starts from this run's weights (its latest checkpoint, which may be an
    /// export) instead of a fresh initialisation; the optimiser starts afresh.
    pub init: Option<PathBuf>,
    /// Where tensors live: `Device::flex()` or a GPU; autodiff is added here.
    pub device: Device,
}

/// One line of metrics.jsonl.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepMetrics {
    /// 0-based step index.
    pub step: usize,
    /// The batch loss (mean over segments of L_dem or L_lab).
    pub loss: f32,
    /// Mean BC of a segment (summed NLL of its actions).
    pub bc: f32,
    /// BC divided by the steps it sums over: nats per action.
    pub bc_per_step: f32,
    /// Mean KL of the unlabeled segments, when the objective has a KL.
    pub kl: Option<f32>,
    /// Mean R = BC/(BC+KL) of the unlabeled segments.
    pub r: Option<f32>,
    /// Mean alignment NLL of the labeled segments.
    pub align_nll: Option<f32>,
    /// Mean squared error of the state head per step (sum over its outputs), when it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_mse: Option<f32>,
    /// Mean squared error of the goal head per step (sum over its outputs), when it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_mse: Option<f32>,
    /// Mean -log p(moved block | z) per segment, when the model has a block head.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub block_nll: Option<f32>,
    /// Learning rate used for this step.
    pub lr: f64,
    /// Global gradient norm before clipping.
    pub grad_norm: f32,
    /// Segments per second through this step (forward, backward, update).
    pub samples_per_s: f32,
    /// Labeled segments in the batch.
    pub labeled: usize,
}

/// Trains (or resumes) a run; `on_step` sees every step's metrics as they are logged.
pub fn train(
    opts: &TrainOptions,
    mut on_step: impl FnMut(&StepMetrics),
) -> anyhow::Result<TrainState> {
    let run = prepare_run(opts)?;
    let config = &run.config;
    let (corpus, held_out) = load_demonstrations(&opts.data, &run)?;
    corpus.labeled_per_batch(config.train.objective, config.train.batch)?;
    let validation = Validation::new(held_out);
    let device = opts.device.clone().autodiff();
    device.seed(config.train.seed);
    config.model.check_size(run.tokenizer.vocab_size())?;
    let mut model = Groot::init(&config.model, run.tokenizer.vocab_size(), &device)
        .with_prior_of(config.train.objective);
    let mut optimizer = config.train.optimizer();
    let mut state = TrainState::default();
    match (run.checkpoint(), &opts.init) {
        (Some(ckpt), _) => {
            model = load_weights(model, &ckpt.join(WEIGHTS_FILE))?;
            load_optimizer(&mut optimizer, &ckpt)?;
            state = read_state(&ckpt)?;
        }
        (None, Some(init)) => model = init_from(model, init, &run.dir)?,
        (None, None) => {}
    }
    let mut metrics = MetricsLog::open(&run.dir, METRICS_FILE, state.step)?;
    let mut val_log = MetricsLog::open(&run.dir, VALIDATION_LOG, state.step)?;
    let train = &config.train;
    while state.step < opts.steps {
        let started = Instant::now();
        let (segments, labeled, eps) = corpus.sample(
            train.seed,
            state.step,
            train.objective,
            train.batch,
            train.segment,
            config.model.z_dim,
            train.mirror,
        )?;
        let batch = corpus.batch(
            segments,
            labeled,
            &eps,
            train.segment,
            &config.model,
            &device,
        );
        let terms = terms(&model, &batch, train.objective, train, state.step);
        let lr = learning_rate(train, state.step);
        let (next, grad_norm) = update(model, &mut optimizer, &terms, lr, train.clip_norm);
        model = next;
        let seconds = started.elapsed().as_secs_f64();
        let steps_in_batch: usize = batch.segments.iter().map(|s| s.len).sum();
        let line = summarise(
            &terms,
            labeled,
            steps_in_batch,
            state.step,
            lr,
            grad_norm,
            train.batch as f64 / seconds,
        );
        metrics.append(&line)?;
        on_step(&line);
        state.step += 1;
        state.samples += train.batch as u64;
        state.seconds += seconds;
        if state.step % train.val_every == 0 || state.step == opts.steps {
            let scored = validation.score(
                &model,
                corpus.as_ref(),
                config,
                state.step - 1,
                &opts.device,
            );
            for line in scored {
                val_log.append(&line)?;
            }
        }
        if state.step % train.checkpoint_every == 0 || state.step == opts.steps {
            write_checkpoint(&run.dir, &model, Some(&optimizer), &state)?;
        }
    }
    Ok(state)
}

/// Demonstrations in memory.
type Loaded = Box<dyn Demonstrations>;

/// The run's training episodes and its held-out ones (None when it holds none out), from a
/// tabletop or an Atari dataset; writes the split into the run directory.
fn load_demonstrations(data: &Path, run: &Run) -> anyhow::Result<(Loaded, Option<Loaded>)> {
    let (model, train) = (&run.config.model, &run.config.train);
    if is_atari(data) {
        ensure!(
            !train.mirror,
            "{}: Atari segments cannot be mirrored",
            data.display()
        );
        let mut dataset = AtariDataset::open(data)?;
        if let Some(f) = train.label_fraction {
            dataset = dataset.with_label_fraction(f)?;
        }
        let seed = dataset.manifest().seed;
        let split = HeldOut::draw_from(data, dataset.len(), seed, train.val_episodes);
        split.write(&run.dir)?;
        super::atari::write_games(&run.dir, &dataset)?;
        let load = |indices: &[usize]| -> anyhow::Result<Loaded> {
            Ok(Box::new(AtariCorpus::load_episodes(
                &dataset, model, indices,
            )?))
        };
        let held = (!split.validation.is_empty()).then(|| load(&split.validation));
        return Ok((load(&split.training)?, held.transpose()?));
    }
    let mut dataset = Dataset::open(data)?;
    if let Some(f) = train.label_fraction {
        dataset = dataset.with_label_fraction(f)?;
    }
    let split = HeldOut::draw(&dataset, train.val_episodes);
    split.write(&run.dir)?;
    let tokenizer = &run.tokenizer;
    let mut corpus = Corpus::load_episodes(&dataset, tokenizer, model, &split.training)?;
    if train.mirror {
        corpus = corpus.with_mirrored_sentences(tokenizer, model)?;
    }
    let held = (!split.validation.is_empty())
        .then(|| Corpus::load_episodes(&dataset, tokenizer, model, &split.validation))
        .transpose()?
        .map(|c| Box::new(c) as Loaded);
    Ok((Box::new(corpus), held))
}

/// `model` with the weights of run `init`'s latest checkpoint, recorded in `dir`'s init.json.
fn init_from(model: Groot, init: &Path, dir: &Path) -> anyhow::Result<Groot> {
    let from = Run::open(init).with_context(|| format!("--init {}", init.display()))?;
    let ckpt = from
        .checkpoint()
        .with_context(|| format!("--init {}: no checkpoint", init.display()))?;
    let model = load_weights(model, &ckpt.join(WEIGHTS_FILE))?;
    let provenance = serde_json::json!({
        "from": init.display().to_string(),
        "step": read_state(&ckpt)?.step,
    });
    write_atomic(&dir.join(INIT_FILE), provenance.to_string().as_bytes())?;
    Ok(model)
}

fn update(model: Groot, optimizer: &mut AdamW, terms: &Terms, lr: f64, clip: f32) -> (Groot, f32) {
    let grads = GradientsParams::from_grads(terms.loss.backward(), &model);
    optimizer.step(lr, model, grads, clip)
}

fn summarise(
    terms: &Terms,
    labeled: usize,
    steps: usize,
    step: usize,
    lr: f64,
    grad_norm: f32,
    samples_per_s: f64,
) -> StepMetrics {
    let bc = values(&terms.bc);
    let kl = terms.kl.as_ref().map(values);
    let r = kl.as_ref().map(|kl| {
        let rs: Vec<f32> = kl
            .iter()
            .zip(&bc[labeled..])
            .map(|(&k, &b)| r_ratio(b, k))
            .collect();
        mean(&rs)
    });
    StepMetrics {
        step,
        loss: terms.loss.clone().into_scalar::<f32>(),
        bc: mean(&bc),
        bc_per_step: bc.iter().sum::<f32>() / steps.max(1) as f32,
        kl: kl.as_deref().map(mean),
        r,
        align_nll: terms.align_nll.as_ref().map(|a| mean(&values(a))),
        state_mse: terms.state.as_ref().map(|s| per_step(s, steps)),
        goal_mse: terms.goal.as_ref().map(|g| per_step(g, steps)),
        block_nll: terms.block.as_ref().map(|b| b.clone().mean().into_scalar()),
        lr,
        grad_norm,
        samples_per_s: samples_per_s as f32,
        labeled,
    }
}

fn values(t: &burn::tensor::Tensor<1>) -> Vec<f32> {
    t.clone().detach().try_into_vec_as::<f32>().expect("f32")
}

/// A per-segment sum averaged over the batch's steps.
fn per_step(per_segment: &burn::tensor::Tensor<1>, steps: usize) -> f32 {
    values(per_segment).iter().sum::<f32>() / steps.max(1) as f32
}

fn mean(v: &[f32]) -> f32 {
    v.iter().sum::<f32>() / v.len().max(1) as f32
}

/// Creates a new run directory, or opens one to resume.
fn prepare_run(opts: &TrainOptions) -> anyhow::Result<Run> {
    let out = &opts.out;
    if opts.resume {
        let run = Run::open(out)?;
        run.clear_stale_checkpoint()?;
        if let Some(config) = &opts.config
            && config != &run.config
        {
            bail!(
                "{}: --config differs from the run's own {CONFIG_FILE}; resume without --config",
                out.display()
            );
        }
        return Ok(run);
    }
    let Some(config) = &opts.config else {
        bail!("a new run needs --config")
    };
    if out.exists() && !only_an_interrupted_setup(out) {
        bail!(
            "{}: already exists (pass --resume to continue it)",
            out.display()
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("{}: cannot create", out.display()))?;
    // A run started from another's weights keeps its vocabulary; an Atari run's labels are
    // returns, so no sentence reaches its text embedding.
    let tokenizer = if let Some(init) = &opts.init {
        let path = init.join(TOKENIZER_FILE);
        std::fs::read(&path).with_context(|| format!("--init: cannot read {}", path.display()))?
    } else if is_atari(&opts.data) {
        WordPieces::specials_only_json()
    } else {
        WordPieces::BUNDLED.to_vec()
    };
    write_atomic(&out.join(TOKENIZER_FILE), &tokenizer)?;
    write_atomic(&out.join(CONFIG_FILE), config.to_toml().as_bytes())?;
    Run::open(out)
}

/// Whether `dir` holds nothing but what a new run writes before its first step (its config
/// and tokenizer, or their temporary copies): what a run killed while starting leaves.
fn only_an_interrupted_setup(dir: &Path) -> bool {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return false;
    };
    entries.flatten().all(|e| {
        let name = e.file_name().to_string_lossy().into_owned();
        e.path().is_file()
            && (name == CONFIG_FILE || name == TOKENIZER_FILE || name.ends_with(".partial"))
    })
}

/// A JSON-lines log of the run (metrics.jsonl, validation.jsonl), cut back to the
/// checkpoint's step on resume.
struct MetricsLog {
    file: std::fs::File,
}

impl MetricsLog {
    fn open(run: &Path, name: &str, step: usize) -> anyhow::Result<Self> {
        let path = run.join(name);
        let old = std::fs::read_to_string(&path).unwrap_or_default();
        write_atomic(&path, metrics_before(&old, step).as_bytes())?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .with_context(|| format!("{}: cannot open", path.display()))?;
        Ok(Self { file })
    }

    fn append(&mut self, line: &impl Serialize) -> anyhow::Result<()> {
        writeln!(self.file, "{}", serde_json::to_string(line)?).context("run log: cannot write")
    }
}

/// Reads a run's metrics.jsonl (lines that do not parse are skipped).
pub fn read_metrics(run: &Path) -> anyhow::Result<Vec<StepMetrics>> {
    let path = run.join(METRICS_FILE);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    Ok(text
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect())
}
