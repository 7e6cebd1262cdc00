//! `groot gen`: datasets of demonstrations.

use super::table::TableArgs;
use crate::progress;
use clap::{Args, Subcommand, ValueEnum};
use groot_core::data::generate::{GenConfig, generate};
use groot_core::data::manifest::FrameStorage;
use groot_core::data::split::check_fraction;
use groot_core::env::tabletop::TabletopConfig;
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum GenCommand {
    /// Oracle demonstrations on the tabletop benchmark.
    Tabletop(TabletopArgs),
    /// Graded players' demonstrations of Atari games, labeled with their normalised return
    /// (the `atari` feature).
    #[cfg(feature = "atari")]
    Atari(super::atari::GenAtariArgs),
}

#[derive(Clone, Copy, Debug, ValueEnum)]
enum Frames {
    Stored,
    Rendered,
}

#[derive(Args, Debug)]
pub struct TabletopArgs {
    /// Episodes to generate (only successful oracle episodes are kept).
    #[arg(long, default_value_t = 1000)]
    episodes: usize,
    /// Fraction of each family whose instruction training may see, in [0, 1].
    #[arg(long, default_value_t = 0.5)]
    label_fraction: f64,
    /// Seeds everything: layouts, tasks, instructions, oracle noise, the label split.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Frame width and height in pixels.
    #[arg(long, default_value_t = 64)]
    image_size: u32,
    #[command(flatten)]
    table: TableArgs,
    /// Episodes per shard file.
    #[arg(long, default_value_t = 100)]
    episodes_per_shard: usize,
    /// Store every frame in the shards, or only states and actions (frames are rendered
    /// from the states when read, bit-identical; about 50x smaller at 64x64).
    #[arg(long, value_enum, default_value_t = Frames::Rendered)]
    frames: Frames,
    /// Output directory (must not exist, unless --force).
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing output directory once the new dataset is complete.
    #[arg(long)]
    force: bool,
}

pub fn run(command: GenCommand) -> anyhow::Result<()> {
    match command {
        GenCommand::Tabletop(args) => tabletop(args),
        #[cfg(feature = "atari")]
        GenCommand::Atari(args) => super::atari::generate(args),
    }
}

fn tabletop(args: TabletopArgs) -> anyhow::Result<()> {
    check_fraction(args.label_fraction).map_err(|e| anyhow::anyhow!("--label-fraction: {e}"))?;
    anyhow::ensure!(
        args.image_size >= 8 && args.image_size <= 1024,
        "--image-size must be in 8..=1024, got {}",
        args.image_size
    );
    let config = GenConfig {
        episodes: args.episodes,
        label_fraction: args.label_fraction,
        seed: args.seed,
        tabletop: TabletopConfig {
            block_set: args.table.block_set(),
            width: args.image_size,
            height: args.image_size,
            ..TabletopConfig::default()
        },
        oracle: args.table.oracle()?,
        families: args.table.families()?,
        episodes_per_shard: args.episodes_per_shard,
        frames: match args.frames {
            Frames::Stored => FrameStorage::Stored,
            Frames::Rendered => FrameStorage::Rendered,
        },
    };
    let bar = progress::bar(args.episodes, "episodes");
    let started = std::time::Instant::now();
    let manifest = generate(&config, &args.out, args.force, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let steps: usize = manifest.episodes.iter().map(|e| e.length).sum();
    let seconds = started.elapsed().as_secs_f64();
    println!(
        "wrote {} episodes ({steps} steps, {} shards) to {} in {seconds:.1} s ({:.1} episodes/s)",
        manifest.episodes.len(),
        manifest.shards.len(),
        args.out.display(),
        manifest.episodes.len() as f64 / seconds
    );
    Ok(())
}
