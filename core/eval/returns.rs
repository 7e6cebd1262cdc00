//! Results of return-following on Atari (see `eval::atari`, which plays them under the
//! `atari` feature): plain data, so tables and plots read them without ALE. Also the
//! reference episodes a video instruction is drawn from, which need no ALE either.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::stats::{mean_and_error, spearman, spearman_interval};
use crate::data::atari::AtariDataset;
use crate::env::Frame;
use crate::env::atari::Game;
use crate::model::Agent;
use crate::train::AtariCorpus;

/// A reference episode is "of level r" when its normalised return is within this of r.
pub const REFERENCE_TOLERANCE: f64 = 0.05;

/// How the desired level is given.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReturnInstruction {
    /// The normalised return itself, through e(z | r).
    Return,
    /// A held-out episode whose normalised return is within [`REFERENCE_TOLERANCE`] of it.
    Video,
    /// Nothing: the prior e(z | o_1) on the rollout's first observation.
    None,
}

impl ReturnInstruction {
    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Self::Return => "return",
            Self::Video => "video",
            Self::None => "none",
        }
    }
}

/// The rollouts of one game under one target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetResult {
    /// The desired normalised return; None for the no-instruction baseline, which is
    /// played once per game.
    pub target: Option<f64>,
    /// Raw episode returns.
    pub returns: Vec<f64>,
    /// The same, normalised by the dataset's statistics of the game.
    pub normalised: Vec<f64>,
    /// For video: the reference episodes' normalised returns, one per rollout.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub references: Vec<f64>,
    /// For video: the dataset index of each rollout's reference episode (empty in results
    /// written before they were kept), so a cell's distinct references can be counted.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub reference_episodes: Vec<usize>,
    /// Steps each rollout lasted (empty in results written before they were kept).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lengths: Vec<usize>,
}

/// One game's rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GameResult {
    /// The game.
    pub game: Game,
    /// One result per target.
    pub targets: Vec<TargetResult>,
    /// Spearman's correlation between target and achieved normalised return over every
    /// rollout of the game (None when undefined: no targets, or every rollout scored alike).
    pub spearman: Option<f64>,
}

impl GameResult {
    /// The rows of `game`, with Spearman's correlation over them.
    pub fn new(game: Game, targets: Vec<TargetResult>) -> Self {
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for t in &targets {
            if let Some(target) = t.target {
                x.extend(std::iter::repeat_n(target, t.normalised.len()));
                y.extend(&t.normalised);
            }
        }
        Self {
            game,
            targets,
            spearman: spearman(&x, &y),
        }
    }
}

/// Bootstrap resamples behind [`GameResult::spearman_interval`].
const SPEARMAN_RESAMPLES: usize = 2000;

impl GameResult {
    /// A 95% interval of [`GameResult::spearman`]: each target's rollouts redrawn with
    /// replacement (see [`spearman_interval`]), seeded, so a table prints it the same twice.
    pub fn spearman_interval(&self) -> Option<[f64; 2]> {
        let groups: Vec<(f64, &[f64])> = self
            .targets
            .iter()
            .filter_map(|t| Some((t.target?, t.normalised.as_slice())))
            .collect();
        spearman_interval(&groups, SPEARMAN_RESAMPLES, 0)
    }
}

impl TargetResult {
    /// Mean achieved normalised return and its standard error.
    pub fn achieved(&self) -> (f64, f64) {
        mean_and_error(&self.normalised)
    }

    /// Mean steps a rollout lasted, when they were kept.
    pub fn mean_length(&self) -> Option<f64> {
        let n = self.lengths.len();
        (n > 0).then(|| self.lengths.iter().sum::<usize>() as f64 / n as f64)
    }

    /// How many distinct reference episodes the rollouts followed, when they were kept.
    pub fn distinct_references(&self) -> Option<usize> {
        let mut episodes = self.reference_episodes.clone();
        episodes.sort_unstable();
        episodes.dedup();
        (!episodes.is_empty()).then_some(episodes.len())
    }

