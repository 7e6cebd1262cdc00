//! `groot experiment tabletop`: the weak-supervision matrix. Every row trains the same
//! number of steps of one config on one dataset (so on one held-out split), and is measured
//! by the same `groot eval`, `groot embed` and held-out validation; finished rows are
//! gathered into a Markdown table, a JSON array and plots. Each step is the `groot` command
//! a user would type, run as a child process and recorded in the row's `row.json`, so a row
//! is reproduced by its own commands.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use anyhow::{Context, bail, ensure};
use clap::{Args, Subcommand};
use groot_core::atomic::write_atomic;
use groot_core::run::{CHECKPOINT_DIR, CONFIG_FILE, METRICS_FILE, VALIDATION_LOG, read_state};
use groot_core::train::read_validation;

use super::experiment_report::{self, ROW_FILE, RowResult, Timed, read_row};

#[derive(Subcommand, Debug)]
pub enum ExperimentCommand {
    /// The weak-supervision matrix on the tabletop: labeled fractions, objectives, heads.
    Tabletop(TabletopArgs),
}

#[derive(Args, Debug)]
pub struct TabletopArgs {
    /// The dataset every row trains on (the paper's claims are tested on
    /// `groot gen tabletop --episodes 100000 --seed 0 --label-fraction 0.5`).
    #[arg(long)]
    data: PathBuf,
    /// Where the rows' run directories go, one per row; they hold the checkpoints, so keep
    /// them out of a repository.
    #[arg(long)]
    runs: PathBuf,
    /// Where each row's results (row.json, eval.json, metrics.jsonl, validation.jsonl,
    /// config.toml) and the table, JSON and plots go.
    #[arg(long)]
    out: PathBuf,
    /// Optimiser steps of every row: the same compute for all.
    #[arg(long, default_value_t = 12_000)]
    steps: usize,
    /// The config of the rows with the goal and block heads; the rows without them train it
    /// with `--set model.goal_head=false --set model.block_head=false`.
    #[arg(long, default_value = "cpu")]
    config: String,
    /// Rows to train and evaluate, comma-separated, in this order (default: every row;
    /// `--list` names them).
    #[arg(long, value_delimiter = ',')]
    rows: Vec<String>,
    /// Print the rows and what each trains, and stop.
    #[arg(long)]
    list: bool,
    /// Gather the finished rows into the table, JSON and plots; train nothing.
    #[arg(long)]
    report: bool,
    /// Evaluation episodes per family and seed.
    #[arg(long, default_value_t = 50)]
    episodes: usize,
    /// Evaluation seeds, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "0,1,2")]
    seeds: Vec<u64>,
    /// Held-out episodes embedded for the retrieval column.
    #[arg(long, default_value_t = 500)]
    embed_episodes: usize,
}

/// One row of the matrix: what it trains.
#[derive(Clone, Copy, Debug)]
pub struct Row {
    /// Its run directory's and results folder's name.
    pub name: &'static str,
    /// `--objective`.
    pub objective: &'static str,
    /// `--label-fraction`.
    pub label_fraction: f64,
    /// Whether the goal and block heads are on.
    pub heads: bool,
    /// What it tests, for the table.
    pub about: &'static str,
}

const fn row(
    name: &'static str,
    objective: &'static str,
    label_fraction: f64,
    heads: bool,
    about: &'static str,
) -> Row {
    Row {
        name,
        objective,
        label_fraction,
        heads,
        about,
    }
}

/// The rows, in the order they run: the paper's comparisons first. GROOT-2 without L_lab is
/// `groot2-0`: with no labels, and with labels unused, every segment gets L_dem alone from
/// the same batches, so the two runs are one (a test checks it).
pub const ROWS: [Row; 11] = [
    row(
        "groot2-50",
        "full",
        0.5,
        false,
        "the paper's model: GROOT-2, 50% labels, no heads",
    ),
    row(
        "groot2-0",
        "full",
        0.0,
        false,
        "no labels: L_dem alone, which is also without L_lab",
    ),
    row(
        "self-supervised",
        "self_supervised",
        0.5,
        false,
        "GROOT-1 style: ELBO to N(0, I), no labels",
    ),
    row(
        "groot2-50-heads",
        "full",
        0.5,
        true,
        "GROOT-2, 50% labels, goal and block heads (the demo's)",
    ),
    row(
        "groot2-0-heads",
        "full",
        0.0,
        true,
        "no labels, with the heads",
    ),
    row(
        "no-l-dem",
        "no_l_dem",
        0.5,
        false,
        "without L_dem (autoencoder on unlabeled), no heads",
    ),
    row(
        "language-only",
        "language_only",
        0.5,
        false,
        "BC from the sentence on the labeled half",
    ),
    row(
        "unconditioned",
        "unconditioned",
        0.5,
        false,
        "BC with z = 0: no instruction",
    ),
    row(
        "groot2-10-heads",
        "full",
        0.1,
        true,
        "10% labels, with the heads",
    ),
    row(
        "groot2-25-heads",
        "full",
        0.25,
        true,
        "25% labels, with the heads",
    ),
    row(
        "groot2-100-heads",
        "full",
        1.0,
        true,
        "every episode labeled, with the heads",
    ),
];

