//! Atari datasets: demonstrations of graded skill whose episode returns are the labels.
//!
//! A directory like a tabletop dataset's (docs/design.md §4.5): `manifest.json` and safetensors shards,
//! one row per observation. Frames cannot be re-rendered from a state, so shards keep them,
//! each 84 x 84 grayscale frame deflated on its own (Atari screens are mostly flat colour:
//! about 15x smaller, and any frame reads without its neighbours). Reading needs no ALE.
//!
//! Shard tensors, for `rows` rows:
//! - `frames`: U8 `[bytes]`, the deflate streams one after another;
//! - `frame_ends`: U64 `[rows]`, where each row's stream ends in `frames`;
//! - `actions`: U8 `[rows]`, an index into the game's minimal action set (0 on an
//!   episode's last row, which has no action);
//! - `rewards`: F32 `[rows]`, the reward of the action in that row.

#[cfg(feature = "atari")]
pub mod generate;
mod shard;
#[cfg(feature = "atari")]
pub mod verify;

use super::manifest::{Placement, ShardRecord, check_format, check_placement, check_shard_name};
use super::split::{check_fraction, labeled_flags};
use crate::env::Frame;
use crate::env::atari::{Game, OBSERVATION_SIDE, Players, preprocess};
use anyhow::{Context, bail, ensure};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub use shard::{AtariRows, read_range, write};

/// Names the code that generated an Atari dataset.
pub const GENERATOR_VERSION: &str = concat!("groot-atari-players/", env!("CARGO_PKG_VERSION"));
/// Bytes of one decoded frame.
pub const FRAME_BYTES: usize = (OBSERVATION_SIDE * OBSERVATION_SIDE) as usize;

/// A game's share of a dataset and the statistics its returns are normalised by.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GameRecord {
    /// The game.
    pub game: Game,
    /// ALE's numbers of its minimal action set (an action is an index into it).
    pub actions: Vec<i32>,
    /// Mean episode return over the dataset's episodes of this game.
    pub return_mean: f64,
    /// Their standard deviation (population), at least [`MIN_RETURN_STD`].
    pub return_std: f64,
    /// This game's episode cap, where it has its own (absent: the dataset's `max_steps`):
    /// a game whose strong players all outlive the common cap scores by rate alone.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_steps: Option<usize>,
}

/// `records` with no episode cap of their own, so that one cap serves every game.
pub fn one_cap(records: &[GameRecord]) -> Vec<GameRecord> {
    let uncapped = |r: &GameRecord| GameRecord {
        max_steps: None,
        ..r.clone()
    };
    records.iter().map(uncapped).collect()
}

/// The smallest standard deviation returns are divided by (a game whose every episode
/// scored the same would otherwise divide by zero).
pub const MIN_RETURN_STD: f64 = 1e-6;

impl GameRecord {
    /// (R - mean) / std.
    pub fn normalise(&self, episode_return: f64) -> f64 {
        (episode_return - self.return_mean) / self.return_std
    }

    /// The return whose normalised value is `normalised`.
    pub fn denormalise(&self, normalised: f64) -> f64 {
        normalised * self.return_std + self.return_mean
    }

    /// Its episode cap: its own, else `default` (the dataset's).
    pub fn episode_cap(&self, default: usize) -> usize {
        self.max_steps.unwrap_or(default)
    }

    /// The record of `game` with statistics over `returns`.
    pub fn from_returns(game: Game, actions: Vec<i32>, returns: &[f64]) -> Self {
        let n = returns.len().max(1) as f64;
        let mean = returns.iter().sum::<f64>() / n;
        let var = returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n;
        Self {
            game,
            actions,
            return_mean: mean,
            return_std: var.sqrt().max(MIN_RETURN_STD),
            max_steps: None,
        }
    }
}

