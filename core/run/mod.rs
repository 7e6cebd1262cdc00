//! The run directory: what `groot train` writes and everything else reads, owned here so
//! that adding a file to a run is a change in one place (docs/design.md §6.4).
//!
//! A run directory holds `config.toml`, `tokenizer.json`, `metrics.jsonl` and `checkpoint/`:
//! `model.safetensors` (readable from Python), `optimizer.safetensors` (the AdamW state,
//! absent in exported checkpoints) and `state.json` (the step it was taken at); and, when
//! they apply, `validation.json` (the held-out episodes), `validation.jsonl`, `init.json` and
//! an Atari run's `games.json`. `checkpoint/` is replaced as a whole: written under a hidden
//! name, then renamed into place.

mod held_out;

use std::path::{Path, PathBuf};

use anyhow::{Context, bail, ensure};
use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use crate::atomic::PendingDir;
use crate::kernels::AdamW;
use crate::model::weights::{load_weights, save_weights, stored_params};
use crate::model::{Agent, Config, Groot, WordPieces};
pub use held_out::HeldOut;

/// The run's config.
pub const CONFIG_FILE: &str = "config.toml";
/// The run's per-step metrics, one JSON object per line.
pub const METRICS_FILE: &str = "metrics.jsonl";
/// The latest checkpoint's directory inside a run.
pub const CHECKPOINT_DIR: &str = "checkpoint";
/// Weights inside a checkpoint.
pub const WEIGHTS_FILE: &str = "model.safetensors";
/// Optimiser state inside a checkpoint.
pub const OPTIMIZER_FILE: &str = "optimizer.safetensors";
/// Step counter inside a checkpoint.
pub const STATE_FILE: &str = "state.json";
/// The run's tokenizer (the bundled WordPiece vocabulary, copied).
pub const TOKENIZER_FILE: &str = "tokenizer.json";
/// The episodes of its dataset the run holds out ([`HeldOut`]).
pub const HELD_OUT_FILE: &str = "validation.json";
/// Held-out (and training-probe) scores every `val_every` steps, one JSON object per line.
pub const VALIDATION_LOG: &str = "validation.jsonl";
/// Which run's weights a run started from (`groot train --init`), and at which step.
pub const INIT_FILE: &str = "init.json";
/// An Atari run's games and the return statistics its labels were normalised by.
pub const GAMES_FILE: &str = "games.json";

/// The files a run may hold beside its config, tokenizer, metrics and checkpoint: only
/// runs with held-out validation have the first two, only runs started from another's
/// weights the third, only Atari runs the fourth.
pub const OPTIONAL_FILES: [&str; 4] = [HELD_OUT_FILE, VALIDATION_LOG, INIT_FILE, GAMES_FILE];

/// Where training stood when a checkpoint was written.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Optimiser steps taken.
    pub step: usize,
    /// Segments trained on.
    pub samples: u64,
    /// Seconds spent training, over all resumptions.
    pub seconds: f64,
}

/// What a run directory says about its model.
pub struct Run {
    /// The run directory.
    pub dir: PathBuf,
    /// Its model and training config.
    pub config: Config,
    /// Its tokenizer.
    pub tokenizer: WordPieces,
}

impl Run {
    /// Reads a run's config and tokenizer.
    pub fn open(dir: &Path) -> anyhow::Result<Self> {
        if !dir.is_dir() {
            bail!("{}: no such run directory", dir.display());
        }
        let config = Config::load(&dir.join(CONFIG_FILE))?;
        let tokenizer = WordPieces::load(&dir.join(TOKENIZER_FILE))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            config,
            tokenizer,
        })
    }

    /// The checkpoint directory, if one was written (also after a crash between the two
    /// renames that replace it).
    pub fn checkpoint(&self) -> Option<PathBuf> {
        let current = self.dir.join(CHECKPOINT_DIR);
        if current.join(STATE_FILE).is_file() {
            return Some(current);
        }
        let old = crate::atomic::aside(&current);
        old.join(STATE_FILE).is_file().then_some(old)
    }

    /// Removes the aside copy of an older checkpoint that a writer killed just after moving
    /// the new one in left behind (the current checkpoint being complete).
    pub fn clear_stale_checkpoint(&self) -> anyhow::Result<()> {
        let current = self.dir.join(CHECKPOINT_DIR);
        let old = crate::atomic::aside(&current);
        if current.join(STATE_FILE).is_file() && old.exists() {
            std::fs::remove_dir_all(&old)
                .with_context(|| format!("{}: cannot remove a stale copy", old.display()))?;
        }
        Ok(())
    }

    /// The checkpoint directory, or an error saying there is none.
    pub fn require_checkpoint(&self) -> anyhow::Result<PathBuf> {
        self.checkpoint()
            .ok_or_else(|| anyhow::anyhow!("{}: no checkpoint in this run", self.dir.display()))
    }

    /// A model with the latest checkpoint's weights, on `device`.
    pub fn load_model(&self, device: &Device) -> anyhow::Result<(Groot, TrainState)> {
        let ckpt = self.require_checkpoint()?;
        let vocab = self.tokenizer.vocab_size();
        let config = &self.config.model;
        config
            .check_size(vocab)
            .map_err(|e| anyhow::anyhow!("{}: {e}", self.dir.join(CONFIG_FILE).display()))?;
        let weights = ckpt.join(WEIGHTS_FILE);
        if weights.is_file() {
            // Before the model is built: the file must hold about as many numbers as it has.
            let stored = stored_params(&weights)?;
            let expected = config.param_estimate(vocab);
            ensure!(
                stored <= expected && 2 * stored >= expected,
                "{}: weights disagree with the config: they hold {stored} parameters, its model about {expected}",
                weights.display()
            );
        }
        let model = load_weights(Groot::init(config, vocab, device), &weights)?
            .with_prior_of(self.config.train.objective);
        Ok((model, read_state(&ckpt)?))
    }
}

