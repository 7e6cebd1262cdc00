//! `groot eval`: a checkpoint's success per family under text, video or no instructions,
//! over one or more seeds.

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use groot_core::env::tabletop::TabletopConfig;
use groot_core::env::tabletop::tasks::Family;
use groot_core::eval::{self, Column, Condition, InstructionKind, References, Summary};
use groot_core::model::Agent;
use groot_core::model::agent::Decoding;

use super::table::TableArgs;
use crate::progress;

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Run directory (from `groot train`) whose latest checkpoint is evaluated.
    #[arg(long)]
    ckpt: PathBuf,
    /// How the task is given, comma-separated for one column each: its generated sentence
    /// (text), a reference video of the same task in another layout (video), nothing (none:
    /// the prior on the first frame, the no-instruction baseline), or all three (all). On an
    /// Atari run: the desired normalised return (return), a held-out episode of about that
    /// return (video), or none. Default: text, or return on an Atari run.
    #[arg(long, value_enum, value_delimiter = ',')]
    instruction: Vec<Instruction>,
    /// Atari: desired normalised returns, comma-separated (default: -1,0,1).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
    target: Vec<f64>,
    /// Atari: rollouts per game and target (default: 20).
    #[arg(long)]
    rollouts: Option<usize>,
    /// Atari: step cap of every rollout (default: each game's episode cap in the run's
    /// games.json, else in its dataset).
    #[arg(long)]
    max_steps: Option<usize>,
    /// Atari: the dataset that holds the reference videos (default: the run's own, from its
    /// validation.json, whose held-out episodes are then the references; any other dataset
    /// lends every episode, e.g. new ones from another --seed), each levelled by the run's
    /// normalisation (games.json); it normalises returns only for a run that keeps none.
    #[arg(long)]
    data: Option<PathBuf>,
    /// Atari: games to play, comma-separated (default: every game of the dataset).
    #[arg(long)]
    games: Option<String>,
    /// Atari: the ROM folder (default: $GROOT_ROM_DIR, else ~/.cache/groot/roms).
    #[arg(long)]
    rom_dir: Option<PathBuf>,
    /// Atari: act on the most probable action instead of sampling pi.
    #[arg(long)]
    greedy: bool,
    /// Where video instructions' reference videos come from, comma-separated for one column
    /// each: a fresh layout per episode (random), or the five fixed layouts per family of
    /// assets/references/tabletop.json (curated).
    /// Default: random.
    #[arg(long, value_enum, value_delimiter = ',')]
    references: Vec<ReferencesArg>,
    /// Episodes per family and seed.
    /// Default: 50.
    #[arg(long)]
    episodes: Option<usize>,
    /// Seeds of the evaluation layouts (a stream disjoint from the training data's),
    /// comma-separated; with several, rates are averaged over seeds.
    #[arg(long, alias = "seed", value_delimiter = ',', default_value = "0")]
    seeds: Vec<u64>,
    /// Episodes stepped together by one batched policy forward (0: enough to batch and to keep
    /// every core busy, at most 64; 1: each alone). Results agree up to float rounding.
    #[arg(long)]
    lanes: Option<usize>,
    /// How an action is read off pi on each axis: the most probable bin (mode) or the
    /// expected bin centre (mean). Default: mode.
    #[arg(long, value_enum)]
    decode: Option<DecodeArg>,
    #[command(flatten)]
    table: TableArgs,
    /// Print one JSON object: condition, then family (and "overall"), to the mean rate, its
    /// standard error, and each seed's rate.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, ValueEnum)]
enum Instruction {
    Text,
    Video,
    None,
    All,
    Return,
}

#[derive(Clone, Copy, Debug, PartialEq, ValueEnum)]
enum DecodeArg {
    Mode,
    Mean,
}

#[derive(Clone, Copy, Debug, PartialEq, ValueEnum)]
enum ReferencesArg {
    Random,
    Curated,
}

