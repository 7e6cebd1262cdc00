//! `groot data`: summaries, clips and replay checks of a dataset.

use crate::clip::{ClipOptions, episode_frames, write_gif};
use crate::progress;
use clap::{Args, Subcommand};
use groot_core::data::Dataset;
use groot_core::data::atari::{AtariDataset, is_atari};
use groot_core::data::verify::replay_all;
use groot_core::env::tabletop::tasks::Family;
use groot_core::eval::returns::skill_imitator;
use groot_core::eval::stats::spearman;
use serde::Serialize;
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum DataCommand {
    /// Episodes and frames per family, labeled fraction, image size.
    Info(InfoArgs),
    /// Write one episode as a GIF with its instruction below the frame.
    Gif(GifArgs),
    /// Replay every episode from its seed and actions and compare every frame and state.
    Verify(VerifyArgs),
    /// Copy the first episodes of a dataset, labels kept, into a new one-shard dataset.
    Slice(SliceArgs),
}

#[derive(Args, Debug)]
pub struct SliceArgs {
    /// The dataset directory to cut from.
    dir: PathBuf,
    /// How many leading episodes to copy.
    #[arg(long)]
    episodes: usize,
    /// Copy the leading episodes that this run held out of training (its validation.json)
    /// instead of the dataset's leading episodes.
    #[arg(long, value_name = "RUN")]
    held_out_of: Option<PathBuf>,
    /// With --held-out-of: also copy this many leading episodes the run trained on, after
    /// the held-out ones (the manifest's source says which are which).
    #[arg(long, default_value_t = 0, requires = "held_out_of")]
    trained_episodes: usize,
    /// Output directory (must not exist, unless --force).
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing output directory once the new one is complete.
    #[arg(long)]
    force: bool,
}

#[derive(Args, Debug)]
pub struct InfoArgs {
    /// The dataset directory.
    dir: PathBuf,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Args, Debug)]
pub struct GifArgs {
    /// The dataset directory.
    dir: PathBuf,
    /// Which episode.
    #[arg(long, default_value_t = 0)]
    episode: usize,
    /// Output file.
    #[arg(long)]
    out: PathBuf,
    /// Enlarge each stored pixel to this many.
    #[arg(long, default_value_t = 4)]
    scale: u32,
    /// Re-render frames from the stored states at full size, with the goal region drawn.
    #[arg(long)]
    annotate: bool,
    /// Frames per second (the data is recorded at the control rate).
    #[arg(long)]
    fps: Option<f32>,
}

#[derive(Args, Debug)]
pub struct VerifyArgs {
    /// The dataset directory.
    dir: PathBuf,
}

pub fn run(command: DataCommand) -> anyhow::Result<()> {
    match command {
        DataCommand::Info(args) => info(args),
        DataCommand::Gif(args) => gif(args),
        DataCommand::Verify(args) => verify(args),
        DataCommand::Slice(args) => slice(args),
    }
}

fn slice(args: SliceArgs) -> anyhow::Result<()> {
    let dataset = Dataset::open(&args.dir)?;
    anyhow::ensure!(
        args.episodes >= 1 && args.episodes <= dataset.len(),
        "--episodes must be in 1..={}, got {}",
        dataset.len(),
        args.episodes
    );
    let indices: Vec<usize> = match &args.held_out_of {
        None => (0..args.episodes).collect(),
        Some(run) => {
            let held = groot_core::run::HeldOut::read(run)?.ok_or_else(|| {
                anyhow::anyhow!("--held-out-of: {} has no validation.json", run.display())
            })?;
            anyhow::ensure!(
                held.validation.len() >= args.episodes,
                "--held-out-of: {} held out {} episodes, fewer than --episodes {}",
                run.display(),
                held.validation.len(),
                args.episodes
            );
            let mut indices = held.validation[..args.episodes].to_vec();
            let trained = (0..dataset.len()).filter(|i| !held.validation.contains(i));
            indices.extend(trained.take(args.trained_episodes));
            indices
        }
    };
    let manifest = groot_core::data::slice::slice(&dataset, &indices, &args.out, args.force)?;
    let labeled = manifest.episodes.iter().filter(|e| e.labeled).count();
    println!(
        "wrote {} episodes ({labeled} labeled) to {}",
        manifest.episodes.len(),
        args.out.display()
    );
    Ok(())
}

