//! Return-following on Atari (docs/design.md §3.3, §7.3): the agent is told a normalised return r (as a
//! return, through e(z | r), or as a reference video of an episode that scored about r,
//! through e(z | o_1:N)) and plays; what it scores, normalised by the dataset's statistics, is
//! set against r. The no-instruction baseline (the prior on the first observation) plays
//! beside it. Rollouts start from seeds of their own stream, disjoint from the data's.

use std::collections::VecDeque;

use anyhow::{Context, ensure};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::returns::{
    GameResult, Played, REFERENCE_TOLERANCE, References, ReturnInstruction, TargetResult,
};
use crate::data::atari::{AtariDataset, GameRecord};
use crate::env::atari::preprocess::{Resizer, STACK, stacked_frame};
use crate::env::atari::{Atari, AtariConfig, Game, OBSERVATION_SIDE, RomDir};
use crate::env::{Environment, Frame};
use crate::model::Agent;
use crate::model::agent::ActionDistribution;
use crate::seed::derive;

/// Seed stream of evaluation rollouts (data episodes use the generator's own stream).
const STREAM_ATARI_EVAL: u64 = 0xa7a2_1e7a;
/// Seed stream of the action draws.
const STREAM_ACTIONS: u64 = 0xa7a2_0ac7;

/// What to evaluate.
#[derive(Clone, Debug)]
pub struct ReturnEval {
    /// Where the ROMs are.
    pub roms: RomDir,
    /// Games to play.
    pub games: Vec<Game>,
    /// Desired normalised returns.
    pub targets: Vec<f64>,
    /// Rollouts per game and target.
    pub rollouts: usize,
    /// Step cap of a rollout, for games whose records keep no cap of their own: in
    /// [`evaluate_returns`] a record's own cap wins (pass [`one_cap`] records for one cap
    /// over every game); [`play_one`] plays to this cap whatever the game.
    ///
    /// [`one_cap`]: crate::data::atari::one_cap
    pub max_steps: usize,
    /// Seed of the rollouts' environment seeds and action draws.
    pub seed: u64,
    /// Act on the most probable action instead of sampling pi.
    pub greedy: bool,
}

/// Where the reference videos of a video instruction come from: a dataset and the episodes
/// of it the run never trained on.
pub type ReferenceSource<'a> = (&'a AtariDataset, &'a [usize]);

/// Plays every game under every target, `rollouts` times each, instructed by `instruction`
/// (with no instruction, `rollouts` times per game: there is no target to vary). Returns are
/// normalised by `games` (the training dataset's records), and each game is played to its
/// record's own episode cap, else to `eval.max_steps`; a video instruction takes its
/// references from `references`; `progress` sees each finished rollout.
pub fn evaluate_returns(
    agent: &Agent,
    games: &[GameRecord],
    references: Option<ReferenceSource>,
    instruction: ReturnInstruction,
    eval: &ReturnEval,
    mut progress: impl FnMut(),
) -> anyhow::Result<Vec<GameResult>> {
    ensure!(eval.rollouts > 0, "at least one rollout per target");
    ensure!(!eval.targets.is_empty(), "at least one target");
    let mut results = Vec::new();
    for (g, &game) in eval.games.iter().enumerate() {
        let record = games
            .iter()
            .find(|r| r.game == game)
            .with_context(|| format!("the run was not trained on {}", game.name()))?;
        let references = match (instruction, references) {
            (ReturnInstruction::Video, Some((dataset, held_out))) => {
                Some(References::load(agent, dataset, held_out, record)?)
            }
            (ReturnInstruction::Video, None) => {
                anyhow::bail!("video instructions need the dataset their references come from")
            }
            _ => None,
        };
        let targets: Vec<Option<f64>> = match instruction {
            ReturnInstruction::None => vec![None],
            _ => eval.targets.iter().copied().map(Some).collect(),
        };
        let mut lanes = Vec::new();
        for (t, &target) in targets.iter().enumerate() {
            for k in 0..eval.rollouts {
                let index = ((g * eval.targets.len() + t) * eval.rollouts + k) as u64;
                lanes.push(LaneSpec {
                    target,
                    group: t,
                    seed: rollout_seed(eval.seed, index),
                    reference: references
                        .as_ref()
                        .zip(target)
                        .map(|(r, target)| r.pick(target, k)),
                });
            }
        }
        let seeds: Vec<u64> = lanes.iter().map(|l| l.seed).collect();
        let z = |i: usize, first: &Frame| latent(agent, instruction, &lanes[i], &references, first);
        let capped = ReturnEval {
            max_steps: record.episode_cap(eval.max_steps),
            ..eval.clone()
        };
        let played = play(
            agent,
            game,
            &capped,
            &seeds,
            z,
            |_| {},
            |_, step| {
                if step.done {
                    progress();
                }
            },
        )?;
        let targets = targets
            .iter()
            .enumerate()
            .map(|(t, &target)| {
                let mine: Vec<usize> = (0..lanes.len()).filter(|&i| lanes[i].group == t).collect();
                let returns: Vec<f64> = mine.iter().map(|&i| played[i].episode_return).collect();
                let picked: Vec<usize> = mine.iter().filter_map(|&i| lanes[i].reference).collect();
                let of = |r: &References| -> (Vec<f64>, Vec<usize>) {
                    picked.iter().map(|&p| (r.levels[p], r.episodes[p])).unzip()
                };
                let (levels, episodes) = references.as_ref().map(of).unwrap_or_default();
                TargetResult {
                    target,
                    normalised: returns.iter().map(|&r| record.normalise(r)).collect(),
                    returns,
                    lengths: mine.iter().map(|&i| played[i].steps).collect(),
                    references: levels,
                    reference_episodes: episodes,
                }
            })
            .collect();
        results.push(GameResult::new(game, targets));
    }
    Ok(results)
}

