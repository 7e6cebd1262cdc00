//! Which games groot plays; needs no emulator (datasets name their game with it).

use anyhow::Context;
use serde::{Deserialize, Serialize};

/// Which demonstrators play Demon Attack and Name This Game (Breakout, Pong and Seaquest
/// always have their scripts; H.E.R.O. the lookahead). A dataset's manifest records it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Players {
    /// The lookahead player, firing among equals.
    #[default]
    Lookahead,
    /// Scripts that read the screen.
    Screen,
    /// The screen scripts, but Demon Attack's player guards the cannon's starting column:
    /// it fires from there and steps away from lasers close by, all of which the frames
    /// show (Name This Game plays as with `Screen`).
    Guard,
}

impl Players {
    /// Parses `--players` (`lookahead`, `screen` or `guard`).
    pub fn parse(name: &str) -> anyhow::Result<Self> {
        match name.trim().to_lowercase().as_str() {
            "lookahead" => Ok(Players::Lookahead),
            "screen" => Ok(Players::Screen),
            "guard" => Ok(Players::Guard),
            other => anyhow::bail!("unknown players '{other}' (lookahead, screen or guard)"),
        }
    }
}

/// The games groot supports: each has a checked ROM and a graded player.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Game {
    /// Breakout: a paddle, a ball, a wall of bricks.
    Breakout,
    /// Pong against the console.
    Pong,
    /// Demon Attack: shoot the demons that swoop down.
    DemonAttack,
    /// H.E.R.O.: fly down a mine shaft to rescue a miner.
    Hero,
    /// Name This Game: guard the treasure from an octopus and a shark.
    NameThisGame,
    /// Seaquest: a submarine rescuing divers.
    Seaquest,
}

impl Game {
    /// Every supported game.
    pub const ALL: [Game; 6] = [
        Game::Breakout,
        Game::Pong,
        Game::DemonAttack,
        Game::Hero,
        Game::NameThisGame,
        Game::Seaquest,
    ];

    /// ALE's snake-case name, which is also the ROM's file stem.
    pub fn name(self) -> &'static str {
        match self {
            Game::Breakout => "breakout",
            Game::Pong => "pong",
            Game::DemonAttack => "demon_attack",
            Game::Hero => "hero",
            Game::NameThisGame => "name_this_game",
            Game::Seaquest => "seaquest",
        }
    }

    /// The ROM's file name.
    pub fn rom_file(self) -> String {
        format!("{}.bin", self.name())
    }

    /// The md5 ALE 0.6's md5.txt lists for this game (ale-py 0.12.1's ROMs match it).
    pub fn md5(self) -> &'static str {
        match self {
            Game::Breakout => "f34f08e5eb96e500e851a80be3277a56",
            Game::Pong => "60e0ea3cbe0913d39803477945e9e5ec",
            Game::DemonAttack => "f0e0addc07971561ab80d9abe1b8d333",
            Game::Hero => "fca4a5be1251927027f2c24774a02160",
            Game::NameThisGame => "36306070f0c90a72461551a7a4f3a209",
            Game::Seaquest => "240bfbac5163af4df5ae713985386f92",
        }
    }

    /// Parses a name as `--game` takes it (`breakout`, `demon_attack`, `demon-attack`).
    pub fn parse(name: &str) -> anyhow::Result<Self> {
        let wanted = name.trim().to_lowercase().replace('-', "_");
        Self::ALL
            .into_iter()
            .find(|g| g.name() == wanted)
            .with_context(|| {
                let known: Vec<_> = Self::ALL.iter().map(|g| g.name()).collect();
                format!("unknown game '{name}' (supported: {})", known.join(", "))
            })
    }
}