#[derive(Serialize)]
struct FamilySummary {
    family: Family,
    episodes: usize,
    labeled: usize,
    steps: usize,
    frames: usize,
}

#[derive(Serialize)]
struct Summary {
    dir: String,
    generator_version: String,
    seed: u64,
    image_width: u32,
    image_height: u32,
    block_set: String,
    /// Whether shards hold the frames (otherwise they are rendered from the states).
    frames_stored: bool,
    control_hz: f32,
    label_fraction: f64,
    episodes: usize,
    labeled: usize,
    steps: usize,
    frames: usize,
    shards: usize,
    families: Vec<FamilySummary>,
}

fn summarise(dataset: &Dataset) -> Summary {
    let m = dataset.manifest();
    let families: Vec<FamilySummary> = Family::ALL
        .into_iter()
        .map(|family| {
            let episodes: Vec<_> = m.episodes_of(family).collect();
            FamilySummary {
                family,
                episodes: episodes.len(),
                labeled: episodes.iter().filter(|e| e.labeled).count(),
                steps: episodes.iter().map(|e| e.length).sum(),
                frames: episodes.iter().map(|e| e.rows()).sum(),
            }
        })
        .filter(|f| f.episodes > 0)
        .collect();
    Summary {
        dir: dataset.dir().display().to_string(),
        generator_version: m.generator_version.clone(),
        seed: m.seed,
        image_width: m.image.width,
        image_height: m.image.height,
        block_set: format!("{:?}", m.block_set).to_lowercase(),
        frames_stored: m.frames == groot_core::data::manifest::FrameStorage::Stored,
        control_hz: m.control_hz,
        label_fraction: m.label_fraction,
        episodes: m.episodes.len(),
        labeled: families.iter().map(|f| f.labeled).sum(),
        steps: families.iter().map(|f| f.steps).sum(),
        frames: families.iter().map(|f| f.frames).sum(),
        shards: m.shards.len(),
        families,
    }
}

fn info(args: InfoArgs) -> anyhow::Result<()> {
    if is_atari(&args.dir) {
        return atari_info(&AtariDataset::open(&args.dir)?, args.json);
    }
    let dataset = Dataset::open(&args.dir)?;
    let s = summarise(&dataset);
    if args.json {
        println!("{}", serde_json::to_string_pretty(&s)?);
        return Ok(());
    }
    println!("{}", s.dir);
    println!(
        "  {} episodes, {} steps, {} frames of {}x{} RGB ({}) in {} shards; {} blocks, {} Hz",
        s.episodes,
        s.steps,
        s.frames,
        s.image_width,
        s.image_height,
        if s.frames_stored {
            "stored"
        } else {
            "rendered from states"
        },
        s.shards,
        s.block_set,
        s.control_hz
    );
    println!(
        "  labeled: {} of {} ({:.1}%, split drawn for fraction {}); seed {}; {}",
        s.labeled,
        s.episodes,
        100.0 * s.labeled as f64 / s.episodes.max(1) as f64,
        s.label_fraction,
        s.seed,
        s.generator_version
    );
    println!();
    println!(
        "  {:<34} {:>8} {:>8} {:>8} {:>8} {:>9}",
        "family", "episodes", "labeled", "steps", "frames", "mean len"
    );
    for f in &s.families {
        let mean = f.steps as f64 / f.episodes.max(1) as f64;
        println!(
            "  {:<34} {:>8} {:>8} {:>8} {:>8} {:>9.1}",
            f.family.name(),
            f.episodes,
            f.labeled,
            f.steps,
            f.frames,
            mean
        );
    }
    Ok(())
}