impl EvalArgs {
    /// The first Atari-only flag given, if any (a tabletop run would ignore it).
    fn atari_only_flag(&self) -> Option<&'static str> {
        [
            (!self.target.is_empty(), "--target"),
            (self.rollouts.is_some(), "--rollouts"),
            (self.max_steps.is_some(), "--max-steps"),
            (self.data.is_some(), "--data"),
            (self.games.is_some(), "--games"),
            (self.rom_dir.is_some(), "--rom-dir"),
            (self.greedy, "--greedy"),
        ]
        .into_iter()
        .find_map(|(given, flag)| given.then_some(flag))
    }

    /// The first tabletop-only flag given, if any (an Atari run would ignore it).
    #[cfg(feature = "atari")]
    fn tabletop_only_flag(&self) -> Option<&'static str> {
        [
            (self.episodes.is_some(), "--episodes"),
            (self.lanes.is_some(), "--lanes"),
            (self.decode.is_some(), "--decode"),
            (!self.references.is_empty(), "--references"),
        ]
        .into_iter()
        .find_map(|(given, flag)| given.then_some(flag))
    }

    /// One condition per column: the kinds in the order given, video once per reference
    /// source.
    fn conditions(&self) -> Vec<Condition> {
        let kinds = self.instruction.iter().flat_map(|i| match i {
            Instruction::Text => vec![InstructionKind::Text],
            Instruction::Video => vec![InstructionKind::Video],
            Instruction::None => vec![InstructionKind::None],
            Instruction::All => InstructionKind::ALL.to_vec(),
            Instruction::Return => vec![],
        });
        let mut conditions: Vec<Condition> = Vec::new();
        for kind in kinds {
            let sources: Vec<References> = match kind {
                InstructionKind::Video => self
                    .references
                    .iter()
                    .map(|r| match r {
                        ReferencesArg::Random => References::Random,
                        ReferencesArg::Curated => References::Curated,
                    })
                    .collect(),
                _ => vec![References::Random],
            };
            for references in sources {
                let condition = Condition { kind, references };
                if !conditions.contains(&condition) {
                    conditions.push(condition);
                }
            }
        }
        conditions
    }
}