pub fn run(command: ExperimentCommand) -> anyhow::Result<()> {
    match command {
        ExperimentCommand::Tabletop(args) => tabletop(args),
    }
}

fn tabletop(args: TabletopArgs) -> anyhow::Result<()> {
    let rows = chosen_rows(&args.rows)?;
    if args.list {
        for r in &rows {
            println!("{:<18} {}", r.name, r.about);
            println!("{:<18} {}", "", train_command(&args, r).join(" "));
        }
        return Ok(());
    }
    if !args.report {
        ensure!(
            args.data.join("manifest.json").is_file(),
            "--data {}: not a dataset (no manifest.json)",
            args.data.display()
        );
        for r in &rows {
            run_row(&args, r)?;
        }
    }
    let mut results = Vec::new();
    for r in &ROWS {
        results.extend(read_row(&args.out.join(r.name).join(ROW_FILE))?);
    }
    experiment_report::write(&args.out, &results)
}

fn chosen_rows(names: &[String]) -> anyhow::Result<Vec<Row>> {
    if names.is_empty() {
        return Ok(ROWS.to_vec());
    }
    names
        .iter()
        .map(|n| {
            ROWS.iter().find(|r| r.name == n).copied().ok_or_else(|| {
                let all: Vec<&str> = ROWS.iter().map(|r| r.name).collect();
                anyhow::anyhow!("--rows {n}: not a row (rows: {})", all.join(", "))
            })
        })
        .collect()
}

/// `groot train` for a new run of the row.
fn train_command(args: &TabletopArgs, r: &Row) -> Vec<String> {
    let mut c = vec![
        "train".to_string(),
        "--data".into(),
        args.data.display().to_string(),
        "--config".into(),
        args.config.clone(),
    ];
    if !r.heads {
        c.extend(
            [
                "--set",
                "model.goal_head=false",
                "--set",
                "model.block_head=false",
            ]
            .map(String::from),
        );
    }
    c.extend([
        "--objective".into(),
        r.objective.into(),
        "--label-fraction".into(),
        r.label_fraction.to_string(),
        "--steps".into(),
        args.steps.to_string(),
        "--out".into(),
        run_dir(args, r).display().to_string(),
    ]);
    c
}

fn run_dir(args: &TabletopArgs, r: &Row) -> PathBuf {
    args.runs.join(r.name)
}

