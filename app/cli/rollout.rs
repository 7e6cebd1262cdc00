//! `groot rollout`: one episode under one instruction, without a window, to a Rerun
//! recording and/or a GIF; on an Atari run, one game told a return (or nothing), to a GIF.

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use groot_core::env::tabletop::tasks::Family;
use groot_core::model::Agent;

use crate::compare::Pair;
use crate::session::{Instruction, Session, Setup};
use crate::stream::{Stream, Update};
use crate::{clip, rrd, video};

#[derive(Args, Debug)]
pub struct RolloutArgs {
    /// Run directory (from `groot train`) whose latest checkpoint acts. Give it twice for
    /// an A/B rollout: both checkpoints on the same episode and instruction, side by side,
    /// with the step at which their actions first differ by more than a bin.
    #[arg(long, required_unless_present = "policy")]
    ckpt: Vec<PathBuf>,
    /// Who acts: the checkpoint's agent, or the scripted oracle (no checkpoint needed).
    #[arg(long, value_enum, default_value_t = PolicyArg::Agent)]
    policy: PolicyArg,
    /// Tell the agent this sentence (default: the episode's own generated sentence).
    #[arg(long, conflicts_with_all = ["video", "demonstration"])]
    text: Option<String>,
    /// Show the agent this reference video: a .gif, an .mp4 (H.264), a folder of PNGs, or
    /// DATASET#EPISODE.
    #[arg(long, conflicts_with = "demonstration")]
    video: Option<PathBuf>,
    /// Show the agent an oracle demonstration of the episode's task from another layout.
    #[arg(long)]
    demonstration: bool,
    /// The task family; the seed picks the layout and the task within it.
    #[arg(long, default_value = "block_to_block")]
    family: String,
    /// Seeds the layout and task (evaluation episode 0 of this seed).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write a Rerun recording here.
    #[arg(long)]
    rrd: Option<PathBuf>,
    /// Write a GIF here.
    #[arg(long)]
    gif: Option<PathBuf>,
    /// Stream every step, as it is computed, to a running Rerun viewer (`rerun`) at this
    /// address (default 127.0.0.1:9876).
    #[arg(long, num_args = 0..=1, default_missing_value = crate::stream::DEFAULT_ADDR, value_name = "ADDR")]
    connect: Option<String>,
    /// Enlarge the GIF's frames this many times.
    #[arg(long, default_value_t = 4)]
    scale: u32,
    /// Atari: the game to play (default: the run's first).
    #[arg(long)]
    game: Option<String>,
    /// Atari: the desired normalised return the agent is told; without it, nothing (the
    /// prior of the first observation).
    #[arg(long, allow_negative_numbers = true)]
    target: Option<f64>,
    /// Atari: act on the most probable action instead of sampling pi.
    #[arg(long)]
    greedy: bool,
    /// Atari: step cap (default: the run's data's episode cap).
    #[arg(long)]
    max_steps: Option<usize>,
    /// Atari: the ROM folder (default: $GROOT_ROM_DIR, else ~/.cache/groot/roms).
    #[arg(long)]
    rom_dir: Option<PathBuf>,
}

