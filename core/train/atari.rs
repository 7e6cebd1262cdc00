//! Atari demonstrations for training (docs/design.md §3.3): segments of graded-skill episodes whose
//! label is their episode's normalised return, fed to the same objective as the tabletop's
//! (the label's latent is e(z | r) instead of e(z | w)). Reading them needs no ALE.

use anyhow::{Context, ensure};
use burn::tensor::{Bool, Device, Int, Tensor, TensorData};
use rayon::prelude::*;

use super::batch::{Batch, Demonstrations, Rows, Sampling, Segment, patch_tensor};
use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::data::atari::{AtariDataset, GameRecord};
use crate::env::Frame;
use crate::env::atari::preprocess::{Resizer, stacked_frame};
use crate::env::atari::{ALE_ACTIONS, Game, OBSERVATION_SIDE};
use crate::model::{Labels, ModelConfig};
use crate::run::GAMES_FILE;

/// The file in an Atari run directory that keeps its games' action sets and return
/// statistics and its data's episode cap, so that returns can be normalised without the
/// dataset.

/// What an Atari run keeps of its training data (`games.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainedGames {
    /// The episode cap its returns were scored under (a game with its own keeps it in its
    /// record).
    pub max_steps: usize,
    /// Each game's actions and return statistics.
    pub games: Vec<GameRecord>,
}

/// Writes the dataset's game records into the run directory.
pub fn write_games(run: &Path, dataset: &AtariDataset) -> anyhow::Result<()> {
    let kept = TrainedGames {
        max_steps: dataset.manifest().max_steps,
        games: dataset.manifest().games.clone(),
    };
    let json = serde_json::to_vec_pretty(&kept)?;
    crate::atomic::write_atomic(&run.join(GAMES_FILE), &json)
}

/// What an Atari run keeps of its games (None when it keeps nothing: a tabletop run, or one
/// trained before runs kept it).
pub fn read_games(run: &Path) -> anyhow::Result<Option<TrainedGames>> {
    let path = run.join(GAMES_FILE);
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    let games = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a list of game records", path.display()))?;
    Ok(Some(games))
}

/// Whether the run in `run` was trained on Atari data: it keeps its games (games.json), or
/// its validation.json names an Atari dataset.
pub fn is_atari_run(run: &Path) -> bool {
    if run.join(GAMES_FILE).exists() {
        return true;
    }
    let held = crate::run::HeldOut::read(run).ok().flatten();
    held.is_some_and(|h| crate::data::atari::is_atari(Path::new(&h.dataset)))
}

/// One episode in memory: its observations already resized to the model's frames.
struct Episode {
    game: Game,
    /// `rows * side * side` grayscale bytes.
    observations: Vec<u8>,
    /// ALE action numbers, one per step.
    actions: Vec<u8>,
    normalised_return: f32,
}

/// An Atari dataset's episodes held in memory for training and scoring.
pub struct AtariCorpus {
    episodes: Vec<Episode>,
    side: usize,
    sampling: Sampling,
}

impl AtariCorpus {
    /// Loads the dataset's episodes `indices` (corpus episode k is dataset episode
    /// `indices[k]`), resizing each observation to the model's `image_size`.
    pub fn load_episodes(
        dataset: &AtariDataset,
        model: &ModelConfig,
        indices: &[usize],
    ) -> anyhow::Result<Self> {
        let dir = dataset.dir().display();
        check_model(model).with_context(|| format!("{dir}: an Atari dataset"))?;
        ensure!(!indices.is_empty(), "{dir}: no episodes to load");
        let side = model.image_size;
        let resizer = Resizer::new(
            OBSERVATION_SIDE as usize,
            OBSERVATION_SIDE as usize,
            side,
            side,
        );
        let episodes: Vec<Episode> = indices
            .par_iter()
            .map(|&i| load_episode(dataset, i, &resizer))
            .collect::<anyhow::Result<_>>()?;
        let mut sampling = Sampling::default();
        for (e, &i) in episodes.iter().zip(indices) {
            sampling.push(e.actions.len(), dataset.manifest().episodes[i].labeled);
        }
        Ok(Self {
            episodes,
            side,
            sampling,
        })
    }

    /// Steps (actions) of episode `i`.
    pub fn steps(&self, i: usize) -> usize {
        self.episodes[i].actions.len()
    }

    /// The game of episode `i`.
    pub fn game(&self, i: usize) -> Game {
        self.episodes[i].game
    }

    /// Episode `i`'s normalised return (its label).
    pub fn normalised_return(&self, i: usize) -> f32 {
        self.episodes[i].normalised_return
    }

