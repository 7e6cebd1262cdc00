//! Replays stored episodes from their seeds and actions and compares every frame and state.

use super::dataset::Dataset;
use crate::env::Environment;
use crate::env::tabletop::{Tabletop, TaskSpec};
use rayon::prelude::*;

/// Where a replay first disagreed with the stored episode.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mismatch {
    /// The episode.
    pub episode: usize,
    /// The first row that differs.
    pub row: usize,
    /// What differed.
    pub what: &'static str,
}

/// Replays episode `index`; `None` when every frame, state and reward matches bit for bit.
pub fn replay_episode(
    env: &mut Tabletop,
    dataset: &Dataset,
    index: usize,
) -> anyhow::Result<Option<Mismatch>> {
    let episode = dataset.episode(index)?;
    let record = &episode.record;
    let mismatch = |row, what| {
        Ok(Some(Mismatch {
            episode: index,
            row,
            what,
        }))
    };
    let first = env.reset(record.seed, TaskSpec::Family(record.family))?;
    if *env.task() != record.task || env.instruction() != record.instruction {
        return mismatch(0, "task");
    }
    if first != episode.frame(0) {
        return mismatch(0, "frame");
    }
    for t in 0..record.length {
        if env.scene().state.to_flat() != episode.state(t)?.to_flat() {
            return mismatch(t, "state");
        }
        let transition = env.step(&episode.action(t));
        if transition.observation != episode.frame(t + 1) {
            return mismatch(t + 1, "frame");
        }
        if transition.outcome.reward != episode.rows.rewards[t] {
            return mismatch(t, "reward");
        }
        if transition.outcome.done != (t + 1 == record.length) {
            return mismatch(t + 1, "episode end");
        }
    }
    if env.scene().state.to_flat() != episode.state(record.length)?.to_flat() {
        return mismatch(record.length, "state");
    }
    Ok(None)
}

/// Replays every episode in parallel, calling `progress` after each; returns the mismatches.
pub fn replay_all(
    dataset: &Dataset,
    progress: &(dyn Fn() + Sync),
) -> anyhow::Result<Vec<Mismatch>> {
    let config = dataset.manifest().tabletop_config();
    Tabletop::new(config.clone())?;
    let results = (0..dataset.len())
        .into_par_iter()
        .map_init(
            || Tabletop::new(config.clone()).expect("checked above"),
            |env, index| {
                let result = replay_episode(env, dataset, index);
                progress();
                result
            },
        )
        .collect::<anyhow::Result<Vec<_>>>()?;
    Ok(results.into_iter().flatten().collect())
}
