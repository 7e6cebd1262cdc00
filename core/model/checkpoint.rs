//! Runs and checkpoints on disk (DESIGN §5).
//!
//! A run directory holds `config.toml`, `tokenizer.json`, `metrics.jsonl` and `checkpoint/`:
//! `model.safetensors` (readable from Python), `optimizer.safetensors` (the AdamW state,
//! absent in exported checkpoints) and `state.json` (the step it was taken at). `checkpoint/` is
//! replaced as a whole: written under a hidden name, then renamed into place.

use std::path::{Path, PathBuf};

use anyhow::{Context, bail, ensure};
use burn::module::{Module, ModuleMapper, Param, ParamId};
use burn::store::{FloatCastAdapter, ModuleSnapshot, SafetensorsStore};
use burn::tensor::{DType, Device, Tensor};
use serde::{Deserialize, Serialize};

use super::Groot;
use super::config::{Config, one_line};
use super::text::{TOKENIZER_FILE, WordPieces};
use crate::data::write::PendingDir;
use crate::train::AdamW;
use crate::train::validate::{HELD_OUT_FILE, VALIDATION_LOG};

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
/// What burn's AdamW wrote before groot had its own (issue 10).
const BURN_OPTIMIZER_FILE: &str = "optimizer.bpk";
/// Step counter inside a checkpoint.
pub const STATE_FILE: &str = "state.json";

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
        let old = crate::data::write::aside(&current);
        old.join(STATE_FILE).is_file().then_some(old)
    }

    /// Removes the aside copy of an older checkpoint that a writer killed just after moving
    /// the new one in left behind (the current checkpoint being complete).
    pub fn clear_stale_checkpoint(&self) -> anyhow::Result<()> {
        let current = self.dir.join(CHECKPOINT_DIR);
        let old = crate::data::write::aside(&current);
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

impl Groot {
    /// A new model whose parameter ids are derived from their paths, so that optimiser
    /// state (keyed by id) matches the same parameter in another process.
    pub fn init(config: &super::ModelConfig, vocab: usize, device: &Device) -> Self {
        Groot::new(config, vocab, device).map(&mut StableIds::default())
    }
}

/// Loads a checkpoint's optimiser state into `optimizer`.
pub fn load_optimizer(optimizer: &mut AdamW, ckpt: &Path) -> anyhow::Result<()> {
    let path = ckpt.join(OPTIMIZER_FILE);
    if !path.is_file() && ckpt.join(BURN_OPTIMIZER_FILE).is_file() {
        bail!(
            "{}: burn's AdamW state, from before groot had its own optimiser; it cannot be resumed (start a new run with --init {})",
            ckpt.join(BURN_OPTIMIZER_FILE).display(),
            ckpt.parent().unwrap_or(ckpt).display()
        );
    }
    if !path.is_file() {
        bail!(
            "{}: missing optimiser state (an exported checkpoint cannot be resumed)",
            path.display()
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

/// Writes the weights as safetensors, in f16 when `half`.
pub fn save_weights(model: &Groot, path: &Path, half: bool) -> anyhow::Result<()> {
    let mut store = SafetensorsStore::from_file(path).metadata("format", "groot-weights");
    if half {
        store = store.with_to_adapter(FloatCastAdapter::to(DType::F16));
    }
    model
        .save_into(&mut store)
        .map_err(|e| anyhow::anyhow!("{}: cannot write weights: {e}", path.display()))
}

/// The most bytes a safetensors header may take.
const MAX_HEADER: u64 = 16 << 20;

/// The number of values a safetensors file holds, from its header alone.
pub fn stored_params(path: &Path) -> anyhow::Result<u128> {
    use std::io::Read;
    let unreadable = |why: &str| anyhow::anyhow!("{}: unreadable weights: {why}", path.display());
    let mut file =
        std::fs::File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    let size = file.metadata()?.len();
    let mut len = [0u8; 8];
    file.read_exact(&mut len)
        .map_err(|_| unreadable("shorter than its header"))?;
    let len = u64::from_le_bytes(len);
    if len > MAX_HEADER || len + 8 > size {
        return Err(unreadable(&format!("a header of {len} bytes")));
    }
    let mut header = vec![0u8; len as usize];
    file.read_exact(&mut header)
        .map_err(|_| unreadable("truncated header"))?;
    let header: serde_json::Value =
        serde_json::from_slice(&header).map_err(|_| unreadable("malformed header"))?;
    let tensors = header
        .as_object()
        .ok_or_else(|| unreadable("malformed header"))?;
    let mut total: u128 = 0;
    for (name, tensor) in tensors.iter().filter(|(k, _)| *k != "__metadata__") {
        let shape = tensor["shape"]
            .as_array()
            .ok_or_else(|| unreadable(&format!("tensor {name} has no shape")))?;
        let mut count: u128 = 1;
        for dim in shape {
            let dim = dim
                .as_u64()
                .ok_or_else(|| unreadable(&format!("tensor {name} has a bad shape")))?;
            count = count.saturating_mul(u128::from(dim));
        }
        total = total.saturating_add(count);
    }
    Ok(total)
}

/// Loads safetensors weights into `model`, failing on any tensor that is missing, extra or
/// of the wrong shape (a config that disagrees with the weights).
pub fn load_weights(mut model: Groot, path: &Path) -> anyhow::Result<Groot> {
    if !path.is_file() {
        bail!("{}: missing weights file", path.display());
    }
    let mut store =
        SafetensorsStore::from_file(path).with_from_adapter(FloatCastAdapter::to(DType::F32));
    let result = model.load_from(&mut store).map_err(|e| {
        let message = e.to_string();
        match first_mismatch(&message) {
            Some(m) => anyhow::anyhow!("{}: weights disagree with the config: {m}", path.display()),
            None => anyhow::anyhow!(
                "{}: unreadable weights: {}",
                path.display(),
                one_line(&message)
            ),
        }
    })?;
    if let Some(e) = result.errors.first() {
        bail!(
            "{}: weights disagree with the config: {}",
            path.display(),
            one_line(&format!("{e:?}"))
        );
    }
    if let Some((name, _)) = result.missing.first() {
        bail!(
            "{}: weights disagree with the config: tensor {name} is missing",
            path.display()
        );
    }
    if let Some(name) = result.unused.first() {
        bail!(
            "{}: weights disagree with the config: unexpected tensor {name}",
            path.display()
        );
    }
    Ok(model)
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

/// Assigns each parameter an id hashed from its module path.
#[derive(Default)]
struct StableIds {
    path: Vec<String>,
}

impl ModuleMapper for StableIds {
    fn enter_module(&mut self, name: &str, _container_type: &str) {
        self.path.push(name.to_string());
    }

    fn exit_module(&mut self, _name: &str, _container_type: &str) {
        self.path.pop();
    }

    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (_, value, mapper) = param.consume();
        let id = crate::seed::mix(fnv1a(&self.path.join(".")));
        Param::from_mapped_value(ParamId::from(id), value, mapper)
    }
}

fn fnv1a(text: &str) -> u64 {
    text.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// "tensor P is [..] in the file, the config makes [..] (and N more)" from a store error.
fn first_mismatch(message: &str) -> Option<String> {
    let count = message.matches("ShapeMismatch").count();
    let at = message.find("ShapeMismatch")?;
    let rest = &message[at..];
    let path = rest.split('"').nth(1)?;
    let dims = |key: &str| -> Option<String> {
        let i = rest.find(key)?;
        let open = rest[i..].find('[')? + i;
        let close = rest[open..].find(']')? + open;
        Some(rest[open..=close].to_string())
    };
    let more = if count > 1 {
        format!(" (and {} more)", count - 1)
    } else {
        String::new()
    };
    Some(format!(
        "tensor {path} is {} in the file, the config makes {}{more}",
        dims("found")?,
        dims("expected")?
    ))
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
    // Runs trained before held-out validation have neither file; only runs started from
    // another run's weights have init.json; only Atari runs keep their games.
    let optional = [
        HELD_OUT_FILE,
        VALIDATION_LOG,
        crate::train::run::INIT_FILE,
        crate::train::atari::GAMES_FILE,
    ];
    for name in optional {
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
