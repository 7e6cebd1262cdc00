//! `groot rollout`: one episode under one instruction, without a window, to a Rerun
//! recording and/or a GIF.

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use groot_core::env::tabletop::tasks::Family;
use groot_core::model::Agent;

use crate::session::{Instruction, Session, Setup};
use crate::stream::{Stream, Update};
use crate::{clip, rrd, video};

#[derive(Args, Debug)]
pub struct RolloutArgs {
    /// Run directory (from `groot train`) whose latest checkpoint acts.
    #[arg(long, required_unless_present = "policy")]
    ckpt: Option<PathBuf>,
    /// Who acts: the checkpoint's agent, or the scripted oracle (no checkpoint needed).
    #[arg(long, value_enum, default_value_t = PolicyArg::Agent)]
    policy: PolicyArg,
    /// Tell the agent this sentence (default: the episode's own generated sentence).
    #[arg(long, conflicts_with_all = ["video", "demonstration"])]
    text: Option<String>,
    /// Show the agent this reference video: a .gif, a folder of PNGs, or DATASET#EPISODE.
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
    let family = Family::from_name(&args.family).map_err(|e| anyhow::anyhow!("--family: {e}"))?;
    let agent = match &args.ckpt {
        Some(run) => Some(Agent::load(run).map_err(|e| anyhow::anyhow!("--ckpt: {e:#}"))?),
        None => None,
    };
    let oracle = args.policy == PolicyArg::Oracle;
    let size = agent.as_ref().map_or(64, |a| a.config().image_size as u32);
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
    let stream = match &args.connect {
        Some(addr) => Some(Stream::connect(addr).map_err(|e| anyhow::anyhow!("--connect: {e:#}"))?),
        None => None,
    };
    let mut session = Session::start(agent.as_ref(), &setup)?;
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