fn gif(args: GifArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        (1..=16).contains(&args.scale),
        "--scale must be in 1..=16, got {}",
        args.scale
    );
    if is_atari(&args.dir) {
        return atari_gif(&AtariDataset::open(&args.dir)?, &args);
    }
    let dataset = Dataset::open(&args.dir)?;
    let episode = dataset.episode(args.episode)?;
    let options = ClipOptions {
        scale: args.scale,
        annotate: args.annotate,
    };
    let frames = episode_frames(&dataset, &episode, options)?;
    let fps = args.fps.unwrap_or(dataset.manifest().control_hz);
    anyhow::ensure!(
        fps > 0.0 && fps <= 100.0,
        "--fps must be in (0, 100], got {fps}"
    );
    write_gif(&frames, fps, &args.out)?;
    println!(
        "wrote {} ({} frames): {}",
        args.out.display(),
        frames.len(),
        episode.record.instruction
    );
    Ok(())
}

fn verify(args: VerifyArgs) -> anyhow::Result<()> {
    let (len, mismatches) = if is_atari(&args.dir) {
        verify_atari(&args)?
    } else {
        let dataset = Dataset::open(&args.dir)?;
        let bar = progress::bar(dataset.len(), "replaying");
        let mismatches = replay_all(&dataset, &|| bar.inc(1))?;
        bar.finish_and_clear();
        (
            dataset.len(),
            mismatches
                .into_iter()
                .map(|m| (m.episode, m.what.to_string(), m.row))
                .collect(),
        )
    };
    if mismatches.is_empty() {
        println!("all {len} episodes replay identically (every frame, state and reward stored)");
        return Ok(());
    }
    for (episode, what, row) in mismatches.iter().take(10) {
        println!("episode {episode}: {what} differs at row {row}");
    }
    anyhow::bail!(
        "{}: {} of {len} episodes do not replay identically",
        args.dir.display(),
        mismatches.len(),
    )
}

#[cfg(feature = "atari")]
fn verify_atari(args: &VerifyArgs) -> anyhow::Result<(usize, Vec<(usize, String, usize)>)> {
    let dataset = AtariDataset::open(&args.dir)?;
    let roms = groot_core::env::atari::RomDir::resolve(None)?;
    let bar = progress::bar(dataset.len(), "replaying");
    let found = groot_core::data::atari::verify::replay_all(&dataset, roms, &|| bar.inc(1))?;
    bar.finish_and_clear();
    Ok((
        dataset.len(),
        found
            .into_iter()
            .map(|m| (m.episode, m.what.to_string(), m.row))
            .collect(),
    ))
}

#[cfg(not(feature = "atari"))]
fn verify_atari(args: &VerifyArgs) -> anyhow::Result<(usize, Vec<(usize, String, usize)>)> {
    anyhow::bail!(
        "{}: replaying an Atari dataset needs ALE: build groot with --features atari",
        args.dir.display()
    )
}

#[derive(Serialize)]
struct GameSummary {
    game: &'static str,
    episodes: usize,
    labeled: usize,
    steps: usize,
    return_mean: f64,
    return_std: f64,
    return_min: f64,
    return_max: f64,
    skill_mean: f64,
    /// Spearman's rank correlation of skill and return: how much of a return label the
    /// behaviour can carry.
    skill_return_spearman: Option<f64>,
    /// Spearman's correlation of target (-1, 0, +1) and achieved level that copying skill
    /// alone reaches, 20 rollouts a target (`eval::returns::skill_imitator`).
    skill_imitator_spearman: Option<f64>,
    /// The episode cap.
    max_steps: usize,
}

/// Draws behind `groot data info`'s skill imitator: one draw's correlation varies by about
/// 0.1 on Demon Attack's 300 episodes, so the mean of 500 by about 0.005.
const IMITATOR_DRAWS: usize = 500;

