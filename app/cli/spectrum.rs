//! `groot spectrum`: where a checkpoint sits between mechanical imitation and posterior
//! collapse, per dataset segment, on episodes it never trained on unless asked otherwise,
//! with the baselines that say whether the latent carries anything: BC under the prior's
//! mean, under a shuffled z, and under the sentence's mean.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use groot_core::data::Dataset;
use groot_core::latent::{Coverage, SegmentPoint, SpectrumSummary, spectrum};
use groot_core::model::checkpoint::Run;
use groot_core::train::{Corpus, HeldOut};

#[derive(Args, Debug)]
pub struct SpectrumArgs {
    /// Run directory (from `groot train`).
    #[arg(long)]
    ckpt: PathBuf,
    /// Dataset directory whose segments are scored (default: the run's training dataset,
    /// from its validation.json).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Which episodes of the run's own dataset: those it held out, those it trained on, or
    /// all. Another dataset than the run's is scored whole.
    #[arg(long, value_enum, default_value_t = Split::HeldOut)]
    split: Split,
    /// Episodes to score at most (each contributes every step, in training's segment length).
    #[arg(long, default_value_t = 200)]
    episodes: usize,
    /// Print every segment as JSON lines instead of a summary.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Split {
    HeldOut,
    Training,
    All,
}

/// The dataset a run is scored on: `--data`, or the one its validation.json names.
pub fn scored_dataset(
    run: &Path,
    data: Option<&Path>,
) -> anyhow::Result<(PathBuf, Option<HeldOut>)> {
    let held = HeldOut::read(run)?;
    let dir = match (data, &held) {
        (Some(d), _) => d.to_path_buf(),
        (None, Some(h)) => PathBuf::from(&h.dataset),
        (None, None) => anyhow::bail!(
            "--data: {} has no validation.json (trained before held-out validation), so name the dataset",
            run.display()
        ),
    };
    Ok((dir, held))
}

/// The episodes of `dir` (of `len`) to score under `split`, and what they are, in words.
pub fn choose_episodes(
    held: Option<&HeldOut>,
    dir: &Path,
    split: Split,
    len: usize,
) -> (Vec<usize>, &'static str) {
    let all = (0..len).collect();
    let Some(held) = held else {
        return (
            all,
            "episodes (the run records no held-out ones: they may include training episodes)",
        );
    };
    if !same_dir(Path::new(&held.dataset), dir) {
        return (all, "episodes of another dataset than the run's");
    }
    match split {
        Split::HeldOut => (
            held.validation.clone(),
            "held-out episodes (never trained on)",
        ),
        Split::Training => (
            (0..len)
                .filter(|i| held.validation.binary_search(i).is_err())
                .collect(),
            "training episodes",
        ),
        Split::All => (all, "episodes, held-out and training"),
    }
}

fn same_dir(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    }
}

pub fn run(args: SpectrumArgs) -> anyhow::Result<()> {
    let run = Run::open(&args.ckpt).map_err(|e| anyhow::anyhow!("--ckpt: {e:#}"))?;
    let device = burn::tensor::Device::flex();
    let (model, state) = run.load_model(&device)?;
    let (data, held) = scored_dataset(&args.ckpt, args.data.as_deref())?;
    let dataset = Dataset::open(&data).map_err(|e| anyhow::anyhow!("--data: {e:#}"))?;
    let dataset = match run.config.train.label_fraction {
        Some(f) => dataset.with_label_fraction(f)?,
        None => dataset,
    };
    let (mut indices, what) = choose_episodes(held.as_ref(), &data, args.split, dataset.len());
    anyhow::ensure!(
        !indices.is_empty(),
        "{}: no {what} to score",
        data.display()
    );
    indices.truncate(args.episodes);
    let corpus = Corpus::load_episodes(&dataset, &run.tokenizer, &run.config.model, &indices)?;
    let all: Vec<usize> = (0..corpus.len()).collect();
    let len = run.config.train.segment;
    let mut points = spectrum(
        &model,
        &run.config.model,
        &corpus,
        &all,
        len,
        Coverage::Whole,
        32,
        &device,
    );
    for p in &mut points {
        p.episode = indices[p.episode]; // the dataset's index, not the corpus's
    }
    if args.json {
        for p in &points {
            println!("{}", serde_json::to_string(p)?);
        }
        return Ok(());
    }
    println!(
        "{} at step {}: {} {len}-step segments covering {} {what} of {}",
        args.ckpt.display(),
        state.step,
        points.len(),
        indices.len(),
        data.display()
    );
    print_summary(&points);
    Ok(())
}

/// The labeled / unlabeled / all table.
pub fn print_summary(points: &[SegmentPoint]) {
    println!(
        "BC in nats per action under z = the posterior's mean, the prior's mean (no instruction),"
    );
    println!("another episode's posterior mean (shuffled), the episode's own sentence's mean, and");
    println!("another episode's sentence's mean.");
    println!(
        "{:<10} {:>6} {:>9} {:>7} {:>9} {:>9} {:>9} {:>8} {:>8} {:>9} {:>7}",
        "segments",
        "count",
        "posterior",
        "prior",
        "shuffled",
        "sentence",
        "shuf.sent",
        "BC t=0",
        "KL",
        "KL(w||o)",
        "R"
    );
    let rows: [(&str, fn(&SegmentPoint) -> bool); 3] = [
        ("labeled", |p| p.labeled),
        ("unlabeled", |p| !p.labeled),
        ("all", |_| true),
    ];
    for (name, keep) in rows {
        let s = SpectrumSummary::of(points.iter().filter(|p| keep(p)));
        if s.segments == 0 {
            continue;
        }
        println!(
            "{name:<10} {:>6} {:>9.3} {:>7.3} {:>9.3} {:>9.3} {:>9.3} {:>8.3} {:>8.2} {:>9.2} {:>7.4}",
            s.segments,
            s.bc,
            s.bc_prior,
            s.bc_shuffled,
            s.bc_text,
            s.bc_text_shuffled,
            s.bc_first,
            s.kl,
            s.kl_text,
            s.r
        );
    }
    let s = SpectrumSummary::of(points);
    println!(
        "BC gain of the posterior: {:.3} nats per action over the prior, {:.3} over a shuffled z",
        s.bc_prior - s.bc,
        s.bc_shuffled - s.bc
    );
    println!(
        "BC gain of the sentence: {:.3} nats per action over the prior, {:.3} over another sentence",
        s.bc_prior - s.bc_text,
        s.bc_text_shuffled - s.bc_text
    );
}