    /// "-1.07 ± 0.02 (412 steps, 3 refs)": the mean achieved normalised return, its standard
    /// error and, when kept, the rollouts' mean length and how many distinct reference
    /// episodes they followed (a cell of one or two references is an anecdote).
    pub fn summary(&self) -> String {
        let (mean, error) = self.achieved();
        let notes: Vec<String> = [
            self.mean_length().map(|steps| format!("{steps:.0} steps")),
            self.distinct_references().map(|n| match n {
                1 => "1 ref".to_string(),
                n => format!("{n} refs"),
            }),
        ]
        .into_iter()
        .flatten()
        .collect();
        if notes.is_empty() {
            format!("{mean:+.2} ± {error:.2}")
        } else {
            format!("{mean:+.2} ± {error:.2} ({})", notes.join(", "))
        }
    }
}

/// One column of a return table: an instruction's results over every game.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReturnColumn {
    /// How the level was given.
    pub instruction: ReturnInstruction,
    /// One entry per game.
    pub games: Vec<GameResult>,
}

/// One rollout as a person watches it: every observation (84 x 84 grayscale, the last one
/// after the final action), action and reward.
#[derive(Clone, Debug, Default)]
pub struct Played {
    /// Observation t, `steps + 1` of them.
    pub observations: Vec<Vec<u8>>,
    /// The action taken at observation t, in ALE's numbers.
    pub actions: Vec<i32>,
    /// Its reward.
    pub rewards: Vec<f32>,
    /// The episode's return.
    pub episode_return: f64,
}

/// Reference episodes, their levels and their video latents' means.
pub struct References {
    /// Dataset episodes.
    pub episodes: Vec<usize>,
    /// Their games.
    pub games: Vec<Game>,
    /// Their normalised returns.
    pub levels: Vec<f64>,
    /// e(z | o_1:N) of each whole episode: its mean.
    pub latents: Vec<Vec<f32>>,
}

impl References {
    /// The video latents of dataset `episodes`, each through the frames the posterior saw
    /// in training; `tick` sees each one embedded.
    pub fn embed(
        agent: &Agent,
        dataset: &AtariDataset,
        episodes: &[usize],
        mut tick: impl FnMut(),
    ) -> anyhow::Result<Self> {
        let corpus = AtariCorpus::load_episodes(dataset, agent.config(), episodes)?;
        let mut latents = Vec::new();
        for k in 0..episodes.len() {
            let steps = corpus.steps(k);
            let frames: Vec<Frame> = (0..=steps).map(|t| corpus.frame(k, t)).collect();
            latents.push(agent.encode_video(&frames)?.mu);
            tick();
        }
        Ok(Self {
            episodes: episodes.to_vec(),
            games: (0..episodes.len()).map(|k| corpus.game(k)).collect(),
            levels: (0..episodes.len())
                .map(|k| corpus.normalised_return(k) as f64)
                .collect(),
            latents,
        })
    }
}

/// An imitator's level is that of a random episode within this of its target (or of the
/// three nearest, when fewer are).
pub const IMITATOR_LEVEL: f64 = 0.15;
/// ... and it achieves the level of a random episode within this of that episode's skill.
pub const IMITATOR_SKILL: f64 = 0.03;

