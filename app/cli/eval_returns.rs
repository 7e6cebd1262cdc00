//! `groot eval` on an Atari run: achieved normalised return against the one asked for, per
//! game, under return, video or no instructions, with Spearman's correlation per game.

use std::path::{Path, PathBuf};

use anyhow::{Context, ensure};
use groot_core::data::atari::{AtariDataset, GameRecord, one_cap};
use groot_core::env::atari::{Game, RomDir};
use groot_core::eval::atari::{ReturnEval, evaluate_returns};
use groot_core::eval::returns::{ReturnColumn, ReturnInstruction};
use groot_core::model::Agent;
use groot_core::run::GAMES_FILE;
use groot_core::train::atari::read_games;

use super::return_table::markdown;
use super::spectrum::scored_dataset;
use crate::progress;

/// What an Atari evaluation was asked for (from `groot eval`'s arguments).
pub struct ReturnArgs {
    pub ckpt: PathBuf,
    pub data: Option<PathBuf>,
    pub rom_dir: Option<PathBuf>,
    pub instructions: Vec<ReturnInstruction>,
    pub games: Option<String>,
    pub targets: Vec<f64>,
    pub rollouts: usize,
    pub max_steps: Option<usize>,
    pub seed: u64,
    pub greedy: bool,
    pub json: bool,
}

pub fn run(args: ReturnArgs) -> anyhow::Result<()> {
    ensure!(args.rollouts > 0, "--rollouts must be at least 1");
    ensure!(
        !args.targets.is_empty(),
        "--target needs at least one value"
    );
    let agent = Agent::load(&args.ckpt).map_err(|e| anyhow::anyhow!("--ckpt: {e:#}"))?;
    let kept = read_games(&args.ckpt)?;
    let (dir, held) = scored_dataset(&args.ckpt, args.data.as_deref())?;
    let video = args.instructions.contains(&ReturnInstruction::Video);
    // The run's own records normalise returns; the dataset is read when references are
    // needed, when it was named, or when the run keeps no records.
    let dataset = (video || args.data.is_some() || kept.is_none() || dir.exists())
        .then(|| AtariDataset::open(&dir).map_err(|e| anyhow::anyhow!("--data: {e:#}")))
        .transpose()?;
    let (records, cap, source) = match (&kept, &dataset) {
        (Some(k), _) => (
            k.games.clone(),
            k.max_steps,
            format!("{}'s {GAMES_FILE}", args.ckpt.display()),
        ),
        (None, Some(d)) => (
            d.manifest().games.clone(),
            d.manifest().max_steps,
            dir.display().to_string(),
        ),
        (None, None) => unreachable!("the dataset is opened when the run keeps no records"),
    };
    // A --max-steps given caps every game, those with a cap of their own too.
    let records = match args.max_steps {
        Some(_) => one_cap(&records),
        None => records,
    };
    let held_out = dataset.as_ref().map(|d| held_out(d, &dir, held.as_ref()));
    let references = dataset.as_ref().zip(held_out.as_deref());
    let eval = ReturnEval {
        roms: RomDir::resolve(args.rom_dir.as_deref())?,
        games: games(&records, args.games.as_deref())?,
        targets: args.targets.clone(),
        rollouts: args.rollouts,
        max_steps: args.max_steps.unwrap_or(cap),
        seed: args.seed,
        greedy: args.greedy,
    };
    let mut columns = Vec::new();
    for &instruction in &args.instructions {
        // No instruction has no target: its rollouts are played once, not once per target.
        let targets = match instruction {
            ReturnInstruction::None => 1,
            _ => eval.targets.len(),
        };
        let total = eval.games.len() * targets * eval.rollouts;
        let bar = progress::bar(total, &format!("{} rollouts", instruction.name()));
        let games = evaluate_returns(&agent, &records, references, instruction, &eval, || {
            bar.inc(1)
        })
        .with_context(|| format!("{} instructions", instruction.name()))?;
        bar.finish_and_clear();
        columns.push(ReturnColumn { instruction, games });
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&columns)?);
    } else {
        print!("{}{}", header(&eval, &records, &source), markdown(&columns));
    }
    Ok(())
}

/// The episodes video references may come from: the run's held-out ones when `dir` is its
/// own dataset, every episode of any other dataset.
fn held_out(
    dataset: &AtariDataset,
    dir: &Path,
    held: Option<&groot_core::run::HeldOut>,
) -> Vec<usize> {
    match held {
        Some(h) if Path::new(&h.dataset) == dir => h.validation.clone(),
        _ => (0..dataset.len()).collect(),
    }
}

/// `--games` (comma-separated), or every game the run was trained on.
fn games(records: &[GameRecord], names: Option<&str>) -> anyhow::Result<Vec<Game>> {
    match names {
        None => Ok(records.iter().map(|g| g.game).collect()),
        Some(names) => names
            .split(',')
            .map(|n| Game::parse(n.trim()).map_err(|e| anyhow::anyhow!("--games: {e}")))
            .collect(),
    }
}

/// The rollouts' step caps in words: the common one, then each played game's own
/// (`1500, demon_attack 3000`).
fn caps(eval: &ReturnEval, records: &[GameRecord]) -> String {
    let own = records
        .iter()
        .filter(|r| eval.games.contains(&r.game))
        .filter_map(|r| r.max_steps.map(|n| format!(", {} {n}", r.game.name())));
    std::iter::once(eval.max_steps.to_string())
        .chain(own)
        .collect()
}

/// What the table's numbers are, in words.
fn header(eval: &ReturnEval, records: &[GameRecord], source: &str) -> String {
    format!(
        "{} rollouts per game and target (seed {}, at most {} steps, {}), achieved normalised return ± standard error; normalised by {}\n\n",
        eval.rollouts,
        eval.seed,
        caps(eval, records),
        if eval.greedy {
            "greedy actions"
        } else {
            "actions sampled from pi"
        },
        source
    )
}
