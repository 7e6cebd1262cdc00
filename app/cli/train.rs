//! `groot train`: GROOT-2's weakly supervised training on a dataset.

use std::path::PathBuf;

use anyhow::bail;
use burn::tensor::Device;
use clap::{Args, ValueEnum};
use groot_core::data::split::check_fraction;
use groot_core::model::{Config, Objective};
use groot_core::train::{StepMetrics, TrainOptions, train};

use crate::progress;

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Dataset directory (from `groot gen`).
    #[arg(long)]
    data: PathBuf,
    /// Model and training config: a TOML file, or a bundled one by name (cpu, cpu_no_heads,
    /// tiny, paper, atari, ...: assets/configs). A file may start from another with
    /// `base = "cpu"` and give only the keys it changes.
    /// Required for a new run; a resumed run uses its own.
    #[arg(long)]
    config: Option<String>,
    /// Change one key of --config, SECTION.KEY=VALUE (e.g. model.goal_head=false,
    /// train.lr=5e-4); repeat for more.
    #[arg(long, value_name = "SECTION.KEY=VALUE")]
    set: Vec<String>,
    /// Run directory: config, tokenizer, checkpoint and metrics.jsonl go here.
    #[arg(long)]
    out: PathBuf,
    /// Train until this many optimiser steps have been taken in all.
    #[arg(long, default_value_t = 5000)]
    steps: usize,
    /// Continue the run in --out from its last checkpoint.
    #[arg(long)]
    resume: bool,
    /// Start a new run from this run's weights (e.g. assets/demo/run), with a fresh optimiser.
    #[arg(long, conflicts_with = "resume")]
    init: Option<PathBuf>,
    /// Redraw the label split at this fraction (default: the dataset's own).
    #[arg(long)]
    label_fraction: Option<f64>,
    /// Override the config's objective for a new run: full, no_l_lab, no_l_dem,
    /// self_supervised (labels ignored), language_only or unconditioned.
    #[arg(long)]
    objective: Option<String>,
    /// Where to train.
    #[arg(long, value_enum, default_value_t = Backend::Cpu)]
    backend: Backend,
}

/// burn backends this binary can train on.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum Backend {
    /// burn's flex backend on every core.
    Cpu,
    /// burn's wgpu backend on the default GPU (needs the `wgpu` cargo feature).
    Wgpu,
}

impl Backend {
    pub fn device(self) -> anyhow::Result<Device> {
        match self {
            Backend::Cpu => Ok(Device::flex()),
            #[cfg(feature = "wgpu")]
            Backend::Wgpu => Ok(Device::wgpu(Default::default())),
            #[cfg(not(feature = "wgpu"))]
            Backend::Wgpu => {
                bail!("--backend wgpu: this groot was built without the `wgpu` feature")
            }
        }
    }
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    if !args.set.is_empty() && args.config.is_none() {
        bail!("--set applies to a new run's --config; a resumed run keeps its own");
    }
    let mut config = (args.config.as_deref())
        .map(|c| Config::resolve(c, &args.set))
        .transpose()?;
    if let Some(f) = args.label_fraction {
        check_fraction(f).map_err(|e| anyhow::anyhow!("--label-fraction: {e}"))?;
        match config.as_mut() {
            Some(c) => c.train.label_fraction = Some(f),
            None => bail!("--label-fraction applies to a new run; a resumed run keeps its own"),
        }
    }
    if let Some(name) = &args.objective {
        let objective = parse_objective(name)?;
        match config.as_mut() {
            Some(c) => c.train.objective = objective,
            None => bail!("--objective applies to a new run; a resumed run keeps its own"),
        }
    }
    if !args.resume && config.is_none() {
        bail!(
            "--config is required for a new run (a file, or one of {})",
            groot_core::model::config_file::bundled_names()
        );
    }
    let options = TrainOptions {
        data: args.data,
        config,
        out: args.out.clone(),
        steps: args.steps,
        resume: args.resume,
        init: args.init,
        device: args.backend.device()?,
    };
    let bar = progress::bar(args.steps, "steps");
    let mut first = true;
    let state = train(&options, |m| {
        if first {
            bar.set_position(m.step as u64);
            first = false;
        }
        bar.inc(1);
        bar.set_message(summary(m));
    })?;
    bar.finish_and_clear();
    println!(
        "{}: {} steps, {} segments, {:.0} s of training; checkpoint in {}/checkpoint",
        args.out.display(),
        state.step,
        state.samples,
        state.seconds,
        args.out.display()
    );
    Ok(())
}

/// An objective by its config name.
fn parse_objective(name: &str) -> anyhow::Result<Objective> {
    serde_json::from_value(serde_json::Value::String(name.into())).map_err(|_| {
        anyhow::anyhow!(
            "--objective {name}: not one of full, no_l_lab, no_l_dem, self_supervised, language_only, unconditioned"
        )
    })
}

fn summary(m: &StepMetrics) -> String {
    let r = m.r.map_or(String::new(), |r| format!(" R {r:.2}"));
    format!(
        "loss {:.1} bc/step {:.3}{r} {:.1} seg/s",
        m.loss, m.bc_per_step, m.samples_per_s
    )
}