/// One demonstration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AtariEpisode {
    /// Position in the dataset.
    pub index: usize,
    /// The environment seed (ALE's generator, the no-op count).
    pub seed: u64,
    /// The game.
    pub game: Game,
    /// The player's skill in [0, 1].
    pub skill: f32,
    /// Sum of the episode's rewards.
    #[serde(rename = "return")]
    pub episode_return: f64,
    /// The label: the return normalised by its game's statistics.
    pub normalised_return: f64,
    /// Whether training may use the label (the weak-supervision split).
    pub labeled: bool,
    /// Rank in the seeded, game-interleaved label order (see `data::split`).
    pub label_rank: usize,
    /// Actions taken.
    pub length: usize,
    /// Index into `shards`.
    pub shard: usize,
    /// First row in the shard.
    pub offset: usize,
}

impl AtariEpisode {
    /// Rows the episode occupies: one per observation.
    pub fn rows(&self) -> usize {
        self.length + 1
    }
}

/// The manifest of an Atari dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AtariManifest {
    /// Always "groot-dataset".
    pub format: String,
    /// The format version.
    pub version: u32,
    /// Always "atari".
    pub benchmark: String,
    /// The code that generated it.
    pub generator_version: String,
    /// The generation seed.
    pub seed: u64,
    /// The label fraction the `labeled` flags were set for.
    pub label_fraction: f64,
    /// Observation side (square, grayscale).
    pub image_side: u32,
    /// Emulator frames per agent step.
    pub frame_skip: usize,
    /// Sticky-action probability per emulator frame while generating.
    pub sticky: f32,
    /// Most seeded no-ops after a reset.
    pub noop_max: usize,
    /// Episode step cap of the games whose records keep none of their own.
    pub max_steps: usize,
    /// Who played Demon Attack and Name This Game (absent in the oldest datasets: the lookahead).
    #[serde(default)]
    pub players: Players,
    /// The games, with their action sets and return statistics.
    pub games: Vec<GameRecord>,
    /// Shard files, in order.
    pub shards: Vec<ShardRecord>,
    /// Episodes, in order.
    pub episodes: Vec<AtariEpisode>,
}

impl AtariManifest {
    /// Reads and checks `dir/manifest.json`.
    pub fn load(dir: &Path) -> anyhow::Result<Self> {
        super::manifest::read_manifest(dir, "Atari manifest", Self::validate)
    }

    /// The record of `game`.
    pub fn game(&self, game: Game) -> Option<&GameRecord> {
        self.games.iter().find(|g| g.game == game)
    }

    /// The episode cap of `game`'s episodes: its own, else the dataset's.
    pub fn episode_cap(&self, game: Game) -> usize {
        self.game(game)
            .map_or(self.max_steps, |g| g.episode_cap(self.max_steps))
    }

    /// Checks that the manifest agrees with itself.
    pub fn validate(&self) -> anyhow::Result<()> {
        check_format(&self.format, self.version)?;
        ensure!(
            self.benchmark == "atari",
            "benchmark is '{}', expected 'atari'",
            self.benchmark
        );
        check_fraction(self.label_fraction)?;
        ensure!(
            self.image_side == OBSERVATION_SIDE,
            "observations are {0}x{0}, expected {OBSERVATION_SIDE}x{OBSERVATION_SIDE}",
            self.image_side
        );
        for shard in &self.shards {
            check_shard_name(&shard.file)?;
        }
        for g in &self.games {
            ensure!(
                !g.actions.is_empty() && g.actions.len() <= 18,
                "{} has {} actions (ALE has 1 to 18)",
                g.game.name(),
                g.actions.len()
            );
            ensure!(
                g.return_std.is_finite()
                    && g.return_std >= MIN_RETURN_STD
                    && g.return_mean.is_finite(),
                "{}: return statistics {} +- {} are not usable",
                g.game.name(),
                g.return_mean,
                g.return_std
            );
            ensure!(
                g.max_steps != Some(0),
                "{}: an episode cap of 0 steps",
                g.game.name()
            );
        }
        for (i, e) in self.episodes.iter().enumerate() {
            self.validate_episode(i, e)?;
        }
        Ok(())
    }

