//! Datasets of demonstrations: the on-disk format, generation, the weak-label split, and
//! reading episodes back.
//!
//! A dataset is a directory holding `manifest.json` and shards `episodes-NNNNN.safetensors`.
//! Each shard concatenates whole episodes along its first axis; an episode of `length`
//! steps occupies `length + 1` rows: row `t` holds the observation before action `t`, the
//! simulator state it was rendered from, action `t`, and the reward that action earned.
//! The last row holds the final observation and state; its action and reward are zero.

pub mod atari;
pub mod dataset;
pub mod generate;
pub mod manifest;
pub mod shard;
pub mod slice;
pub mod split;
pub mod verify;

pub use dataset::{Dataset, Episode};
pub use manifest::{EpisodeRecord, Manifest};