/// Spearman's correlation between target and achieved level that copying skill alone
/// reaches on a game's episodes, given as (skill, normalised return) pairs. Told r, the
/// imitator plays at the skill of a random episode of level r ([`IMITATOR_LEVEL`]) and
/// achieves the level of a random episode of nearly that skill ([`IMITATOR_SKILL`]): the
/// data's own luck at that skill. `rollouts` a target, as `groot eval`'s; the mean over
/// `draws` seeded draws. What a game's return says of how it was played, in the evaluation's
/// terms: an agent that copies only the skill a level's episodes show can expect no more;
/// one that also reads the score as it plays can. None without episodes or draws.
pub fn skill_imitator(
    episodes: &[(f64, f64)],
    targets: &[f64],
    rollouts: usize,
    draws: usize,
    seed: u64,
) -> Option<f64> {
    if episodes.is_empty() || draws == 0 {
        return None;
    }
    let of_level = |t: f64| {
        let gap = |i: &usize| (episodes[*i].1 - t).abs();
        let mut order: Vec<usize> = (0..episodes.len()).collect();
        order.sort_by(|a, b| gap(a).total_cmp(&gap(b)));
        order.truncate(
            order
                .iter()
                .filter(|i| gap(i) <= IMITATOR_LEVEL)
                .count()
                .max(3),
        );
        order
    };
    // The levels of the episodes alike in skill to each of a target's episodes, found once.
    let alike = |i: usize| -> Vec<f64> {
        let skill = episodes[i].0;
        let near = episodes
            .iter()
            .filter(|e| (e.0 - skill).abs() <= IMITATOR_SKILL);
        near.map(|e| e.1).collect()
    };
    let pools: Vec<Vec<Vec<f64>>> = targets
        .iter()
        .map(|&t| of_level(t).into_iter().map(alike).collect())
        .collect();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut total = 0.0;
    for _ in 0..draws {
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for (&t, pool) in targets.iter().zip(&pools) {
            for _ in 0..rollouts {
                let alike = &pool[rng.random_range(0..pool.len())];
                x.push(t);
                y.push(alike[rng.random_range(0..alike.len())]);
            }
        }
        total += spearman(&x, &y).unwrap_or(0.0);
    }
    Some(total / draws as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rollouts(lengths: Vec<usize>) -> TargetResult {
        TargetResult {
            target: Some(1.0),
            returns: vec![10.0, 30.0],
            normalised: vec![-1.0, 0.5],
            references: Vec::new(),
            reference_episodes: Vec::new(),
            lengths,
        }
    }

    #[test]
    fn a_summary_gives_the_mean_length_only_when_lengths_were_kept() {
        assert_eq!(
            rollouts(vec![300, 524]).summary(),
            "-0.25 ± 0.75 (412 steps)"
        );
        assert_eq!(rollouts(Vec::new()).summary(), "-0.25 ± 0.75");
        let followed = TargetResult {
            reference_episodes: vec![7, 3, 7],
            ..rollouts(Vec::new())
        };
        assert_eq!(followed.summary(), "-0.25 ± 0.75 (2 refs)");
        let both = TargetResult {
            reference_episodes: vec![7, 7],
            ..rollouts(vec![300, 524])
        };
        assert_eq!(both.summary(), "-0.25 ± 0.75 (412 steps, 1 ref)");
        let old = r#"{"target":1.0,"returns":[10.0],"normalised":[-1.0]}"#;
        let read: TargetResult = serde_json::from_str(old).unwrap();
        assert!(
            read.lengths.is_empty() && read.reference_episodes.is_empty(),
            "results written before lengths and reference episodes still read"
        );
    }
    /// Skills spread evenly over [0, 1], with levels `level(skill, k)`.
    fn episodes(level: impl Fn(f64, usize) -> f64) -> Vec<(f64, f64)> {
        (0..300)
            .map(|k| {
                let skill = k as f64 / 299.0;
                (skill, level(skill, k))
            })
            .collect()
    }

    #[test]
    fn a_skill_imitator_follows_a_return_that_skill_sets_and_not_one_it_does_not() {
        let targets = [-1.0, 0.0, 1.0];
        let set = episodes(|skill, _| (skill - 0.5) * 3.46);
        let rho = skill_imitator(&set, &targets, 20, 50, 0).unwrap();
        assert!(rho > 0.85, "a return skill sets: {rho}");
        // The same levels, dealt to the skills in a scrambled order.
        let luck = episodes(|_, k| (((k * 7919) % 300) as f64 / 299.0 - 0.5) * 3.46);
        let rho = skill_imitator(&luck, &targets, 20, 50, 0).unwrap();
        assert!(rho.abs() < 0.15, "a return skill does not set: {rho}");
        assert_eq!(skill_imitator(&[], &targets, 20, 50, 0), None);
    }
}
