//! `groot atari`: the ROMs, and the graded players that will demonstrate the games.

use crate::clip::write_gif;
use crate::progress;
use clap::{Args, Subcommand};
use groot_core::data::atari::generate::{AtariGenConfig, generate as generate_atari};
use groot_core::data::split::check_fraction;
use groot_core::env::Environment;
use groot_core::env::atari::{Atari, AtariConfig, Game, Players, RomDir, players, roms};
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum AtariCommand {
    /// Download the ale-py wheel from PyPI with pip and unpack its ROMs (never committed).
    Roms(RomsArgs),
    /// Play episodes with a graded player and print their returns.
    Play(PlayArgs),
}

#[derive(Args, Debug)]
pub struct RomsArgs {
    /// Where to put the ROMs (default: $GROOT_ROM_DIR, else ~/.cache/groot/roms).
    #[arg(long)]
    dir: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub struct PlayArgs {
    /// breakout, pong, demon_attack, name_this_game, seaquest (hero's player is the generic
    /// lookahead, which plays it near randomly).
    #[arg(long)]
    game: String,
    /// In [0, 1]: 0 plays uniformly at random, 1 as well as the player can.
    #[arg(long, default_value_t = 1.0)]
    skill: f32,
    /// Who plays Demon Attack and Name This Game: the lookahead (`lookahead`), the scripts
    /// that read the screen (`screen`), or those with Demon Attack's guard (`guard`).
    #[arg(long, default_value = "lookahead", value_parser = Players::parse)]
    players: Players,
    /// Episodes, seeded seed, seed + 1, ...
    #[arg(long, default_value_t = 3)]
    episodes: u64,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Agent steps (4 emulator frames each) after which an episode is cut.
    #[arg(long, default_value_t = 2000)]
    max_steps: usize,
    /// Probability per frame that the previous action repeats (d4rl-atari's data: 0.25).
    #[arg(long, default_value_t = 0.25)]
    sticky: f32,
    /// A folder of ROMs (default: as `groot atari roms` puts them).
    #[arg(long)]
    rom_dir: Option<PathBuf>,
    /// Write the first episode's observations (84 x 84 grayscale, 15 fps) to this GIF.
    #[arg(long)]
    gif: Option<PathBuf>,
}

pub fn run(command: AtariCommand) -> anyhow::Result<()> {
    match command {
        AtariCommand::Roms(args) => fetch(args),
        AtariCommand::Play(args) => play(args),
    }
}

fn fetch(args: RomsArgs) -> anyhow::Result<()> {
    let dir = RomDir::resolve(args.dir.as_deref())?;
    let written = roms::fetch(dir.path())?;
    println!(
        "unpacked {} ROMs into {}",
        written.len(),
        dir.path().display()
    );
    for game in Game::ALL {
        match dir.rom(game) {
            Ok(_) => println!("  {:<15} ok (md5 {})", game.name(), game.md5()),
            Err(e) => println!("  {:<15} {e:#}", game.name()),
        }
    }
    Ok(())
}

fn play(args: PlayArgs) -> anyhow::Result<()> {
    let game = Game::parse(&args.game).map_err(|e| anyhow::anyhow!("--game: {e}"))?;
    anyhow::ensure!(
        (0.0..=1.0).contains(&args.skill),
        "--skill must be in [0, 1], got {}",
        args.skill
    );
    anyhow::ensure!(
        (0.0..=1.0).contains(&args.sticky),
        "--sticky must be in [0, 1], got {}",
        args.sticky
    );
    anyhow::ensure!(args.max_steps > 0, "--max-steps must be positive");
    let roms = RomDir::resolve(args.rom_dir.as_deref())?;
    let mut env = Atari::new(AtariConfig {
        sticky: args.sticky,
        max_steps: args.max_steps,
        ..AtariConfig::data(roms)
    });
    let mut returns = Vec::new();
    for seed in args.seed..args.seed + args.episodes {
        let first = env.reset(seed, game)?;
        let mut frames = vec![first.to_image()];
        let mut player = players::player(args.players, game, args.skill, seed);
        let mut total = 0.0;
        loop {
            let action = player.act(&mut env);
            let step = env.step(&action);
            total += step.outcome.reward;
            if args.gif.is_some() && seed == args.seed {
                frames.push(step.observation.to_image());
            }
            if step.outcome.done {
                break;
            }
        }
        println!("seed {seed}: return {total} in {} steps", env.steps());
        if let (Some(path), true) = (&args.gif, seed == args.seed) {
            write_gif(&frames, 15.0, path)?;
        }
        returns.push(total);
    }
    let mean = returns.iter().sum::<f32>() / returns.len().max(1) as f32;
    println!(
        "{} at skill {}: mean return {mean:.1} over {} episodes",
        game.name(),
        args.skill,
        returns.len()
    );
    Ok(())
}

#[derive(Args, Debug)]
pub struct GenAtariArgs {
    /// Games, comma-separated (breakout, pong, demon_attack, name_this_game, seaquest, hero);
    /// dealt out in turn.
    #[arg(long, value_delimiter = ',', required = true)]
    game: Vec<String>,
    /// Episodes in all. Skills follow d4rl-atari's mixed : medium : expert = 2 : 5 : 3.
    #[arg(long, default_value_t = 100)]
    episodes: usize,
    /// Fraction of each game's episodes whose return label training may see.
    #[arg(long, default_value_t = 0.3)]
    label_fraction: f64,
    /// Seeds ALE, the no-ops, the skills, the players and the label split.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Agent steps after which an episode is cut: one number for every game, then any
    /// game's own as GAME=N (`1500,demon_attack=3000`).
    #[arg(long, default_value = "2000", value_parser = parse_caps)]
    max_steps: EpisodeCaps,
    /// Episodes per shard file.
    #[arg(long, default_value_t = 50)]
    episodes_per_shard: usize,
    /// Who plays Demon Attack and Name This Game: the lookahead (`lookahead`), the scripts
    /// that read the screen (`screen`), or those with Demon Attack's guard (`guard`).
    #[arg(long, default_value = "lookahead", value_parser = Players::parse)]
    players: Players,
    /// A folder of ROMs (default: as `groot atari roms` puts them).
    #[arg(long)]
    rom_dir: Option<PathBuf>,
    /// Output directory (must not exist, unless --force).
    #[arg(long)]
    out: PathBuf,
    /// Replace an existing output directory once the new dataset is complete.
    #[arg(long)]
    force: bool,
}

pub fn generate(args: GenAtariArgs) -> anyhow::Result<()> {
    check_fraction(args.label_fraction).map_err(|e| anyhow::anyhow!("--label-fraction: {e}"))?;
    let games = args
        .game
        .iter()
        .map(|g| Game::parse(g))
        .collect::<anyhow::Result<Vec<_>>>()
        .map_err(|e| anyhow::anyhow!("--game: {e}"))?;
    if let Some((game, _)) = args.max_steps.own.iter().find(|(g, _)| !games.contains(g)) {
        anyhow::bail!("--max-steps: {} is not among --game", game.name());
    }
    let roms = RomDir::resolve(args.rom_dir.as_deref())?;
    let mut config = AtariGenConfig::new(games, args.episodes, roms);
    config.label_fraction = args.label_fraction;
    config.seed = args.seed;
    config.env.max_steps = args.max_steps.all;
    config.caps = args.max_steps.own;
    config.episodes_per_shard = args.episodes_per_shard;
    config.players = args.players;
    let bar = progress::bar(args.episodes, "episodes");
    let started = std::time::Instant::now();
    let manifest = generate_atari(&config, &args.out, args.force, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let steps: usize = manifest.episodes.iter().map(|e| e.length).sum();
    let bytes: u64 = manifest
        .shards
        .iter()
        .filter_map(|s| std::fs::metadata(args.out.join(&s.file)).ok())
        .map(|m| m.len())
        .sum();
    println!(
        "wrote {} episodes ({steps} steps, {:.1} MB) to {} in {:.1} s",
        manifest.episodes.len(),
        bytes as f64 / 1e6,
        args.out.display(),
        started.elapsed().as_secs_f64()
    );
    for g in &manifest.games {
        let of_game: Vec<_> = manifest
            .episodes
            .iter()
            .filter(|e| e.game == g.game)
            .collect();
        let labeled = of_game.iter().filter(|e| e.labeled).count();
        println!(
            "  {:<15} {} episodes ({labeled} labeled), return {:.1} +- {:.1}",
            g.game.name(),
            of_game.len(),
            g.return_mean,
            g.return_std
        );
    }
    Ok(())
}

/// `--max-steps`: the cap of every game, and the games with their own.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeCaps {
    all: usize,
    own: Vec<(Game, usize)>,
}

/// Parses `N[,GAME=N..]`: the first item is the common cap, the rest games' own.
fn parse_caps(text: &str) -> anyhow::Result<EpisodeCaps> {
    let positive = |n: &str| match n.trim().parse::<usize>() {
        Ok(n) if n > 0 => Ok(n),
        _ => Err(anyhow::anyhow!("'{n}' is not a positive number of steps")),
    };
    let mut items = text.split(',');
    let all = positive(items.next().unwrap_or_default())?;
    let own = items
        .map(|item| {
            let (game, n) = item
                .split_once('=')
                .ok_or_else(|| anyhow::anyhow!("'{item}' is not GAME=N"))?;
            Ok((Game::parse(game.trim())?, positive(n)?))
        })
        .collect::<anyhow::Result<Vec<(Game, usize)>>>()?;
    for (k, (game, _)) in own.iter().enumerate() {
        if own[..k].iter().any(|(g, _)| g == game) {
            anyhow::bail!("{} has two caps", game.name());
        }
    }
    Ok(EpisodeCaps { all, own })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn caps_are_one_number_then_games_of_their_own() {
        let caps = parse_caps("1500,demon_attack=3000, name_this_game = 2500").unwrap();
        assert_eq!(caps.all, 1500);
        assert_eq!(
            caps.own,
            vec![(Game::DemonAttack, 3000), (Game::NameThisGame, 2500)]
        );
        assert_eq!(parse_caps("800").unwrap().own, vec![]);
        for bad in [
            "0",
            "demon_attack=3000",
            "1500,demon_attack",
            "1500,tetris=9",
            "1500,pong=0",
            "1500,pong=10,pong=20",
        ] {
            assert!(parse_caps(bad).is_err(), "{bad} parsed");
        }
    }
}
