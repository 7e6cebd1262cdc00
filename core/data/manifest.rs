//! `manifest.json`: what a dataset holds and where each episode lives.

use crate::env::tabletop::blocks::BlockSet;
use crate::env::tabletop::oracle::OracleConfig;
use crate::env::tabletop::tasks::{Family, Task};
use crate::env::tabletop::{TabletopConfig, physics};
use anyhow::{Context, bail, ensure};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The manifest's file name inside a dataset directory.
pub const MANIFEST: &str = "manifest.json";
/// Written in every manifest's `format` field.
pub const FORMAT: &str = "groot-dataset";
/// The format version this code reads and writes.
pub const VERSION: u32 = 1;

/// Checks a manifest's format name and version (every benchmark's).
pub fn check_format(format: &str, version: u32) -> anyhow::Result<()> {
    ensure!(
        format == FORMAT,
        "format is '{format}', expected '{FORMAT}'"
    );
    ensure!(version == VERSION, "version {version} is not {VERSION}");
    Ok(())
}

/// Names the code that generated a dataset; bump when episodes would come out differently.
/// "+lt2": Language Table's pentagon origin, ten-point block-to-block-relative test and
/// separate resets that may start solved.
pub const GENERATOR_VERSION: &str =
    concat!("groot-tabletop-oracle/", env!("CARGO_PKG_VERSION"), "+lt2");

/// The largest frame side a manifest may declare (the paper's 224 with room to spare).
pub const MAX_IMAGE_SIDE: u32 = 4096;
/// The most steps an episode may claim (evaluation stops at 200).
pub const MAX_EPISODE_STEPS: usize = 100_000;

/// A shard's file name must name a file inside the dataset directory: one plain path
/// component, no `..`, no absolute path, no separators.
pub fn check_shard_name(name: &str) -> anyhow::Result<()> {
    let plain = !name.is_empty()
        && name != "."
        && name != ".."
        && !name.contains(['/', '\\', '\0'])
        && !name.starts_with('.');
    ensure!(
        plain,
        "shard file '{name}' is not a plain file name inside the dataset directory"
    );
    Ok(())
}

/// Reads `dir/manifest.json` as a `T` ("malformed {what}" when it does not parse) and checks
/// it with `validate` ("inconsistent manifest"), for every benchmark's manifest.
pub fn read_manifest<T: serde::de::DeserializeOwned>(
    dir: &Path,
    what: &str,
    validate: impl Fn(&T) -> anyhow::Result<()>,
) -> anyhow::Result<T> {
    let path = dir.join(MANIFEST);
    if !dir.is_dir() {
        bail!("{}: no such dataset directory", dir.display());
    }
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: cannot read the manifest", path.display()))?;
    let manifest: T = serde_json::from_str(&text)
        .with_context(|| format!("{}: malformed {what}", path.display()))?;
    validate(&manifest).with_context(|| format!("{}: inconsistent manifest", path.display()))?;
    Ok(manifest)
}

/// Where a manifest says episode `i` is: its index, its steps, its shard and first row.
pub struct Placement {
    /// The index the record gives itself.
    pub index: usize,
    /// Actions taken (the episode has one more row).
    pub length: usize,
    /// Index into the shards.
    pub shard: usize,
    /// First row in the shard.
    pub offset: usize,
}

/// Checks that episode `i` says it is episode `i`, has at most [`MAX_EPISODE_STEPS`] steps,
/// and that its rows lie inside its shard (the same rules for every benchmark's manifest).
pub fn check_placement(i: usize, p: Placement, shards: &[ShardRecord]) -> anyhow::Result<()> {
    ensure!(p.index == i, "episode {i} says its index is {}", p.index);
    ensure!(
        p.length <= MAX_EPISODE_STEPS,
        "episode {i} claims {} steps, more than the {MAX_EPISODE_STEPS} any episode may have",
        p.length
    );
    let shard = shards.get(p.shard).ok_or_else(|| {
        anyhow::anyhow!("episode {i} is in shard {} of {}", p.shard, shards.len())
    })?;
    let end = p.offset.checked_add(p.length + 1);
    ensure!(
        end.is_some_and(|end| end <= shard.rows),
        "episode {i} needs rows {}..{} but {} has {}",
        p.offset,
        end.map_or("overflow".into(), |end| end.to_string()),
        shard.file,
        shard.rows
    );
    Ok(())
}

/// Frame size.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageSpec {
    /// Pixels per row.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Always 3 (RGB).
    pub channels: u32,
}

/// What an action is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionSpec {
    /// Components per action.
    pub dim: usize,
    /// Smallest value of each component.
    pub low: f32,
    /// Largest value of each component.
    pub high: f32,
    /// In words.
    pub meaning: String,
}

/// What a row of the `states` tensor holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateSpec {
    /// Floats per row.
    pub dim: usize,
    /// In words.
    pub layout: String,
    /// The blocks, in the order their floats appear.
    pub blocks: Vec<String>,
}

/// Where a dataset's frames come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameStorage {
    /// Shards hold every frame.
    #[default]
    Stored,
    /// Shards hold states and actions only; each frame is rendered from its state when read,
    /// bit-identical to the frame the environment produced (`data verify` checks it).
    Rendered,
}

/// One shard file.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShardRecord {
    /// File name inside the dataset directory.
    pub file: String,
    /// Rows along the first axis of every tensor.
    pub rows: usize,
}

