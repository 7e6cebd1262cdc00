//! `groot gen tabletop`: oracle demonstrations written as a dataset, in parallel and
//! deterministically from one seed.

use super::manifest::{
    EpisodeRecord, FORMAT, FrameStorage, GENERATOR_VERSION, ImageSpec, MANIFEST, Manifest,
    ShardRecord, VERSION,
};
use super::shard::{RowShape, Rows};
use super::split::{check_fraction, label_ranks, labeled_flags};
use crate::atomic::PendingDir;
use crate::env::Environment;
use crate::env::tabletop::oracle::{Oracle, OracleConfig};
use crate::env::tabletop::physics::CONTROL_HZ;
use crate::env::tabletop::tasks::{Family, Task};
use crate::env::tabletop::{Tabletop, TabletopConfig, TaskSpec};
use crate::seed::{derive, mix};
use anyhow::{Context, ensure};
use rayon::prelude::*;
use std::path::Path;

/// Oracle attempts per episode before generation gives up.
const MAX_ATTEMPTS: u64 = 50;

/// What to generate.
#[derive(Clone, Debug, PartialEq)]
pub struct GenConfig {
    /// Episodes in the dataset.
    pub episodes: usize,
    /// Fraction of each family whose instruction is visible to training.
    pub label_fraction: f64,
    /// Seeds everything: layouts, tasks, instructions, oracle noise and the label split.
    pub seed: u64,
    /// The environment.
    pub tabletop: TabletopConfig,
    /// The demonstrator.
    pub oracle: OracleConfig,
    /// Families, taken in turn: episode `i` is of `families[i % len]`.
    pub families: Vec<Family>,
    /// Episodes per shard file.
    pub episodes_per_shard: usize,
    /// Whether shards store frames or only states (frames rendered when read).
    pub frames: FrameStorage,
}

impl Default for GenConfig {
    fn default() -> Self {
        Self {
            episodes: 1000,
            label_fraction: 0.5,
            seed: 0,
            tabletop: TabletopConfig::default(),
            oracle: OracleConfig::default(),
            families: Family::ALL.to_vec(),
            episodes_per_shard: 100,
            frames: FrameStorage::Stored,
        }
    }
}

/// One demonstration, before it is placed in a shard.
pub struct Demonstration {
    /// Environment seed.
    pub seed: u64,
    /// The task.
    pub task: Task,
    /// The instruction.
    pub instruction: String,
    /// Its rows: observations, states, actions, rewards.
    pub rows: Rows,
}

impl Demonstration {
    /// Actions taken.
    pub fn length(&self) -> usize {
        self.rows.len() - 1
    }
}

/// The environment seed of attempt `attempt` at episode `index` of a dataset seeded `seed`.
pub fn episode_seed(seed: u64, index: usize, attempt: u64) -> u64 {
    derive(seed, index as u64, attempt)
}

/// Runs the oracle from `seed`; `Some` when it succeeds within the step limit.
pub fn demonstrate(
    env: &mut Tabletop,
    oracle: OracleConfig,
    family: Family,
    seed: u64,
) -> anyhow::Result<Option<Demonstration>> {
    let mut frame = env.reset(seed, TaskSpec::Family(family))?;
    let mut oracle = Oracle::new(oracle, mix(seed));
    let mut rows = Rows::default();
    let success = loop {
        let state = env.scene().state.to_flat();
        let action = oracle.act(env);
        let transition = env.step(&action);
        rows.extend(Rows {
            frames: std::mem::replace(&mut frame, transition.observation).rgb,
            actions: action.to_vec(),
            rewards: vec![transition.outcome.reward],
            states: state,
        });
        if transition.outcome.done {
            break transition.outcome.success;
        }
    };
    rows.extend(Rows {
        frames: frame.rgb,
        actions: vec![0.0; 2],
        rewards: vec![0.0],
        states: env.scene().state.to_flat(),
    });
    Ok(success.then(|| Demonstration {
        seed,
        task: env.task().clone(),
        instruction: env.instruction().to_string(),
        rows,
    }))
}