impl RolloutArgs {
    /// The first Atari-only flag given, if any (a tabletop rollout would ignore it).
    fn atari_only_flag(&self) -> Option<&'static str> {
        [
            (self.game.is_some(), "--game"),
            (self.target.is_some(), "--target"),
            (self.greedy, "--greedy"),
            (self.max_steps.is_some(), "--max-steps"),
            (self.rom_dir.is_some(), "--rom-dir"),
        ]
        .into_iter()
        .find_map(|(given, flag)| given.then_some(flag))
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
enum PolicyArg {
    Agent,
    Oracle,
}

pub fn run(args: RolloutArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.rrd.is_some() || args.gif.is_some() || args.connect.is_some(),
        "nothing to write: give --rrd, --gif and/or --connect"
    );
    anyhow::ensure!((1..=16).contains(&args.scale), "--scale must be 1 to 16");
    anyhow::ensure!(
        args.ckpt.len() <= 2,
        "--ckpt: one run, or two for an A/B rollout"
    );
    if let Some(run) = args.ckpt.first()
        && groot_core::train::atari::is_atari_run(run)
    {
        anyhow::ensure!(
            args.ckpt.len() == 1,
            "--ckpt: an A/B rollout is for tabletop runs"
        );
        return run_atari(run, &args);
    }
    if let Some(flag) = args.atari_only_flag() {
        anyhow::bail!("{flag} applies to Atari runs only");
    }
    let family = Family::from_name(&args.family).map_err(|e| anyhow::anyhow!("--family: {e}"))?;
    let agents = (args.ckpt.iter())
        .map(|run| Agent::load(run).map_err(|e| anyhow::anyhow!("--ckpt {}: {e:#}", run.display())))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let agent = agents.first();
    let oracle = args.policy == PolicyArg::Oracle;
    anyhow::ensure!(
        agents.len() < 2 || !oracle,
        "--policy oracle: an A/B rollout compares two checkpoints' agents"
    );
    let size = agent.map_or(64, |a| a.config().image_size as u32);
    let instruction = match (&args.text, &args.video) {
        (Some(text), _) => Instruction::Text(text.clone()),
        (None, Some(path)) => Instruction::Video(
            video::load(path, size).map_err(|e| anyhow::anyhow!("--video: {e:#}"))?,
        ),
        (None, None) if args.demonstration => Instruction::Demonstration,
        (None, None) => Instruction::TaskSentence,
    };
    let setup = Setup {
        seed: args.seed,
        family,
        instruction,
        oracle,
    };
    if let [a, b] = agents.as_slice() {
        return run_pair(a, b, &setup, &args);
    }
    let stream = match &args.connect {
        Some(addr) => Some(Stream::connect(addr).map_err(|e| anyhow::anyhow!("--connect: {e:#}"))?),
        None => None,
    };
    let mut session = Session::start(agent, &setup)?;
    if let Some(stream) = &stream {
        stream.send(Update::Record(Box::new(session.record().clone())));
    }
    while let Some(step) = session.step()? {
        let step = step.clone();
        if let Some(stream) = &stream {
            let r = session.record();
            let (frame, state) = (r.frames.last(), r.states.last());
            let (frame, state) = (
                frame.expect("a frame per step"),
                state.expect("a state per step"),
            );
            stream.send(Update::Step(frame.clone(), state.clone(), step, r.done));
        }
    }
    if let Some(stream) = stream {
        stream.finish();
    }
    let record = session.record();
    if let Some(path) = &args.rrd {
        rrd::write(record, path)?;
    }
    if let Some(path) = &args.gif {
        clip::write_gif(&clip::rollout_frames(record, args.scale)?, 10.0, path)?;
    }
    let last = record.steps.last();
    println!(
        "{} after {} steps ({:.3} m from the goal). task: {}; {}",
        if record.success() {
            "solved"
        } else {
            "not solved"
        },
        record.steps.len(),
        last.map_or(f32::NAN, |s| s.distance),
        record.header.task_sentence,
        record.header.instruction,
    );
    Ok(())
}

/// Both checkpoints on one episode: the GIF side by side, the recording with a tree each.
fn run_pair(a: &Agent, b: &Agent, setup: &Setup, args: &RolloutArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.connect.is_none(),
        "--connect streams one rollout: write an A/B rollout with --rrd or --gif"
    );
    let mut pair = Pair::start(a, b, setup)?;
    pair.run()?;
    let names = tree_names(&args.ckpt[0], &args.ckpt[1]);
    let divergence = pair.divergence();
    let (ra, rb) = (pair.a.record(), pair.b.record());
    if let Some(path) = &args.rrd {
        rrd::write_trees(&[(&names[0], ra), (&names[1], rb)], divergence, path)?;
    }
    if let Some(path) = &args.gif {
        let frames = clip::pair_frames([ra, rb], [&names[0], &names[1]], divergence, args.scale)?;
        clip::write_gif(&frames, 10.0, path)?;
    }
    for (name, r) in names.iter().zip([ra, rb]) {
        println!(
            "{name}: {} after {} steps ({:.3} m from the goal)",
            if r.success() { "solved" } else { "not solved" },
            r.steps.len(),
            r.steps.last().map_or(f32::NAN, |s| s.distance),
        );
    }
    match divergence {
        Some(t) => println!("the actions first differ by more than a bin at step {t}"),
        None => println!("the actions never differ by more than a bin"),
    }
    println!(
        "task: {}; {}",
        ra.header.task_sentence, ra.header.instruction
    );
    Ok(())
}

/// Entity roots for the two runs: their directory names, or `a` and `b` when those match.
fn tree_names(a: &std::path::Path, b: &std::path::Path) -> [String; 2] {
    let name = |p: &std::path::Path| {
        let n = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        n.chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect::<String>()
    };
    match (name(a), name(b)) {
        (x, y) if x.is_empty() || y.is_empty() || x == y => ["a".into(), "b".into()],
        (x, y) => [x, y],
    }
}

#[cfg(feature = "atari")]
fn run_atari(run: &std::path::Path, args: &RolloutArgs) -> anyhow::Result<()> {
    let Some(gif) = &args.gif else {
        anyhow::bail!("--gif: an Atari rollout is written as a GIF (no --rrd or --connect)");
    };
    anyhow::ensure!(
        args.rrd.is_none() && args.connect.is_none(),
        "--rrd and --connect: an Atari rollout is written as a GIF only"
    );
    let rollout = super::rollout_atari::AtariRollout {
        game: args.game.clone(),
        target: args.target,
        seed: args.seed,
        greedy: args.greedy,
        max_steps: args.max_steps,
        rom_dir: args.rom_dir.clone(),
    };
    super::rollout_atari::run(run, &rollout, gif, args.scale)
}

#[cfg(not(feature = "atari"))]
fn run_atari(run: &std::path::Path, _: &RolloutArgs) -> anyhow::Result<()> {
    anyhow::bail!(
        "--ckpt {}: an Atari run; this groot was built without the `atari` feature (ALE)",
        run.display()
    )
}
