//! Which block does a latent name? A nearest-class-mean probe (dimensions scaled by their
//! pooled within-class spread) from each latent's mean to the block the episode moves,
//! fitted on half of a run's held-out episodes and scored on the other half, for the
//! sentence's latent, the video posterior's and the prior's. Chance is about 1 in 8.
//!
//! `cargo run --release -p groot-core --example probe_block -- RUN DATASET [trained]`
//! (`trained`: the first 1,000 episodes the run trained on instead of its held-out ones)

use groot_core::data::Dataset;
use groot_core::env::tabletop::tasks::Objective;
use groot_core::model::Agent;
use groot_core::run::HeldOut;
use std::path::Path;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    anyhow::ensure!(
        args.len() == 2 || (args.len() == 3 && args[2] == "trained"),
        "usage: probe_block RUN DATASET [trained]"
    );
    let agent = Agent::load(Path::new(&args[0]))?;
    let dataset = Dataset::open(Path::new(&args[1]))?;
    let held = HeldOut::read(Path::new(&args[0]))?
        .ok_or_else(|| anyhow::anyhow!("{}: no validation.json", args[0]))?;
    let blocks = dataset.manifest().block_set.blocks();
    let (mut sentence, mut video, mut prior, mut labels) = (vec![], vec![], vec![], vec![]);
    let episodes: Vec<usize> = if args.len() == 3 {
        (0..dataset.len())
            .filter(|i| !held.validation.contains(i))
            .take(1000)
            .collect()
    } else {
        held.validation.clone()
    };
    let which = if args.len() == 3 {
        "trained-on"
    } else {
        "held-out"
    };
    for &index in &episodes {
        let episode = dataset.episode(index)?;
        let named = episode.record.task.moved_block();
        let Some(label) = blocks.iter().position(|b| *b == named) else {
            continue;
        };
        let frames: Vec<_> = (0..=episode.length()).map(|t| episode.frame(t)).collect();
        sentence.push(agent.encode_text(&episode.record.instruction)?.mu);
        video.push(agent.encode_video(&frames)?.mu);
        prior.push(agent.encode_prior(&frames[0])?.mu);
        labels.push(label);
    }
    let half = labels.len() / 2;
    println!(
        "{} {which} episodes ({half} to fit, {} to score), {} blocks",
        labels.len(),
        labels.len() - half,
        blocks.len()
    );
    let majority = majority_rate(&labels[..half], &labels[half..]);
    println!(
        "  always the commonest block of the fitting half: {:.1}%",
        100.0 * majority
    );
    for (name, latents) in [
        ("sentence", &sentence),
        ("video posterior", &video),
        ("prior", &prior),
    ] {
        let rate = probe(
            &latents[..half],
            &labels[..half],
            &latents[half..],
            &labels[half..],
            blocks.len(),
        );
        println!(
            "  {name:<16} {:.1}% of the scored episodes' blocks named correctly",
            100.0 * rate
        );
    }
    Ok(())
}

/// Accuracy of always guessing the fitting half's commonest label.
fn majority_rate(fit: &[usize], score: &[usize]) -> f64 {
    let mut counts = vec![0; fit.iter().max().map_or(0, |m| m + 1)];
    fit.iter().for_each(|&l| counts[l] += 1);
    let common = (0..counts.len()).max_by_key(|&c| counts[c]).unwrap_or(0);
    score.iter().filter(|&&l| l == common).count() as f64 / score.len().max(1) as f64
}

/// Nearest class mean after scaling each dimension by its pooled within-class std.
fn probe(
    fit: &[Vec<f32>],
    fit_labels: &[usize],
    score: &[Vec<f32>],
    labels: &[usize],
    classes: usize,
) -> f64 {
    let d = fit[0].len();
    let mut means = vec![vec![0f64; d]; classes];
    let mut counts = vec![0usize; classes];
    for (x, &l) in fit.iter().zip(fit_labels) {
        counts[l] += 1;
        for (m, v) in means[l].iter_mut().zip(x) {
            *m += *v as f64;
        }
    }
    for (m, &n) in means.iter_mut().zip(&counts) {
        m.iter_mut().for_each(|v| *v /= n.max(1) as f64);
    }
    let mut var = vec![1e-9f64; d];
    for (x, &l) in fit.iter().zip(fit_labels) {
        for k in 0..d {
            var[k] += (x[k] as f64 - means[l][k]).powi(2) / fit.len() as f64;
        }
    }
    let correct = score
        .iter()
        .zip(labels)
        .filter(|(x, l)| {
            let distance = |c: usize| -> f64 {
                (0..d)
                    .map(|k| (x[k] as f64 - means[c][k]).powi(2) / var[k])
                    .sum()
            };
            let best = (0..classes)
                .filter(|&c| counts[c] > 0)
                .min_by(|&a, &b| distance(a).total_cmp(&distance(b)));
            best == Some(**l)
        })
        .count();
    correct as f64 / score.len().max(1) as f64
}
