//! `groot rollout --ckpt ATARI_RUN`: one episode of a game, the agent told a desired
//! normalised return (or nothing), written as a GIF of its 84 x 84 observations, with the
//! return it reached.

use std::path::{Path, PathBuf};

use anyhow::Context;
use groot_core::env::atari::preprocess::gray_frame;
use groot_core::env::atari::{Game, OBSERVATION_SIDE, RomDir};
use groot_core::eval::atari::{ReturnEval, play_one};
use groot_core::model::Agent;
use groot_core::run::GAMES_FILE;
use groot_core::train::atari::read_games;
use image::{RgbImage, imageops};

use crate::clip::write_gif;

/// Frames per second of the GIF: the agent's 15 steps per emulated second (frame skip 4).
const FPS: f32 = 15.0;

/// What one Atari rollout plays.
pub struct AtariRollout {
    /// The game (default: the run's first).
    pub game: Option<String>,
    /// The desired normalised return; None tells the agent nothing (the prior).
    pub target: Option<f64>,
    /// Environment seed, and the seed of the action draws.
    pub seed: u64,
    /// Act on the most probable action.
    pub greedy: bool,
    /// Step cap (default: the run's data's episode cap).
    pub max_steps: Option<usize>,
    /// The ROM folder.
    pub rom_dir: Option<PathBuf>,
}

/// Plays the rollout, writes its GIF and prints the return reached.
pub fn run(ckpt: &Path, rollout: &AtariRollout, gif: &Path, scale: u32) -> anyhow::Result<()> {
    let agent = Agent::load(ckpt).map_err(|e| anyhow::anyhow!("--ckpt: {e:#}"))?;
    let kept = read_games(ckpt)?.with_context(|| {
        format!(
            "--ckpt {}: no {GAMES_FILE}, so its returns cannot be normalised",
            ckpt.display()
        )
    })?;
    let record = match &rollout.game {
        Some(name) => {
            let game = Game::parse(name).map_err(|e| anyhow::anyhow!("--game: {e}"))?;
            let record = kept.games.iter().find(|g| g.game == game);
            record.with_context(|| {
                format!("--game {name}: {} was not trained on it", ckpt.display())
            })?
        }
        None => kept
            .games
            .first()
            .context("--ckpt: its games.json lists no game")?,
    };
    let eval = ReturnEval {
        roms: RomDir::resolve(rollout.rom_dir.as_deref())?,
        games: vec![record.game],
        targets: rollout.target.into_iter().collect(),
        rollouts: 1,
        max_steps: rollout
            .max_steps
            .unwrap_or(record.episode_cap(kept.max_steps)),
        seed: rollout.seed,
        greedy: rollout.greedy,
    };
    let z = rollout.target.map(|r| agent.encode_return(r as f32).mu);
    let played = play_one(&agent, record.game, z, &eval, rollout.seed, || {})?;
    let frames: Vec<RgbImage> = played
        .observations
        .iter()
        .filter(|o| !o.is_empty())
        .map(|o| enlarged(o, scale))
        .collect();
    write_gif(&frames, FPS, gif)?;
    let told = match rollout.target {
        Some(r) => format!("told return {r:+.2}"),
        None => "told nothing (the prior)".into(),
    };
    println!(
        "{} (seed {}), {told}: return {} (normalised {:+.2}) in {} steps; {}",
        record.game.name(),
        rollout.seed,
        played.episode_return,
        record.normalise(played.episode_return),
        played.actions.len(),
        gif.display()
    );
    Ok(())
}

/// An 84 x 84 grayscale observation as an RGB image `scale` times its side.
fn enlarged(gray: &[u8], scale: u32) -> RgbImage {
    let side = OBSERVATION_SIDE * scale;
    let image = gray_frame(gray, OBSERVATION_SIDE).to_image();
    imageops::resize(&image, side, side, imageops::FilterType::Nearest)
}
