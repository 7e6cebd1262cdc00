//! `groot spectrum`: where a checkpoint sits between mechanical imitation and posterior
//! collapse, per dataset segment, on episodes it never trained on unless asked otherwise,
//! with the baselines that say whether the latent carries anything: BC under the prior's
//! mean, under a shuffled z, and under the sentence's mean.

use std::path::{Path, PathBuf};

use clap::{Args, ValueEnum};
use groot_core::data::Dataset;
use groot_core::data::atari::{AtariDataset, is_atari};
use groot_core::model::Objective;
use groot_core::run::HeldOut;
use groot_core::run::Run;
use groot_core::train::spectrum::{Coverage, SegmentPoint, SpectrumSummary, by_group, spectrum};
use groot_core::train::{AtariCorpus, Corpus, Demonstrations};

/// A run and the episodes it is measured on: `groot spectrum` and `groot embed` share these.
#[derive(Args, Debug)]
pub struct ScoredEpisodes {
    /// Run directory (from `groot train`).
    #[arg(long)]
    pub ckpt: PathBuf,
    /// Dataset whose episodes are used (default: the run's own, from its validation.json).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Which episodes of the run's own dataset: those it held out, those it trained on, or
    /// all. Another dataset than the run's is used whole.
    #[arg(long, value_enum, default_value_t = Split::HeldOut)]
    pub split: Split,
    /// Episodes to use at most.
    #[arg(long, default_value_t = 200)]
    pub episodes: usize,
}

#[derive(Args, Debug)]
pub struct SpectrumArgs {
    #[command(flatten)]
    scored: ScoredEpisodes,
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
    let run = Run::open(&args.scored.ckpt).map_err(|e| anyhow::anyhow!("--ckpt: {e:#}"))?;
    let device = burn::tensor::Device::flex();
    let (model, state) = run.load_model(&device)?;
    let (data, held) = scored_dataset(&args.scored.ckpt, args.scored.data.as_deref())?;
    let scored = load_scored(
        &run,
        &data,
        held.as_ref(),
        args.scored.split,
        args.scored.episodes,
    )?;
    let corpus = scored.corpus.as_ref();
    let all: Vec<usize> = (0..corpus.episodes()).collect();
    let len = run.config.train.segment;
    let points = spectrum(
        &model,
        &run.config.model,
        corpus,
        &all,
        len,
        Coverage::Whole,
        32,
        &device,
    );
    if args.json {
        for p in &points {
            let episode = scored.indices[p.episode]; // the dataset's index, not the corpus's
            println!(
                "{}",
                serde_json::to_string(&SegmentPoint {
                    episode,
                    ..p.clone()
                })?
            );
        }
        return Ok(());
    }
    println!(
        "{} at step {}: {} {len}-step segments covering {} {} of {}",
        args.scored.ckpt.display(),
        state.step,
        points.len(),
        scored.indices.len(),
        scored.what,
        data.display()
    );
    println!("{}", prior_line(run.config.train.objective));
    print_summary(&points, corpus, scored.label);
    Ok(())
}

/// Which prior the table's prior and KL columns read, as [`Groot::with_prior_of`] sets it.
///
/// [`Groot::with_prior_of`]: groot_core::model::Groot::with_prior_of
fn prior_line(objective: Objective) -> String {
    let name = serde_json::to_string(&objective).unwrap_or_default();
    let name = name.trim_matches('"');
    match objective.trains_prior() {
        true => "The prior is the learned first-frame prior e(z | o_1).".into(),
        false => {
            format!("The prior is N(0, I) (its mean z = 0): objective {name} trains no e(z | o_1).")
        }
    }
}

/// The episodes a spectrum scores, in memory.
struct Scored {
    corpus: Box<dyn Demonstrations>,
    /// The dataset's index of each corpus episode.
    indices: Vec<usize>,
    /// What they are, in words.
    what: &'static str,
    /// What the label is: a sentence, or an Atari return.
    label: &'static str,
}