/// One episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeRecord {
    /// Position in the dataset.
    pub index: usize,
    /// The environment seed: `reset(seed, family)` reproduces the layout and the task.
    pub seed: u64,
    /// The task family.
    pub family: Family,
    /// The task.
    pub task: Task,
    /// The instruction drawn at reset (kept even where the label is hidden).
    pub instruction: String,
    /// Whether training may use the instruction (the weak-supervision split).
    pub labeled: bool,
    /// Rank in the seeded, family-interleaved label order: the episode is labeled at label
    /// fraction `f` when `label_rank < round(f * episodes)` (see `data::split`).
    pub label_rank: usize,
    /// Actions taken.
    pub length: usize,
    /// Whether the task's success test held at the end.
    pub success: bool,
    /// Index into `shards`.
    pub shard: usize,
    /// First row in the shard.
    pub offset: usize,
}

impl EpisodeRecord {
    /// Rows the episode occupies: one per observation.
    pub fn rows(&self) -> usize {
        self.length + 1
    }
}

/// The whole manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Always [`FORMAT`].
    pub format: String,
    /// Always [`VERSION`].
    pub version: u32,
    /// Which environment: `tabletop`.
    pub benchmark: String,
    /// The code that generated it.
    pub generator_version: String,
    /// The generation seed.
    pub seed: u64,
    /// The label fraction the `labeled` flags were set for.
    pub label_fraction: f64,
    /// Frame size.
    pub image: ImageSpec,
    /// Whether shards store frames or frames are rendered from the states when read
    /// (absent in datasets written before rendering on read existed: stored).
    #[serde(default)]
    pub frames: FrameStorage,
    /// Action layout.
    pub action: ActionSpec,
    /// Control steps per second.
    pub control_hz: f32,
    /// Which blocks are on the table.
    pub block_set: BlockSet,
    /// Episode step limit.
    pub max_steps: usize,
    /// How the demonstrator behaved.
    pub oracle: OracleConfig,
    /// State layout.
    pub state: StateSpec,
    /// Shard files, in order.
    pub shards: Vec<ShardRecord>,
    /// Episodes, in order.
    pub episodes: Vec<EpisodeRecord>,
    /// Where a sliced dataset's episodes come from (`groot data slice`); absent for a
    /// generated one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<SliceSource>,
}

/// The dataset a slice was cut from.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct SliceSource {
    /// Its directory's name.
    pub dataset: String,
    /// Per episode of the slice, its index there.
    pub episodes: Vec<usize>,
}

impl Manifest {
    /// The environment configuration that replays these episodes.
    pub fn tabletop_config(&self) -> TabletopConfig {
        TabletopConfig {
            block_set: self.block_set,
            width: self.image.width,
            height: self.image.height,
            max_steps: self.max_steps,
        }
    }

    /// The action and state specs for a configuration.
    pub fn specs(config: &TabletopConfig) -> (ActionSpec, StateSpec) {
        let blocks = config.block_set.blocks();
        let action = ActionSpec {
            dim: 2,
            low: -crate::env::tabletop::MAX_ACTION,
            high: crate::env::tabletop::MAX_ACTION,
            meaning: "metres added to the effector's target (x, y), clipped to the board".into(),
        };
        let state = StateSpec {
            dim: physics::SimState::flat_len(blocks.len()),
            layout:
                "effector x, y; then per block x, y, cos yaw, sin yaw, vx, vy, angular velocity"
                    .into(),
            blocks: blocks.iter().map(|b| b.full_name()).collect(),
        };
        (action, state)
    }

    /// Reads and checks `dir/manifest.json`.
    pub fn load(dir: &Path) -> anyhow::Result<Self> {
        read_manifest(dir, "manifest", Self::validate)
    }

    /// Checks that the manifest agrees with itself.
    pub fn validate(&self) -> anyhow::Result<()> {
        check_format(&self.format, self.version)?;
        ensure!(
            self.benchmark == "tabletop",
            "unknown benchmark '{}'",
            self.benchmark
        );
        ensure!(
            (0.0..=1.0).contains(&self.label_fraction),
            "label_fraction {} is outside [0, 1]",
            self.label_fraction
        );
        ensure!(
            self.image.channels == 3,
            "images have {} channels, expected 3",
            self.image.channels
        );
        ensure!(
            self.image.width > 0 && self.image.height > 0,
            "image size is zero"
        );
        ensure!(
            self.image.width <= MAX_IMAGE_SIDE && self.image.height <= MAX_IMAGE_SIDE,
            "image size {}x{} is over the {MAX_IMAGE_SIDE}-pixel limit",
            self.image.width,
            self.image.height
        );
        for shard in &self.shards {
            check_shard_name(&shard.file)?;
        }
        let (action, state) = Self::specs(&self.tabletop_config());
        ensure!(
            self.action.dim == action.dim,
            "action dim {} is not {}",
            self.action.dim,
            action.dim
        );
        ensure!(
            self.state.dim == state.dim,
            "state dim {} is not {} for {:?}",
            self.state.dim,
            state.dim,
            self.block_set
        );
        for (i, e) in self.episodes.iter().enumerate() {
            self.validate_episode(i, e)?;
        }
        Ok(())
    }

    fn validate_episode(&self, i: usize, e: &EpisodeRecord) -> anyhow::Result<()> {
        ensure!(
            e.family == e.task.family(),
            "episode {i}: family {} but a {} task",
            e.family,
            e.task.family()
        );
        check_placement(
            i,
            Placement {
                index: e.index,
                length: e.length,
                shard: e.shard,
                offset: e.offset,
            },
            &self.shards,
        )
    }

    /// Episodes per family.
    pub fn episodes_of(&self, family: Family) -> impl Iterator<Item = &EpisodeRecord> {
        self.episodes.iter().filter(move |e| e.family == family)
    }
}