/// The environment seed of rollout `index` of an evaluation seeded `seed` (rollouts are
/// numbered game by game, target by target).
pub fn rollout_seed(seed: u64, index: u64) -> u64 {
    derive(seed, STREAM_ATARI_EVAL, index)
}

/// One rollout to play: its target (and which of the targets it is), its environment seed,
/// its reference (video).
struct LaneSpec {
    target: Option<f64>,
    group: usize,
    seed: u64,
    reference: Option<usize>,
}

impl References {
    /// The posteriors of `dataset`'s episodes of `record`'s game among `held_out`, each
    /// levelled by `record` (the run's normalisation, whatever dataset they come from: a
    /// set of new episodes normalised by its own few would sit on another scale).
    pub fn load(
        agent: &Agent,
        dataset: &AtariDataset,
        held_out: &[usize],
        record: &GameRecord,
    ) -> anyhow::Result<Self> {
        let game = record.game;
        let episodes: Vec<usize> = held_out
            .iter()
            .copied()
            .filter(|&i| {
                dataset
                    .manifest()
                    .episodes
                    .get(i)
                    .is_some_and(|e| e.game == game)
            })
            .collect();
        ensure!(
            !episodes.is_empty(),
            "{}: no held-out {} episode to take a reference video from",
            dataset.dir().display(),
            game.name()
        );
        let mut references = Self::embed(agent, dataset, &episodes, || {})?;
        let raw = |i: usize| dataset.manifest().episodes[i].episode_return;
        references.levels = episodes.iter().map(|&i| record.normalise(raw(i))).collect();
        Ok(references)
    }

    /// The reference of rollout `k` at `target`: the k-th (cyclically) of the episodes within
    /// the tolerance, or, when none is, of those at the nearest level (every episode of the
    /// nearest return: Pong's returns are whole points, 0.16 of a standard deviation apart).
    pub fn pick(&self, target: f64, k: usize) -> usize {
        let gap = |i: usize| (self.levels[i] - target).abs();
        let nearest = (0..self.levels.len())
            .map(gap)
            .fold(f64::INFINITY, f64::min);
        let within = REFERENCE_TOLERANCE.max(nearest + 1e-9);
        let close: Vec<usize> = (0..self.levels.len())
            .filter(|&i| gap(i) <= within)
            .collect();
        close[k % close.len()]
    }
}

/// One running rollout.
struct Lane {
    env: Atari,
    /// The observation now, as ALE gives it (84 x 84).
    raw: Vec<u8>,
    history: VecDeque<Vec<u8>>,
    episode_return: f64,
    rng: ChaCha8Rng,
}