/// Trains the row to `--steps` (resuming a run that stopped short) and measures it, unless
/// its results already stand for that many steps.
fn run_row(args: &TabletopArgs, r: &Row) -> anyhow::Result<()> {
    let out = args.out.join(r.name);
    let row_file = out.join(ROW_FILE);
    if let Some(done) = read_row(&row_file)?
        && done.steps >= args.steps
    {
        println!("{}: measured at step {}, kept", r.name, done.steps);
        return Ok(());
    }
    let dir = run_dir(args, r);
    let mut ran = Vec::new();
    let step = trained_steps(&dir);
    if step < args.steps {
        let command = match step {
            0 => train_command(args, r),
            _ => vec![
                "train".into(),
                "--data".into(),
                args.data.display().to_string(),
                "--out".into(),
                dir.display().to_string(),
                "--steps".into(),
                args.steps.to_string(),
                "--resume".into(),
            ],
        };
        println!("{}: groot {}", r.name, command.join(" "));
        std::fs::create_dir_all(&args.runs)
            .with_context(|| format!("--runs {}: cannot create", args.runs.display()))?;
        let log = args.runs.join(format!("{}.log", r.name));
        timed(&mut ran, &command, || groot(&command, Some(&log)))?;
    }
    let state = read_state(&dir.join(CHECKPOINT_DIR))?;
    ensure!(
        state.step >= args.steps,
        "{}: trained to step {} of {}",
        dir.display(),
        state.step,
        args.steps
    );
    let ckpt = dir.display().to_string();
    let seeds: Vec<String> = args.seeds.iter().map(u64::to_string).collect();
    let eval = [
        "eval",
        "--ckpt",
        &ckpt,
        "--instruction",
        "all",
        "--references",
        "random,curated",
        "--seeds",
        &seeds.join(","),
        "--episodes",
        &args.episodes.to_string(),
        "--json",
    ]
    .map(String::from)
    .to_vec();
    println!("{}: groot {}", r.name, eval.join(" "));
    let eval_json = json_of(
        &timed(&mut ran, &eval, || groot(&eval, None))?,
        "groot eval",
    )?;
    let embed = [
        "embed",
        "--ckpt",
        &ckpt,
        "--episodes",
        &args.embed_episodes.to_string(),
        "--json",
    ]
    .map(String::from)
    .to_vec();
    println!("{}: groot {}", r.name, embed.join(" "));
    let embedded = timed(&mut ran, &embed, || groot(&embed, None))?;
    let retrieval = json_of(&embedded, "groot embed")?;
    let commands = [train_command(args, r), eval, embed];
    let held_out = read_validation(&dir)
        .into_iter()
        .rev()
        .find(|l| l.split == "validation")
        .with_context(|| format!("{}: no held-out validation line", dir.display()))?;
    std::fs::create_dir_all(&out).with_context(|| format!("{}: cannot create", out.display()))?;
    for file in [METRICS_FILE, VALIDATION_LOG, CONFIG_FILE] {
        let bytes = std::fs::read(dir.join(file))
            .with_context(|| format!("{}: cannot read {file}", dir.display()))?;
        write_atomic(&out.join(file), &bytes)?;
    }
    write_atomic(
        &out.join("eval.json"),
        &serde_json::to_vec_pretty(&eval_json)?,
    )?;
    let result = RowResult {
        name: r.name.into(),
        objective: r.objective.into(),
        label_fraction: r.label_fraction,
        heads: r.heads,
        about: r.about.into(),
        steps: state.step,
        segments: state.samples,
        train_seconds: state.seconds,
        commands: commands.iter().map(|c| line(c)).collect(),
        ran,
        eval: eval_json,
        held_out: serde_json::to_value(&held_out.all)?,
        retrieval,
    };
    write_atomic(&row_file, &serde_json::to_vec_pretty(&result)?)?;
    println!("{}: results in {}", r.name, out.display());
    Ok(())
}

/// Steps a run directory's checkpoint has taken (0 for none).
fn trained_steps(dir: &Path) -> usize {
    read_state(&dir.join(CHECKPOINT_DIR)).map_or(0, |s| s.step)
}

/// Runs this binary with `args`; its standard error (and standard output, with a log)
/// goes to the log when one is given. Returns what it printed on standard output.
fn groot(args: &[String], log: Option<&Path>) -> anyhow::Result<String> {
    let exe = std::env::current_exe().context("cannot find the groot binary")?;
    let mut command = Command::new(exe);
    command.args(args).stdin(Stdio::null());
    if let Some(log) = log {
        let file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(log)
            .with_context(|| format!("{}: cannot open the log", log.display()))?;
        command.stdout(file.try_clone()?).stderr(file);
    } else {
        command.stderr(Stdio::inherit());
    }
    let output = command.output().context("cannot start groot")?;
    if !output.status.success() {
        let what = log.map_or(String::new(), |l| format!(" (log: {})", l.display()));
        bail!("groot {} failed{what}", args.join(" "));
    }
    Ok(String::from_utf8_lossy(&output.stdout).into_owned())
}

fn json_of(text: &str, what: &str) -> anyhow::Result<serde_json::Value> {
    serde_json::from_str(text.trim()).with_context(|| format!("{what}: its output is not JSON"))
}

/// `groot ARGS` as a user types it.
fn line(args: &[String]) -> String {
    format!("groot {}", args.join(" "))
}

/// Runs `work` (the command `args`), adding it and its wall-clock seconds to `ran`.
fn timed<T>(
    ran: &mut Vec<Timed>,
    args: &[String],
    work: impl FnOnce() -> anyhow::Result<T>,
) -> anyhow::Result<T> {
    let started = Instant::now();
    let out = work()?;
    ran.push(Timed {
        command: line(args),
        seconds: started.elapsed().as_secs_f64(),
    });
    Ok(out)
}
