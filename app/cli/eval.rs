//! `groot eval`: a checkpoint's success per family under text or video instructions.

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use groot_core::env::tabletop::TabletopConfig;
use groot_core::eval::{self, FamilyResult, InstructionKind};
use groot_core::model::Agent;

use super::table::TableArgs;
use crate::progress;

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Run directory (from `groot train`) whose latest checkpoint is evaluated.
    #[arg(long)]
    ckpt: PathBuf,
    /// How the task is given: its generated sentence, or a reference video (an oracle
    /// demonstration of the same task from another layout).
    #[arg(long, value_enum, default_value_t = Instruction::Text)]
    instruction: Instruction,
    /// Episodes per family.
    #[arg(long, default_value_t = 50)]
    episodes: usize,
    /// Seeds the evaluation layouts (a stream disjoint from the training data's).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    table: TableArgs,
    /// Print one JSON object: family name to success rate, plus "overall".
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Instruction {
    Text,
    Video,
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.episodes > 0, "--episodes must be at least 1");
    let families = args.table.families()?;
    let agent = Agent::load(&args.ckpt).map_err(|e| anyhow::anyhow!("--ckpt: {e:#}"))?;
    let size = agent.config().image_size as u32;
    let tabletop = TabletopConfig {
        block_set: args.table.block_set(),
        width: size,
        height: size,
        ..TabletopConfig::default()
    };
    let kind = match args.instruction {
        Instruction::Text => InstructionKind::Text,
        Instruction::Video => InstructionKind::Video,
    };
    let bar = progress::bar(families.len() * args.episodes, "episodes");
    let results = eval::evaluate(
        &agent,
        &tabletop,
        kind,
        &families,
        args.episodes,
        args.seed,
        &|| bar.inc(1),
    )?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", json(&results));
    } else {
        print!("{}", markdown(&results, kind));
    }
    Ok(())
}

fn json(results: &[FamilyResult]) -> serde_json::Value {
    let mut object: serde_json::Map<String, serde_json::Value> = results
        .iter()
        .map(|r| {
            (
                r.family.name().to_string(),
                serde_json::json!(r.score.rate()),
            )
        })
        .collect();
    object.insert(
        "overall".into(),
        serde_json::json!(eval::overall(results).rate()),
    );
    serde_json::Value::Object(object)
}

/// A Markdown table: family, successes, rate ± standard error.
fn markdown(results: &[FamilyResult], kind: InstructionKind) -> String {
    let mut out = format!("| family ({kind:?} instructions) | success | rate |\n|---|---:|---:|\n");
    let overall = eval::overall(results);
    let rows = results
        .iter()
        .map(|r| (r.family.name(), r.score))
        .chain([("overall", overall)]);
    for (name, s) in rows {
        out += &format!(
            "| {name} | {}/{} | {:.1}% ± {:.1} |\n",
            s.successes,
            s.episodes,
            100.0 * s.rate(),
            100.0 * s.standard_error()
        );
    }
    out
}
