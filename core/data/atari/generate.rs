//! `groot gen atari`: graded players' demonstrations, in parallel and deterministically
//! from one seed, labeled with their episode's normalised return.

use super::{AtariEpisode, AtariManifest, AtariRows, GENERATOR_VERSION, GameRecord, write};
use crate::atomic::PendingDir;
use crate::data::generate::shard_name;
use crate::data::manifest::{FORMAT, MANIFEST, ShardRecord, VERSION};
use crate::data::split::{check_fraction, group_ranks, labeled_flags};
use crate::env::Environment;
use crate::env::atari::{Atari, AtariConfig, Game, OBSERVATION_SIDE, Players, RomDir, players};
use crate::seed::derive;
use anyhow::{Context, ensure};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::path::Path;

/// What to generate.
#[derive(Clone, Debug)]
pub struct AtariGenConfig {
    /// The games, dealt out in turn: episode `i` plays `games[i % games.len()]`.
    pub games: Vec<Game>,
    /// Episodes in all.
    pub episodes: usize,
    /// Fraction whose return label training may see (the paper: 0.3).
    pub label_fraction: f64,
    /// Seeds everything: ALE, no-ops, skills, players, the label split.
    pub seed: u64,
    /// The emulator and preprocessing (sticky actions 0.25 for d4rl-atari's data).
    pub env: AtariConfig,
    /// Episodes per shard file.
    pub episodes_per_shard: usize,
    /// Who plays Demon Attack and Name This Game.
    pub players: Players,
    /// Games with an episode cap of their own (the others stop at `env.max_steps`).
    pub caps: Vec<(Game, usize)>,
}

impl AtariGenConfig {
    /// d4rl-atari's settings for `games`, with ROMs from `roms`.
    pub fn new(games: Vec<Game>, episodes: usize, roms: RomDir) -> Self {
        Self {
            games,
            episodes,
            label_fraction: 0.3,
            seed: 0,
            env: AtariConfig::data(roms),
            episodes_per_shard: 50,
            players: Players::default(),
            caps: Vec::new(),
        }
    }

    /// `game`'s own episode cap, if it has one.
    fn own_cap(&self, game: Game) -> Option<usize> {
        self.caps.iter().find(|(g, _)| *g == game).map(|&(_, n)| n)
    }
}

const EPISODE_STREAM: u64 = 0xA7A2_1;
const SKILL_STREAM: u64 = 0xA7A2_2;

/// One played episode before its label is known.
struct Played {
    seed: u64,
    game: Game,
    skill: f32,
    episode_return: f64,
    actions: Vec<i32>,
    rows: AtariRows,
}

/// Plays episode `index` of the dataset.
fn play(env: &mut Atari, config: &AtariGenConfig, index: usize) -> anyhow::Result<Played> {
    let game = config.games[index % config.games.len()];
    let seed = derive(config.seed, EPISODE_STREAM, index as u64);
    let skill = players::mixed_skill(&mut ChaCha8Rng::seed_from_u64(derive(
        config.seed,
        SKILL_STREAM,
        index as u64,
    )));
    env.set_max_steps(config.own_cap(game).unwrap_or(config.env.max_steps));
    env.reset(seed, game)?;
    let mut player = players::player(config.players, game, skill, seed);
    let mut rows = AtariRows::default();
    let mut episode_return = 0.0;
    loop {
        let action = player.act(env);
        let observation = env.observation().to_vec();
        let step = env.step(&action);
        rows.push(&observation, action as u8, step.outcome.reward)?;
        episode_return += step.outcome.reward as f64;
        if step.outcome.done {
            break;
        }
    }
    rows.push(env.observation(), 0, 0.0)?;
    Ok(Played {
        seed,
        game,
        skill,
        episode_return,
        actions: env.ale_actions().to_vec(),
        rows,
    })
}