impl Lane {
    /// The model's input now: the last [`STACK`] observations in the colour channels.
    fn frame(&self, side: usize) -> Frame {
        let t = self.history.len() - 1;
        stacked_frame(t, side as u32, |k| self.history[k].as_slice())
    }

    fn observe(&mut self, observation: &[u8], resizer: &Resizer) {
        if self.history.len() == STACK {
            self.history.pop_front();
        }
        self.history.push_back(resizer.resize(observation));
    }
}

/// How a rollout ended.
#[derive(Clone, Copy, Debug, Default)]
pub struct Ended {
    pub episode_return: f64,
    /// Steps it lasted.
    pub steps: usize,
}

/// What one step of a rollout did.
struct Step<'a> {
    /// The observation acted on (84 x 84 grayscale).
    observation: &'a [u8],
    /// The action taken, in ALE's numbers.
    action: i32,
    /// Its reward.
    reward: f32,
    /// The observation after it.
    next: &'a [u8],
    /// Whether the episode ended with it.
    done: bool,
}

/// One lane's step about to be taken, as [`play_watched`] shows it: the lane's emulator
/// (before the action), the policy there, the game's minimal set in ALE's numbers and the
/// action drawn from the policy.
pub struct Watched<'a> {
    pub lane: usize,
    pub env: &'a mut Atari,
    pub policy: &'a ActionDistribution,
    pub allowed: &'a [usize],
    pub action: usize,
}

/// Plays one rollout per seed of `game` as the evaluation plays them, lane i acting on
/// `z(i, first frame)`, and lets `watch` look at every step before it is taken (a script
/// may ask the emulator what it would do there). How each lane ended.
pub fn play_watched(
    agent: &Agent,
    game: Game,
    eval: &ReturnEval,
    seeds: &[u64],
    z: impl Fn(usize, &Frame) -> anyhow::Result<Vec<f32>>,
    watch: impl FnMut(Watched),
) -> anyhow::Result<Vec<Ended>> {
    play(agent, game, eval, seeds, z, watch, |_, _| {})
}