pub fn run(mut args: EvalArgs) -> anyhow::Result<()> {
    if groot_core::train::atari::is_atari_run(&args.ckpt) {
        return run_atari(args);
    }
    anyhow::ensure!(
        !args.instruction.contains(&Instruction::Return),
        "--instruction return: {} is not an Atari run",
        args.ckpt.display()
    );
    if let Some(flag) = args.atari_only_flag() {
        anyhow::bail!(
            "{flag} applies to Atari runs; {} is a tabletop run",
            args.ckpt.display()
        );
    }
    if args.instruction.is_empty() {
        args.instruction = vec![Instruction::Text];
    }
    if args.references.is_empty() {
        args.references = vec![ReferencesArg::Random];
    }
    let episodes = args.episodes.unwrap_or(50);
    anyhow::ensure!(episodes > 0, "--episodes must be at least 1");
    let families = args.table.families()?;
    let conditions = args.conditions();
    let decoding = match args.decode {
        Some(DecodeArg::Mean) => Decoding::Mean,
        Some(DecodeArg::Mode) | None => Decoding::Mode,
    };
    let agent = Agent::load(&args.ckpt).map_err(|e| anyhow::anyhow!("--ckpt: {e:#}"))?;
    let size = agent.config().image_size as u32;
    let tabletop = TabletopConfig {
        block_set: args.table.block_set(),
        width: size,
        height: size,
        ..TabletopConfig::default()
    };
    let total = conditions.len() * args.seeds.len() * families.len() * episodes;
    let bar = progress::bar(total, "episodes");
    let columns = conditions
        .iter()
        .map(|&condition| {
            let per_seed = args
                .seeds
                .iter()
                .map(|&seed| {
                    eval::evaluate(
                        &agent,
                        &tabletop,
                        condition,
                        &families,
                        episodes,
                        seed,
                        args.lanes.unwrap_or(0),
                        decoding,
                        &|| bar.inc(1),
                    )
                })
                .collect::<anyhow::Result<Vec<_>>>()
                .map_err(|e| anyhow::anyhow!("{} instructions: {e:#}", condition.name()))?;
            Ok(Column::of(condition, &per_seed))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    bar.finish_and_clear();
    if args.json {
        println!("{}", json(&columns));
    } else {
        print!("{}", markdown(&columns, episodes, &args.seeds));
    }
    Ok(())
}

#[cfg(feature = "atari")]
fn run_atari(args: EvalArgs) -> anyhow::Result<()> {
    use groot_core::eval::returns::ReturnInstruction;
    if let Some(flag) = args.tabletop_only_flag() {
        anyhow::bail!(
            "{flag} applies to tabletop runs; {} is an Atari run (it takes --rollouts, --target)",
            args.ckpt.display()
        );
    }
    let mut instructions = Vec::new();
    for i in &args.instruction {
        let kinds: &[ReturnInstruction] = match i {
            Instruction::Return => &[ReturnInstruction::Return],
            Instruction::Video => &[ReturnInstruction::Video],
            Instruction::None => &[ReturnInstruction::None],
            Instruction::All => &[
                ReturnInstruction::Return,
                ReturnInstruction::Video,
                ReturnInstruction::None,
            ],
            Instruction::Text => {
                anyhow::bail!("--instruction text: an Atari run follows returns, not sentences")
            }
        };
        instructions.extend(
            kinds
                .iter()
                .filter(|k| !instructions.contains(*k))
                .copied()
                .collect::<Vec<_>>(),
        );
    }
    if instructions.is_empty() {
        instructions.push(ReturnInstruction::Return);
    }
    super::eval_returns::run(super::eval_returns::ReturnArgs {
        ckpt: args.ckpt,
        data: args.data,
        rom_dir: args.rom_dir,
        instructions,
        games: args.games,
        targets: if args.target.is_empty() {
            vec![-1.0, 0.0, 1.0]
        } else {
            args.target
        },
        rollouts: args.rollouts.unwrap_or(20),
        max_steps: args.max_steps,
        seed: args.seeds.first().copied().unwrap_or(0),
        greedy: args.greedy,
        json: args.json,
    })
}

#[cfg(not(feature = "atari"))]
fn run_atari(args: EvalArgs) -> anyhow::Result<()> {
    anyhow::bail!(
        "--ckpt {}: an Atari run; this groot was built without the `atari` feature (ALE)",
        args.ckpt.display()
    )
}

fn json(columns: &[Column]) -> serde_json::Value {
    let object = columns
        .iter()
        .map(|c| {
            let cells = summary_json(&c.families, &c.overall, &c.named, &c.named_overall);
            (c.condition.name().to_string(), cells)
        })
        .collect();
    serde_json::Value::Object(object)
}

/// One column's cells: each family's and the overall rate, and the named-block rates under
/// `named_block`.
pub fn summary_json(
    families: &[(Family, Summary)],
    overall: &Summary,
    named: &[(Family, Summary)],
    named_overall: &Summary,
) -> serde_json::Value {
    let cell = |s: &Summary| {
        serde_json::json!({
            "mean": s.mean,
            "standard_error": s.standard_error,
            "rates": s.rates,
            "successes": s.successes,
            "episodes": s.episodes,
        })
    };
    let by_family = |rows: &[(Family, Summary)], total: &Summary| {
        let mut map: serde_json::Map<String, serde_json::Value> = rows
            .iter()
            .map(|(f, s)| (f.name().to_string(), cell(s)))
            .collect();
        map.insert("overall".into(), cell(total));
        map
    };
    let mut cells = by_family(families, overall);
    cells.insert("named_block".into(), by_family(named, named_overall).into());
    cells.into()
}

/// Two Markdown tables, success and then the named-block rate: a row per family and
/// overall, a column per condition, each cell the mean rate ± its standard error.
fn markdown(columns: &[Column], episodes: usize, seeds: &[u64]) -> String {
    let seeds_text: Vec<String> = seeds.iter().map(u64::to_string).collect();
    let (seed, spread) = if seeds.len() > 1 {
        ("seeds", "standard error across seeds")
    } else {
        ("seed", "binomial standard error")
    };
    let mut out = format!(
        "{episodes} episodes per family, {seed} {}; success rate ± {spread}\n\n",
        seeds_text.join(",")
    );
    out += &table(columns, |c| (&c.families, &c.overall));
    out +=
        "\nthe block moved most (by more than 2 cm) is the one the task names (chance 12.5%):\n\n";
    out += &table(columns, |c| (&c.named, &c.named_overall));
    out
}

type Rates<'a> = (&'a Vec<(Family, Summary)>, &'a Summary);

fn table(columns: &[Column], rates: impl Fn(&Column) -> Rates<'_>) -> String {
    let mut out = "| family |".to_string();
    for c in columns {
        out += &format!(" {} |", c.condition.name());
    }
    out += "\n|---|";
    out += &"---:|".repeat(columns.len());
    out += "\n";
    let rows = columns.first().map_or(0, |c| rates(c).0.len());
    for row in 0..=rows {
        let name = match columns.first().and_then(|c| rates(c).0.get(row)) {
            Some((family, _)) => family.name(),
            None => "overall",
        };
        out += &format!("| {name} |");
        for c in columns {
            let (families, overall) = rates(c);
            let s = families.get(row).map_or(overall, |(_, s)| s);
            out += &format!(
                " {:.1}% ± {:.1} |",
                100.0 * s.mean,
                100.0 * s.standard_error
            );
        }
        out += "\n";
    }
    out
}
