//! Replaying an Atari dataset: every episode from its seed and actions, every frame and
//! reward compared with what was stored.

use super::AtariDataset;
use crate::env::Environment;
use crate::env::atari::{Atari, AtariConfig, RomDir};
use rayon::prelude::*;

/// The first row at which episode `episode` differs, and in what.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mismatch {
    /// Episode index.
    pub episode: usize,
    /// Row.
    pub row: usize,
    /// "frame" or "reward".
    pub what: &'static str,
}

/// Replays every episode with ROMs from `roms`; the episodes that differ.
pub fn replay_all(
    dataset: &AtariDataset,
    roms: RomDir,
    progress: &(dyn Fn() + Sync),
) -> anyhow::Result<Vec<Mismatch>> {
    let m = dataset.manifest();
    let config = AtariConfig {
        roms,
        frame_skip: m.frame_skip,
        sticky: m.sticky,
        noop_max: m.noop_max,
        max_steps: m.max_steps,
    };
    let found = (0..dataset.len())
        .into_par_iter()
        .map_init(
            || Atari::new(config.clone()),
            |env, index| {
                let mismatch = replay(dataset, env, index);
                progress();
                mismatch
            },
        )
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(found.into_iter().flatten().collect())
}

fn replay(
    dataset: &AtariDataset,
    env: &mut Atari,
    index: usize,
) -> anyhow::Result<Option<Mismatch>> {
    let episode = dataset.episode(index)?;
    let differs = |row, what| {
        Ok(Some(Mismatch {
            episode: index,
            row,
            what,
        }))
    };
    env.set_max_steps(dataset.manifest().episode_cap(episode.record.game));
    env.reset(episode.record.seed, episode.record.game)?;
    if episode.gray(0)? != env.observation() {
        return differs(0, "frame");
    }
    for t in 0..episode.length() {
        let step = env.step(&episode.action(t));
        if step.outcome.reward != episode.rows.rewards[t] {
            return differs(t, "reward");
        }
        if episode.gray(t + 1)? != env.observation() {
            return differs(t + 1, "frame");
        }
    }
    Ok(None)
}