    /// The model's input frame at step `t` of episode `i` (see [`stacked_frame`]).
    pub fn frame(&self, i: usize, t: usize) -> Frame {
        let e = &self.episodes[i];
        let area = self.side * self.side;
        stacked_frame(t, self.side as u32, |k| {
            &e.observations[k * area..(k + 1) * area]
        })
    }
}

/// Refuses a model that cannot act in ALE's actions or that has tabletop-only heads.
pub fn check_model(model: &ModelConfig) -> anyhow::Result<()> {
    ensure!(
        model.action_axes == 1 && model.action_bins == ALE_ACTIONS,
        "Atari actions need action_axes = 1 and action_bins = {ALE_ACTIONS} (the config has {} and {})",
        model.action_axes,
        model.action_bins
    );
    ensure!(
        model.state_targets == 0 && !model.goal_head && !model.block_head,
        "the state, goal and block heads read tabletop states: turn them off for Atari"
    );
    ensure!(
        model.posterior_frames > 0,
        "Atari's posterior sees frames spread over the episode: set posterior_frames > 0"
    );
    Ok(())
}

fn load_episode(dataset: &AtariDataset, i: usize, resizer: &Resizer) -> anyhow::Result<Episode> {
    let data = dataset.episode(i)?;
    let game = dataset
        .manifest()
        .game(data.record.game)
        .with_context(|| format!("episode {i}: no record of its game"))?;
    let mut observations = Vec::new();
    for t in 0..data.record.rows() {
        let gray = data
            .gray(t)
            .with_context(|| format!("{}: episode {i}", dataset.dir().display()))?;
        observations.extend(resizer.resize(&gray));
    }
    let actions = (0..data.length())
        .map(|t| {
            let index = data.action(t);
            let number = game.actions.get(index).copied();
            let number = number.filter(|&a| (0..ALE_ACTIONS as i32).contains(&a));
            number.map(|a| a as u8).with_context(|| {
                format!(
                    "{}: episode {i} step {t}: action {index} is not in {}'s set",
                    dataset.dir().display(),
                    game.game.name()
                )
            })
        })
        .collect::<anyhow::Result<_>>()?;
    Ok(Episode {
        game: data.record.game,
        observations,
        actions,
        normalised_return: data.record.normalised_return as f32,
    })
}

impl Demonstrations for AtariCorpus {
    fn sampling(&self) -> &Sampling {
        &self.sampling
    }

    fn group(&self, episode: usize) -> Option<&'static str> {
        Some(self.game(episode).name())
    }

    fn discrete_action(&self, episode: usize, t: usize) -> Option<usize> {
        self.episodes[episode].actions.get(t).map(|&a| a as usize)
    }

    fn batch(
        &self,
        segments: Vec<Segment>,
        labeled: usize,
        eps: &[f32],
        time: usize,
        model: &ModelConfig,
        device: &Device,
    ) -> Batch {
        let n = segments.len();
        let mut actions = Vec::with_capacity(n * time);
        for s in &segments {
            let e = &self.episodes[s.episode];
            actions.extend((0..time).map(|t| match t < s.len {
                true => e.actions[s.start + t] as i64,
                false => 0,
            }));
        }
        let Rows { rows, valid, mask } = Rows::of(&segments, time, model, &self.sampling);
        let frames: Vec<Vec<u8>> = rows
            .par_iter()
            .map(|&(k, t)| match t {
                None => vec![0u8; self.side * self.side * 3],
                Some(t) => self.frame(segments[k].episode, t).rgb,
            })
            .collect();
        let returns: Vec<f32> = segments[..labeled]
            .iter()
            .map(|s| self.normalised_return(s.episode))
            .collect();
        Batch {
            labeled,
            patches: patch_tensor(&frames, model, device),
            posterior_frames: model.posterior_frames,
            valid: Tensor::<2, Bool>::from_data(TensorData::new(valid, [n, time]), device),
            step_mask: Tensor::from_data(TensorData::new(mask, [n, time]), device),
            actions: Tensor::<3, Int>::from_data(TensorData::new(actions, [n, time, 1]), device),
            labels: (labeled > 0).then(|| {
                Labels::Return(Tensor::from_data(
                    TensorData::new(returns, [labeled]),
                    device,
                ))
            }),
            eps: Tensor::from_data(TensorData::new(eps.to_vec(), [n, model.z_dim]), device),
            state_targets: None,
            goal_targets: None,
            moved_blocks: None,
            segments,
        }
    }
}