fn atari_info(dataset: &AtariDataset, json: bool) -> anyhow::Result<()> {
    let m = dataset.manifest();
    let games: Vec<GameSummary> = m
        .games
        .iter()
        .map(|g| {
            let of: Vec<_> = m.episodes.iter().filter(|e| e.game == g.game).collect();
            let returns = of.iter().map(|e| e.episode_return);
            GameSummary {
                game: g.game.name(),
                episodes: of.len(),
                labeled: of.iter().filter(|e| e.labeled).count(),
                steps: of.iter().map(|e| e.length).sum(),
                return_mean: g.return_mean,
                return_std: g.return_std,
                return_min: returns.clone().fold(f64::INFINITY, f64::min),
                return_max: returns.fold(f64::NEG_INFINITY, f64::max),
                skill_mean: of.iter().map(|e| e.skill as f64).sum::<f64>() / of.len().max(1) as f64,
                skill_return_spearman: spearman(
                    &of.iter().map(|e| e.skill as f64).collect::<Vec<_>>(),
                    &of.iter().map(|e| e.episode_return).collect::<Vec<_>>(),
                ),
                skill_imitator_spearman: skill_imitator(
                    &of.iter()
                        .map(|e| (e.skill as f64, e.normalised_return))
                        .collect::<Vec<_>>(),
                    &[-1.0, 0.0, 1.0],
                    20,
                    IMITATOR_DRAWS,
                    0,
                ),
                max_steps: g.episode_cap(m.max_steps),
            }
        })
        .collect();
    if json {
        println!("{}", serde_json::to_string_pretty(&games)?);
        return Ok(());
    }
    let labeled = m.episodes.iter().filter(|e| e.labeled).count();
    println!("{}", dataset.dir().display());
    println!(
        "  Atari: {} episodes in {} shards, {}x{} grayscale, frame skip {}, sticky {}, cap {} steps (unless the game's own)",
        m.episodes.len(),
        m.shards.len(),
        m.image_side,
        m.image_side,
        m.frame_skip,
        m.sticky,
        m.max_steps
    );
    println!(
        "  labeled (return known): {labeled} of {} (split drawn for fraction {}); seed {}; {}",
        m.episodes.len(),
        m.label_fraction,
        m.seed,
        m.generator_version
    );
    println!();
    println!(
        "  {:<15} {:>8} {:>8} {:>8} {:>6} {:>16} {:>8} {:>8} {:>6} {:>12} {:>9}",
        "game",
        "episodes",
        "labeled",
        "steps",
        "cap",
        "return",
        "min",
        "max",
        "skill",
        "skill~return",
        "imitator"
    );
    for g in &games {
        println!(
            "  {:<15} {:>8} {:>8} {:>8} {:>6} {:>16} {:>8.0} {:>8.0} {:>6.2} {:>12} {:>9}",
            g.game,
            g.episodes,
            g.labeled,
            g.steps,
            g.max_steps,
            format!("{:.1} +- {:.1}", g.return_mean, g.return_std),
            g.return_min,
            g.return_max,
            g.skill_mean,
            signed(g.skill_return_spearman),
            signed(g.skill_imitator_spearman)
        );
    }
    Ok(())
}

/// `+0.65`, or `-` when undefined.
fn signed(value: Option<f64>) -> String {
    value.map_or("-".into(), |r| format!("{r:+.2}"))
}

fn atari_gif(dataset: &AtariDataset, args: &GifArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        !args.annotate,
        "--annotate re-renders tabletop states; Atari frames are stored"
    );
    let episode = dataset.episode(args.episode)?;
    let side = groot_core::env::atari::OBSERVATION_SIDE * args.scale;
    let frames = (0..=episode.length())
        .map(|t| {
            let image = episode.frame(t)?.to_image();
            Ok(image::imageops::resize(
                &image,
                side,
                side,
                image::imageops::FilterType::Nearest,
            ))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let fps = args.fps.unwrap_or(15.0);
    anyhow::ensure!(
        fps > 0.0 && fps <= 100.0,
        "--fps must be in (0, 100], got {fps}"
    );
    write_gif(&frames, fps, &args.out)?;
    let r = &episode.record;
    println!(
        "wrote {} ({} frames): {} at skill {:.2}, return {} (normalised {:+.2})",
        args.out.display(),
        frames.len(),
        r.game.name(),
        r.skill,
        r.episode_return,
        r.normalised_return
    );
    Ok(())
}