/// Loads at most `most` of the episodes of `data` that `split` chooses, tabletop or Atari,
/// with the run's label fraction.
fn load_scored(
    run: &Run,
    data: &Path,
    held: Option<&HeldOut>,
    split: Split,
    most: usize,
) -> anyhow::Result<Scored> {
    let fraction = run.config.train.label_fraction;
    let chosen = |len: usize| -> anyhow::Result<(Vec<usize>, &'static str)> {
        let (mut indices, what) = choose_episodes(held, data, split, len);
        anyhow::ensure!(
            !indices.is_empty(),
            "{}: no {what} to score",
            data.display()
        );
        indices.truncate(most);
        Ok((indices, what))
    };
    if is_atari(data) {
        let mut dataset = AtariDataset::open(data).map_err(|e| anyhow::anyhow!("--data: {e:#}"))?;
        if let Some(f) = fraction {
            dataset = dataset.with_label_fraction(f)?;
        }
        let (indices, what) = chosen(dataset.len())?;
        let corpus = AtariCorpus::load_episodes(&dataset, &run.config.model, &indices)?;
        let corpus = Box::new(corpus);
        return Ok(Scored {
            corpus,
            indices,
            what,
            label: "return",
        });
    }
    let mut dataset = Dataset::open(data).map_err(|e| anyhow::anyhow!("--data: {e:#}"))?;
    if let Some(f) = fraction {
        dataset = dataset.with_label_fraction(f)?;
    }
    let (indices, what) = chosen(dataset.len())?;
    let corpus = Corpus::load_episodes(&dataset, &run.tokenizer, &run.config.model, &indices)?;
    let corpus = Box::new(corpus);
    Ok(Scored {
        corpus,
        indices,
        what,
        label: "sentence",
    })
}

/// The labeled / unlabeled / all table, then one row per group (an Atari game) when the
/// corpus has groups; `label` names the label (sentence or return). The points' episodes are
/// the corpus's indices.
pub fn print_summary(points: &[SegmentPoint], corpus: &dyn Demonstrations, label: &str) {
    println!(
        "BC in nats per action under z = the posterior's mean, the prior's mean (no instruction),"
    );
    println!("another episode's posterior mean (shuffled), the episode's own {label}'s mean, and");
    println!("another episode's {label}'s mean; on Atari also the actions' own frequencies (what");
    println!("a policy that reads nothing reaches).");
    println!(
        "{:<15} {:>6} {:>9} {:>7} {:>9} {:>9} {:>9} {:>8} {:>8} {:>8} {:>9} {:>7}",
        "segments",
        "count",
        "posterior",
        "prior",
        "shuffled",
        label,
        "shuffled",
        "actions",
        "BC t=0",
        "KL",
        "KL(w||o)",
        "R"
    );
    let mut rows: Vec<(&str, Vec<&SegmentPoint>)> = vec![
        ("labeled", points.iter().filter(|p| p.labeled).collect()),
        ("unlabeled", points.iter().filter(|p| !p.labeled).collect()),
        ("all", points.iter().collect()),
    ];
    rows.extend(by_group(points, corpus));
    for (name, kept) in rows.into_iter().filter(|(_, kept)| !kept.is_empty()) {
        print_row(name, &SpectrumSummary::scored(&kept, corpus));
    }
    let s = SpectrumSummary::of(points);
    println!(
        "BC gain of the posterior: {:.3} nats per action over the prior, {:.3} over a shuffled z",
        s.bc_prior - s.bc,
        s.bc_shuffled - s.bc
    );
    println!(
        "BC gain of the {label}: {:.3} nats per action over the prior, {:.3} over another {label}",
        s.bc_prior - s.bc_text,
        s.bc_text_shuffled - s.bc_text
    );
}

fn print_row(name: &str, s: &SpectrumSummary) {
    let actions = s.bc_frequencies.map_or("—".into(), |b| format!("{b:.3}"));
    println!(
        "{name:<15} {:>6} {:>9.3} {:>7.3} {:>9.3} {:>9.3} {:>9.3} {actions:>8} {:>8.3} {:>8.2} {:>9.2} {:>7.4}",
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
