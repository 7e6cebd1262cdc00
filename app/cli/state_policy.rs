//! `groot state-policy`: the state-input baseline that splits the agent's gap to the oracle
//! into perception and policy. A policy reading the true effector and block positions, the
//! moved block and its goal is trained by behaviour cloning on the dataset's training
//! episodes (the held-out split of every `groot train` run on it is held out here too), then
//! rolled out on the layouts `groot eval` uses.

use std::path::PathBuf;

use clap::Args;
use groot_core::baseline::{
    StatePolicyOptions, StateSteps, evaluate_state_policy, frequency_bc, train_state_policy,
};
use groot_core::data::Dataset;
use groot_core::env::tabletop::TabletopConfig;
use groot_core::env::tabletop::tasks::Family;
use groot_core::eval::{FamilyResult, Score, Summary, overall, overall_named};
use groot_core::model::Config;
use groot_core::model::action::Bins;
use groot_core::run::HeldOut;

use super::eval::summary_json;
use crate::progress;

#[derive(Args, Debug)]
pub struct StatePolicyArgs {
    /// Dataset directory (from `groot gen tabletop`).
    #[arg(long)]
    data: PathBuf,
    /// Earlier steps the policy reads besides the current one, comma-separated for one
    /// policy each.
    #[arg(long, value_delimiter = ',', default_value = "0,3")]
    history: Vec<usize>,
    /// The config whose action bins and [train] schedule (lr, warm-up, cosine, weight decay,
    /// clip, seed, held-out episodes) the policy trains with: GROOT-2's own.
    #[arg(long, default_value = "cpu")]
    config: String,
    /// Optimiser steps.
    #[arg(long, default_value_t = 12_000)]
    steps: usize,
    /// State-action pairs per batch (default: the config's batch x segment, the BC targets
    /// of one GROOT-2 batch).
    #[arg(long)]
    batch: Option<usize>,
    /// Width of each hidden layer.
    #[arg(long, default_value_t = 256)]
    width: usize,
    /// Hidden layers.
    #[arg(long, default_value_t = 3)]
    depth: usize,
    /// Train on at most this many of the training episodes (default: all).
    #[arg(long)]
    train_episodes: Option<usize>,
    /// Evaluation episodes per family and seed.
    #[arg(long, default_value_t = 50)]
    episodes: usize,
    /// Seeds of the evaluation layouts, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "0,1,2")]
    seeds: Vec<u64>,
    /// Print one JSON object instead of tables: `frequency_bc` (the held-out BC of the
    /// actions' own frequencies), then per history its held-out BC curve and success.
    #[arg(long)]
    json: bool,
}

pub fn run(args: StatePolicyArgs) -> anyhow::Result<()> {
    let config = Config::resolve(&args.config, &[])?;
    anyhow::ensure!(args.steps > 0, "--steps must be positive");
    let dataset = Dataset::open(&args.data).map_err(|e| anyhow::anyhow!("--data: {e:#}"))?;
    let split = HeldOut::draw(&dataset, config.train.val_episodes);
    let mut training = split.training.clone();
    if let Some(n) = args.train_episodes {
        training.truncate(n);
    }
    let bins = Bins::of(&config.model);
    eprintln!(
        "reading {} training and {} held-out episodes of {}",
        training.len(),
        split.validation.len(),
        args.data.display()
    );
    let train_steps = StateSteps::load(&dataset, &training, bins)?;
    let held_steps = StateSteps::load(&dataset, &split.validation, bins)?;
    let tabletop = TabletopConfig {
        block_set: dataset.manifest().block_set,
        ..TabletopConfig::default()
    };
    let device = burn::tensor::Device::flex();
    let frequencies = frequency_bc(&train_steps, &held_steps, bins.count);
    let mut out = serde_json::Map::new();
    out.insert("frequency_bc".into(), frequencies.into());
    for &history in &args.history {
        let options = StatePolicyOptions {
            history,
            width: args.width,
            depth: args.depth,
            steps: args.steps,
            batch: args
                .batch
                .unwrap_or(config.train.batch * config.train.segment),
            val_every: config.train.val_every,
        };
        let bar = progress::bar(args.steps, "steps");
        let (policy, curve) = train_state_policy(
            &train_steps,
            &held_steps,
            &options,
            &config.model,
            &config.train,
            &device,
            |_, bc| {
                bar.inc(1);
                bar.set_message(format!("bc/step {bc:.3}"));
            },
        )?;
        bar.finish_and_clear();
        let per_seed = args
            .seeds
            .iter()
            .map(|&seed| {
                evaluate_state_policy(
                    &policy,
                    history,
                    bins,
                    &tabletop,
                    &Family::ALL,
                    args.episodes,
                    seed,
                    &device,
                )
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        let held_out = curve.last().expect("at least one step").bc;
        if !args.json {
            print_result(history, held_out, frequencies, &per_seed);
        }
        out.insert(
            format!("history_{history}"),
            serde_json::json!({
                "history": history,
                "held_out_bc": held_out,
                "curve": curve,
                "state": column_json(&per_seed),
            }),
        );
    }
    if args.json {
        println!("{}", serde_json::Value::Object(out));
    }
    Ok(())
}

/// Success per family and overall, and the named-block rate, over the seeds: the cells of
/// `groot eval --json`.
fn column_json(per_seed: &[Vec<FamilyResult>]) -> serde_json::Value {
    let by_family = |pick: fn(&FamilyResult) -> Score| -> Vec<(Family, Summary)> {
        (0..per_seed[0].len())
            .map(|i| {
                let scores: Vec<Score> = per_seed.iter().map(|s| pick(&s[i])).collect();
                (per_seed[0][i].family, Summary::of(&scores))
            })
            .collect()
    };
    let overall_of = |f: fn(&[FamilyResult]) -> Score| {
        Summary::of(&per_seed.iter().map(|s| f(s)).collect::<Vec<_>>())
    };
    summary_json(
        &by_family(|r| r.score),
        &overall_of(overall),
        &by_family(|r| r.named),
        &overall_of(overall_named),
    )
}

fn print_result(history: usize, held_out: f32, frequencies: f32, per_seed: &[Vec<FamilyResult>]) {
    println!(
        "state policy, history {history}: held-out BC per step {held_out:.3} (the actions' own frequencies: {frequencies:.3})"
    );
    let families = Family::ALL.len();
    for i in 0..families {
        let scores: Vec<Score> = per_seed.iter().map(|s| s[i].score).collect();
        let s = Summary::of(&scores);
        println!(
            "  {:<34} {:5.1}% ± {:.1}",
            per_seed[0][i].family.name(),
            100.0 * s.mean,
            100.0 * s.standard_error
        );
    }
    let all = Summary::of(&per_seed.iter().map(|s| overall(s)).collect::<Vec<_>>());
    println!(
        "  {:<34} {:5.1}% ± {:.1}",
        "overall",
        100.0 * all.mean,
        100.0 * all.standard_error
    );
}