    fn validate_episode(&self, i: usize, e: &AtariEpisode) -> anyhow::Result<()> {
        let Some(game) = self.game(e.game) else {
            bail!(
                "episode {i} plays {}, which the manifest's games do not list",
                e.game.name()
            );
        };
        ensure!(
            (game.normalise(e.episode_return) - e.normalised_return).abs() < 1e-6,
            "episode {i}: normalised return {} is not ({} - {}) / {}",
            e.normalised_return,
            e.episode_return,
            game.return_mean,
            game.return_std
        );
        let placement = Placement {
            index: e.index,
            length: e.length,
            shard: e.shard,
            offset: e.offset,
        };
        check_placement(i, placement, &self.shards)
    }
}

/// An opened Atari dataset.
pub struct AtariDataset {
    dir: PathBuf,
    manifest: AtariManifest,
}

/// One Atari episode in memory, frames still deflated.
#[derive(Clone, Debug)]
pub struct AtariEpisodeData {
    /// Its manifest record.
    pub record: AtariEpisode,
    /// Its rows.
    pub rows: AtariRows,
}

impl AtariDataset {
    /// Opens `dir`: reads the manifest and checks every shard's header against it.
    pub fn open(dir: &Path) -> anyhow::Result<Self> {
        let manifest = AtariManifest::load(dir)?;
        for shard in &manifest.shards {
            shard::check(&dir.join(&shard.file), shard.rows)?;
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            manifest,
        })
    }

    /// The manifest.
    pub fn manifest(&self) -> &AtariManifest {
        &self.manifest
    }

    /// The directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Number of episodes.
    pub fn len(&self) -> usize {
        self.manifest.episodes.len()
    }

    /// Whether it has no episodes.
    pub fn is_empty(&self) -> bool {
        self.manifest.episodes.is_empty()
    }

    /// Re-draws the `labeled` flags for another label fraction (nothing is written).
    pub fn with_label_fraction(mut self, fraction: f64) -> anyhow::Result<Self> {
        check_fraction(fraction)?;
        let ranks: Vec<_> = self
            .manifest
            .episodes
            .iter()
            .map(|e| e.label_rank)
            .collect();
        for (e, labeled) in self
            .manifest
            .episodes
            .iter_mut()
            .zip(labeled_flags(&ranks, fraction))
        {
            e.labeled = labeled;
        }
        self.manifest.label_fraction = fraction;
        Ok(self)
    }

    /// Episode `index`, read from its shard.
    pub fn episode(&self, index: usize) -> anyhow::Result<AtariEpisodeData> {
        let record = self
            .manifest
            .episodes
            .get(index)
            .with_context(|| {
                format!(
                    "{}: no episode {index} (it has {})",
                    self.dir.display(),
                    self.len()
                )
            })?
            .clone();
        let shard = &self.manifest.shards[record.shard];
        let rows = read_range(
            &self.dir.join(&shard.file),
            shard.rows,
            record.offset,
            record.rows(),
        )?;
        Ok(AtariEpisodeData { record, rows })
    }
}

impl AtariEpisodeData {
    /// Actions taken (one fewer than the frames).
    pub fn length(&self) -> usize {
        self.record.length
    }

    /// Observation `t` as 84 x 84 grayscale bytes.
    pub fn gray(&self, t: usize) -> anyhow::Result<Vec<u8>> {
        self.rows.frame(t)
    }

    /// Observation `t` as the RGB frame the model reads (R = G = B).
    pub fn frame(&self, t: usize) -> anyhow::Result<Frame> {
        Ok(preprocess::gray_frame(&self.gray(t)?, OBSERVATION_SIDE))
    }

    /// Action `t` (an index into the game's minimal set), for `t` in `0..length`.
    pub fn action(&self, t: usize) -> usize {
        self.rows.actions[t] as usize
    }
}

/// Whether `dir` holds an Atari dataset (its manifest says `"benchmark": "atari"`); false
/// when the manifest is missing or unreadable, so the tabletop reader reports that.
pub fn is_atari(dir: &Path) -> bool {
    #[derive(Deserialize)]
    struct Peek {
        benchmark: String,
    }
    std::fs::read_to_string(dir.join(super::manifest::MANIFEST))
        .ok()
        .and_then(|text| serde_json::from_str::<Peek>(&text).ok())
        .is_some_and(|p| p.benchmark == "atari")
}