/// Plays one rollout per seed of `game` together (one batched policy forward per step),
/// lane i acting on `z(i, first frame)`; `watch` sees every step before it is taken,
/// `record` after. How each ended.
fn play(
    agent: &Agent,
    game: Game,
    eval: &ReturnEval,
    seeds: &[u64],
    z: impl Fn(usize, &Frame) -> anyhow::Result<Vec<f32>>,
    mut watch: impl FnMut(Watched),
    mut record: impl FnMut(usize, Step),
) -> anyhow::Result<Vec<Ended>> {
    let side = agent.config().image_size;
    let resizer = Resizer::new(
        OBSERVATION_SIDE as usize,
        OBSERVATION_SIDE as usize,
        side,
        side,
    );
    let config = AtariConfig {
        roms: eval.roms.clone(),
        frame_skip: 4,
        sticky: 0.0,
        noop_max: 30,
        max_steps: eval.max_steps,
    };
    let mut running = Vec::with_capacity(seeds.len());
    for &seed in seeds {
        let mut env = Atari::new(config.clone());
        env.reset(seed, game)?;
        let raw = env.observation().to_vec();
        let mut lane = Lane {
            raw: Vec::new(),
            history: VecDeque::new(),
            episode_return: 0.0,
            rng: ChaCha8Rng::seed_from_u64(derive(eval.seed, STREAM_ACTIONS, seed)),
            env,
        };
        lane.observe(&raw, &resizer);
        lane.raw = raw;
        running.push(lane);
    }
    let zs = running
        .iter()
        .enumerate()
        .map(|(i, lane)| z(i, &lane.frame(side)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut batch = agent.lanes(&zs)?;
    // Every lane plays the same game: one minimal set, in ALE's numbers.
    let allowed: Vec<usize> = running[0]
        .env
        .ale_actions()
        .iter()
        .map(|&a| a as usize)
        .collect();
    let mut alive: Vec<usize> = (0..seeds.len()).collect();
    let mut ended = vec![Ended::default(); seeds.len()];
    while !alive.is_empty() {
        let frames: Vec<Frame> = alive.iter().map(|&i| running[i].frame(side)).collect();
        let refs: Vec<&Frame> = frames.iter().collect();
        let distributions = batch.step(&refs)?;
        let mut keep = Vec::new();
        for (row, (&i, d)) in alive.iter().zip(&distributions).enumerate() {
            let lane = &mut running[i];
            let number = d.choose_among(&allowed, eval.greedy, &mut lane.rng);
            let index = allowed
                .iter()
                .position(|&a| a == number)
                .expect("an allowed action");
            watch(Watched {
                lane: i,
                env: &mut lane.env,
                policy: d,
                allowed: &allowed,
                action: number,
            });
            let transition = lane.env.step(&index);
            let (reward, done) = (transition.outcome.reward, transition.outcome.done);
            lane.episode_return += reward as f64;
            let observation = lane.env.observation().to_vec();
            record(
                i,
                Step {
                    observation: &lane.raw,
                    action: number as i32,
                    reward,
                    next: &observation,
                    done,
                },
            );
            lane.observe(&observation, &resizer);
            lane.raw = observation;
            ended[i].steps += 1;
            if done {
                ended[i].episode_return = lane.episode_return;
            } else {
                keep.push(row);
            }
        }
        alive = keep.iter().map(|&row| alive[row]).collect();
        batch.keep(&keep);
    }
    Ok(ended)
}

/// Plays one rollout of `game` from environment `seed`, acting on `z` (the prior of the
/// first observation when None), as `evaluate_returns` plays each of its rollouts (the
/// `index`-th of an evaluation is seeded [`rollout_seed`]`(eval.seed, index)`), to at most
/// `eval.max_steps` steps (give it the game's own cap for the evaluation's); `on_step` sees
/// each step taken.
pub fn play_one(
    agent: &Agent,
    game: Game,
    z: Option<Vec<f32>>,
    eval: &ReturnEval,
    seed: u64,
    mut on_step: impl FnMut(),
) -> anyhow::Result<Played> {
    let mut played = Played::default();
    let z = |_: usize, first: &Frame| match &z {
        Some(z) => Ok(z.clone()),
        None => Ok(agent.encode_prior(first)?.mu),
    };
    let mut last = Vec::new();
    let ended = play(
        agent,
        game,
        eval,
        &[seed],
        z,
        |_| {},
        |_, step| {
            on_step();
            played.observations.push(step.observation.to_vec());
            played.actions.push(step.action);
            played.rewards.push(step.reward);
            if step.done {
                last = step.next.to_vec();
            }
        },
    )?;
    played.observations.push(last);
    played.episode_return = ended[0].episode_return;
    Ok(played)
}

/// The latent mean a lane acts on.
fn latent(
    agent: &Agent,
    instruction: ReturnInstruction,
    spec: &LaneSpec,
    references: &Option<References>,
    first: &Frame,
) -> anyhow::Result<Vec<f32>> {
    Ok(match instruction {
        ReturnInstruction::Return => {
            agent
                .encode_return(spec.target.expect("a target per lane") as f32)
                .mu
        }
        ReturnInstruction::Video => {
            let refs = references.as_ref().expect("video references are loaded");
            refs.latents[spec.reference.expect("a reference per lane")].clone()
        }
        ReturnInstruction::None => agent.encode_prior(first)?.mu,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn references(levels: Vec<f64>) -> References {
        References {
            episodes: (0..levels.len()).collect(),
            games: vec![Game::Pong; levels.len()],
            latents: vec![Vec::new(); levels.len()],
            levels,
        }
    }

    #[test]
    fn references_cycle_within_the_tolerance_else_through_every_nearest_one() {
        let refs = references(vec![-1.02, -0.08, 0.97, -0.08, 1.04, 0.5, 0.3]);
        let picks = |target: f64| (0..4).map(|k| refs.pick(target, k)).collect::<Vec<_>>();
        assert_eq!(picks(-1.0), [0, 0, 0, 0]);
        assert_eq!(picks(1.0), [2, 4, 2, 4]);
        assert_eq!(picks(0.0), [1, 3, 1, 3], "none within 0.05: both at 0.08");
        assert_eq!(picks(0.36), [6, 6, 6, 6], "the nearest alone");
    }
}