/// The first successful attempt at episode `index`.
fn episode(env: &mut Tabletop, config: &GenConfig, index: usize) -> anyhow::Result<Demonstration> {
    let family = config.families[index % config.families.len()];
    for attempt in 0..MAX_ATTEMPTS {
        let seed = episode_seed(config.seed, index, attempt);
        if let Some(demo) = demonstrate(env, config.oracle, family, seed)? {
            return Ok(demo);
        }
    }
    anyhow::bail!("the oracle failed {MAX_ATTEMPTS} {family} episodes in a row at episode {index}")
}

/// Shard file name for shard `k`.
pub fn shard_name(k: usize) -> String {
    format!("episodes-{k:05}.safetensors")
}

/// The most episodes one dataset may hold (100,000 take 7 minutes and 805 MB).
pub const MAX_EPISODES: usize = 10_000_000;

/// Generates the dataset into `out`, calling `progress` after each episode.
pub fn generate(
    config: &GenConfig,
    out: &Path,
    force: bool,
    progress: &(dyn Fn() + Sync),
) -> anyhow::Result<Manifest> {
    check_fraction(config.label_fraction)?;
    ensure!(
        (1..=MAX_EPISODES).contains(&config.episodes),
        "--episodes {} is outside 1..={MAX_EPISODES}",
        config.episodes
    );
    ensure!(!config.families.is_empty(), "no task families to generate");
    ensure!(
        config.episodes_per_shard > 0,
        "episodes per shard must be positive"
    );
    Tabletop::new(config.tabletop.clone()).context("the environment configuration")?;
    let pending = PendingDir::create(out, force, crate::data::manifest::MANIFEST, "dataset")?;
    let (action, state) = Manifest::specs(&config.tabletop);
    let shape = RowShape {
        width: config.tabletop.width as usize,
        height: config.tabletop.height as usize,
        action_dim: action.dim,
        state_dim: state.dim,
        frames: config.frames == FrameStorage::Stored,
    };
    let mut episodes = Vec::with_capacity(config.episodes);
    let mut shards = Vec::new();
    for (k, start) in (0..config.episodes)
        .step_by(config.episodes_per_shard)
        .enumerate()
    {
        let end = (start + config.episodes_per_shard).min(config.episodes);
        let demos = (start..end)
            .into_par_iter()
            .map_init(
                || Tabletop::new(config.tabletop.clone()).expect("checked above"),
                |env, index| {
                    let demo = episode(env, config, index);
                    progress();
                    demo
                },
            )
            .collect::<anyhow::Result<Vec<_>>>()?;
        let mut rows = Rows::default();
        for (index, demo) in (start..).zip(demos) {
            episodes.push(EpisodeRecord {
                index,
                seed: demo.seed,
                family: demo.task.family(),
                task: demo.task.clone(),
                instruction: demo.instruction.clone(),
                labeled: false,
                label_rank: 0,
                length: demo.length(),
                success: true,
                shard: k,
                offset: rows.len(),
            });
            let mut demo_rows = demo.rows;
            if !shape.frames {
                demo_rows.frames = Vec::new();
            }
            rows.extend(demo_rows);
        }
        let file = shard_name(k);
        rows.write(&pending.path().join(&file), shape)?;
        shards.push(ShardRecord {
            file,
            rows: rows.len(),
        });
    }
    let families: Vec<Family> = episodes.iter().map(|e| e.family).collect();
    let ranks = label_ranks(&families, config.seed);
    let flags = labeled_flags(&ranks, config.label_fraction);
    for ((e, rank), labeled) in episodes.iter_mut().zip(ranks).zip(flags) {
        e.label_rank = rank;
        e.labeled = labeled;
    }
    let manifest = Manifest {
        format: FORMAT.into(),
        version: VERSION,
        benchmark: "tabletop".into(),
        generator_version: GENERATOR_VERSION.into(),
        seed: config.seed,
        label_fraction: config.label_fraction,
        image: ImageSpec {
            width: config.tabletop.width,
            height: config.tabletop.height,
            channels: 3,
        },
        frames: config.frames,
        action,
        control_hz: CONTROL_HZ,
        block_set: config.tabletop.block_set,
        max_steps: config.tabletop.max_steps,
        oracle: config.oracle,
        state,
        shards,
        episodes,
        source: None,
    };
    manifest.validate().context("the generated manifest")?;
    let json = serde_json::to_vec_pretty(&manifest).context("serialising the manifest")?;
    pending.write_file(MANIFEST, &json)?;
    pending.commit()?;
    Ok(manifest)
}