/// Generates the dataset into `out` (complete or absent: see `data::write`).
pub fn generate(
    config: &AtariGenConfig,
    out: &Path,
    force: bool,
    progress: &(dyn Fn() + Sync),
) -> anyhow::Result<AtariManifest> {
    check_fraction(config.label_fraction)?;
    ensure!(config.episodes > 0, "--episodes must be positive");
    ensure!(!config.games.is_empty(), "no games to generate");
    ensure!(
        config.episodes_per_shard > 0,
        "episodes per shard must be positive"
    );
    for game in &config.games {
        config.env.roms.rom(*game)?;
    }
    let pending = PendingDir::create(out, force, MANIFEST, "dataset")?;
    let (mut episodes, mut shards, mut played) = (Vec::new(), Vec::new(), Vec::new());
    for (k, start) in (0..config.episodes)
        .step_by(config.episodes_per_shard)
        .enumerate()
    {
        let end = (start + config.episodes_per_shard).min(config.episodes);
        let chunk = (start..end)
            .into_par_iter()
            .map_init(
                || Atari::new(config.env.clone()),
                |env, index| {
                    let episode = play(env, config, index);
                    progress();
                    episode
                },
            )
            .collect::<anyhow::Result<Vec<_>>>()?;
        let mut rows = AtariRows::default();
        for (index, p) in (start..).zip(chunk) {
            episodes.push(AtariEpisode {
                index,
                seed: p.seed,
                game: p.game,
                skill: p.skill,
                episode_return: p.episode_return,
                normalised_return: 0.0,
                labeled: false,
                label_rank: 0,
                length: p.rows.len() - 1,
                shard: k,
                offset: rows.len(),
            });
            rows.extend(p.rows);
            played.push((p.game, p.actions));
        }
        let file = shard_name(k);
        write(&rows, &pending.path().join(&file))?;
        shards.push(ShardRecord {
            file,
            rows: rows.len(),
        });
    }
    let games = game_records(config, &episodes, &played);
    label(config, &games, &mut episodes);
    let manifest = AtariManifest {
        format: FORMAT.into(),
        version: VERSION,
        benchmark: "atari".into(),
        generator_version: GENERATOR_VERSION.into(),
        seed: config.seed,
        label_fraction: config.label_fraction,
        image_side: OBSERVATION_SIDE,
        frame_skip: config.env.frame_skip,
        sticky: config.env.sticky,
        noop_max: config.env.noop_max,
        max_steps: config.env.max_steps,
        players: config.players,
        games,
        shards,
        episodes,
    };
    manifest.validate().context("the generated manifest")?;
    let json = serde_json::to_vec_pretty(&manifest).context("serialising the manifest")?;
    pending.write_file(MANIFEST, &json)?;
    pending.commit()?;
    Ok(manifest)
}

/// Each generated game's action set and return statistics.
fn game_records(
    config: &AtariGenConfig,
    episodes: &[AtariEpisode],
    played: &[(Game, Vec<i32>)],
) -> Vec<GameRecord> {
    let mut games: Vec<Game> = Vec::new();
    for game in &config.games {
        if !games.contains(game) {
            games.push(*game);
        }
    }
    games
        .into_iter()
        .filter_map(|game| {
            let actions = played.iter().find(|(g, _)| *g == game)?.1.clone();
            let returns: Vec<f64> = episodes
                .iter()
                .filter(|e| e.game == game)
                .map(|e| e.episode_return)
                .collect();
            let record = GameRecord::from_returns(game, actions, &returns);
            Some(GameRecord {
                max_steps: config.own_cap(game),
                ..record
            })
        })
        .collect()
}

/// Normalised returns, label ranks (game-interleaved) and the labeled flags.
fn label(config: &AtariGenConfig, games: &[GameRecord], episodes: &mut [AtariEpisode]) {
    let index = |game: Game| games.iter().position(|g| g.game == game).expect("listed") as u64;
    let groups: Vec<u64> = episodes.iter().map(|e| index(e.game)).collect();
    let all: Vec<u64> = (0..games.len() as u64).collect();
    let ranks = group_ranks(&groups, &all, config.seed);
    let flags = labeled_flags(&ranks, config.label_fraction);
    for ((e, rank), labeled) in episodes.iter_mut().zip(ranks).zip(flags) {
        e.normalised_return = games[index(e.game) as usize].normalise(e.episode_return);
        e.label_rank = rank;
        e.labeled = labeled;
    }
}