impl Agent {
    /// Loads the latest checkpoint of a run, on the CPU.
    pub fn load(run: &Path) -> anyhow::Result<Self> {
        Self::load_on(run, &Device::flex())
    }

    /// Loads the latest checkpoint of a run onto `device`.
    pub fn load_on(run: &Path, device: &Device) -> anyhow::Result<Self> {
        let run = Run::open(run)?;
        let (model, _) = run.load_model(device)?;
        Ok(Self::new(
            model,
            run.config.model,
            run.tokenizer,
            device.clone(),
        ))
    }
}

/// Loads a checkpoint's optimiser state into `optimizer`.
pub fn load_optimizer(optimizer: &mut AdamW, ckpt: &Path) -> anyhow::Result<()> {
    let path = ckpt.join(OPTIMIZER_FILE);
    if !path.is_file() {
        bail!(
            "{}: missing optimiser state (an exported checkpoint cannot be resumed; start a new run from it with --init {})",
            path.display(),
            ckpt.parent().unwrap_or(ckpt).display()
        );
    }
    optimizer.load(&path)
}

/// Reads a checkpoint's `state.json`.
pub fn read_state(ckpt: &Path) -> anyhow::Result<TrainState> {
    let path = ckpt.join(STATE_FILE);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a training state", path.display()))
}

/// Writes a whole checkpoint into `run/checkpoint/`, replacing the previous one atomically.
pub fn write_checkpoint(
    run: &Path,
    model: &Groot,
    optimizer: Option<&AdamW>,
    state: &TrainState,
) -> anyhow::Result<()> {
    let pending = PendingDir::create(&run.join(CHECKPOINT_DIR), true, STATE_FILE, "checkpoint")?;
    save_weights(model, &pending.path().join(WEIGHTS_FILE), false)?;
    if let Some(optimizer) = optimizer {
        optimizer.save(&pending.path().join(OPTIMIZER_FILE))?;
    }
    pending.write_file(STATE_FILE, serde_json::to_string_pretty(state)?.as_bytes())?;
    pending.commit()
}

/// The lines of a metrics.jsonl logged before step `step` (the steps a checkpoint taken at
/// `step` has seen); lines that do not parse are dropped.
pub fn metrics_before(text: &str, step: usize) -> String {
    text.lines()
        .filter(|l| {
            serde_json::from_str::<serde_json::Value>(l)
                .ok()
                .and_then(|v| v["step"].as_u64())
                .is_some_and(|s| (s as usize) < step)
        })
        .map(|l| format!("{l}\n"))
        .collect()
}

/// Copies a run's latest checkpoint into a new run directory for sharing: config,
/// tokenizer, metrics and validation logs, the held-out list, an Atari run's games, and
/// weights (in f16 when `half`), without the optimiser state, so it loads and steps but does
/// not resume.
pub fn export(run: &Run, out: &Path, half: bool) -> anyhow::Result<TrainState> {
    let ckpt = run.require_checkpoint()?;
    let state = read_state(&ckpt)?;
    let (model, _) = run.load_model(&Device::flex())?;
    let same = |a: &Path, b: &Path| {
        a.canonicalize()
            .ok()
            .zip(b.canonicalize().ok())
            .is_some_and(|(a, b)| a == b)
    };
    anyhow::ensure!(
        !same(out, &run.dir),
        "{}: is the run being exported; export to another directory",
        out.display()
    );
    let pending = PendingDir::create(out, true, CONFIG_FILE, "run directory")?;
    for name in [CONFIG_FILE, TOKENIZER_FILE, METRICS_FILE] {
        let from = run.dir.join(name);
        let mut bytes =
            std::fs::read(&from).with_context(|| format!("{}: cannot read", from.display()))?;
        if name == METRICS_FILE {
            bytes = metrics_before(&String::from_utf8_lossy(&bytes), state.step).into_bytes();
        }
        pending.write_file(name, &bytes)?;
    }
    for name in OPTIONAL_FILES {
        let from = run.dir.join(name);
        if let Ok(bytes) = std::fs::read(&from) {
            let text = String::from_utf8_lossy(&bytes);
            let kept = if name == VALIDATION_LOG {
                metrics_before(&text, state.step)
            } else {
                text.into_owned()
            };
            pending.write_file(name, kept.as_bytes())?;
        }
    }
    let inner = pending.path().join(CHECKPOINT_DIR);
    std::fs::create_dir(&inner).with_context(|| format!("{}: cannot create", inner.display()))?;
    save_weights(&model, &inner.join(WEIGHTS_FILE), half)?;
    std::fs::write(
        inner.join(STATE_FILE),
        serde_json::to_string_pretty(&state)?,
    )
    .with_context(|| format!("{}: cannot write", inner.display()))?;
    pending.commit()?;
    Ok(state)
}
