//! `groot oracle`: the scripted demonstrator's success per family.

use super::table::TableArgs;
use crate::progress;
use clap::Args;
use groot_core::env::tabletop::TabletopConfig;
use groot_core::env::tabletop::oracle;

#[derive(Args, Debug)]
pub struct OracleArgs {
    /// Episodes per family.
    #[arg(long, default_value_t = 50)]
    episodes: usize,
    /// Seeds the layouts, tasks and oracle noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    table: TableArgs,
    /// Print one JSON object, family name to success rate in [0, 1].
    #[arg(long)]
    json: bool,
}

pub fn run(args: OracleArgs) -> anyhow::Result<()> {
    let families = args.table.families()?;
    let config = args.table.oracle()?;
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    let tabletop = TabletopConfig {
        block_set: args.table.block_set(),
        ..TabletopConfig::default()
    };
    let bar = progress::bar(families.len() * args.episodes, "episodes");
    let scores = oracle::evaluate(
        &tabletop,
        config,
        &families,
        args.episodes,
        args.seed,
        &|| bar.inc(1),
    )?;
    bar.finish_and_clear();
    if args.json {
        let object: serde_json::Map<String, serde_json::Value> = scores
            .iter()
            .map(|s| (s.family.name().to_string(), serde_json::json!(s.rate())))
            .collect();
        println!("{}", serde_json::Value::Object(object));
        return Ok(());
    }
    println!(
        "{:<34} {:>9} {:>8} {:>11}",
        "family", "success", "rate", "mean steps"
    );
    for s in &scores {
        let count = format!("{}/{}", s.successes, s.episodes);
        println!(
            "{:<34} {:>9} {:>7.1}% {:>11.1}",
            s.family.name(),
            count,
            100.0 * s.rate(),
            s.mean_steps
        );
    }
    let (wins, total): (usize, usize) = scores
        .iter()
        .map(|s| (s.successes, s.episodes))
        .fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    println!(
        "{:<34} {:>9} {:>7.1}%",
        "overall",
        format!("{wins}/{total}"),
        100.0 * wins as f64 / total as f64
    );
    Ok(())
}
