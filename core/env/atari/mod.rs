//! Atari 2600 games through the Arcade Learning Environment (ALE 0.6 via `ale-sys`), with
//! d4rl-atari's preprocessing: frame skip 4 with the last two frames max-pooled, 84 x 84
//! grayscale, sticky actions while generating data, the game's minimal action set.
//!
//! Behind the cargo feature `atari`: ALE is GPL-2.0, so a binary built with it is too.

mod ale;
pub mod players;
pub mod preprocess;
pub mod roms;

use crate::env::{Environment, Frame, Outcome, Transition};
use ale::Emulator;
use anyhow::Context;
use preprocess::Resizer;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub use ale::RAM_SIZE;
pub use roms::RomDir;

/// Side of the square grayscale observation.
pub const OBSERVATION_SIDE: u32 = 84;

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

/// How episodes are run.
#[derive(Clone, Debug, PartialEq)]
pub struct AtariConfig {
    /// Where the ROMs are.
    pub roms: RomDir,
    /// Emulator frames per agent step; the last two are max-pooled.
    pub frame_skip: usize,
    /// Probability per emulator frame that ALE repeats the previous action (0.25 in
    /// d4rl-atari's data; 0 for deterministic evaluation).
    pub sticky: f32,
    /// At most this many no-op steps after a reset, drawn from the seed, so seeds differ.
    pub noop_max: usize,
    /// Agent steps after which an episode is cut.
    pub max_steps: usize,
}

impl AtariConfig {
    /// Data generation's settings (sticky actions 0.25) with ROMs from `roms`.
    pub fn data(roms: RomDir) -> Self {
        Self {
            roms,
            frame_skip: 4,
            sticky: 0.25,
            noop_max: 30,
            max_steps: 27_000,
        }
    }
}

/// Everything an Atari episode's next steps depend on.
#[derive(Clone, Debug, PartialEq)]
pub struct AtariState {
    emulator: Vec<u8>,
    steps: usize,
    done: bool,
    observation: Vec<u8>,
}

/// One game in ALE with the preprocessing above.
pub struct Atari {
    config: AtariConfig,
    game: Option<(Game, PathBuf)>,
    emulator: Option<Emulator>,
    resizer: Resizer,
    screens: [Vec<u8>; 2],
    observation: Vec<u8>,
    steps: usize,
    done: bool,
}

impl Atari {
    /// An environment with no game loaded yet (`reset` loads one).
    pub fn new(config: AtariConfig) -> Self {
        let side = OBSERVATION_SIDE as usize;
        Self {
            config,
            game: None,
            emulator: None,
            resizer: Resizer::new(ale::SCREEN_WIDTH, ale::SCREEN_HEIGHT, side, side),
            screens: [vec![0; ale::SCREEN_WIDTH * ale::SCREEN_HEIGHT], vec![0; ale::SCREEN_WIDTH * ale::SCREEN_HEIGHT]],
            observation: vec![0; side * side],
            steps: 0,
            done: false,
        }
    }

    fn emulator(&self) -> &Emulator {
        self.emulator.as_ref().expect("reset loads a game before anything else")
    }

    /// The loaded game.
    pub fn game(&self) -> Option<Game> {
        self.game.as_ref().map(|(g, _)| *g)
    }

    /// Actions of the loaded game's minimal set (an action is an index into it).
    pub fn action_count(&self) -> usize {
        self.emulator().actions().len()
    }

    /// ALE's numbers of the minimal action set.
    pub fn ale_actions(&self) -> &[i32] {
        self.emulator().actions()
    }

    /// The console's RAM (what the scripted players read).
    pub fn ram(&self) -> [u8; RAM_SIZE] {
        self.emulator().ram()
    }

    /// Lives left.
    pub fn lives(&self) -> i32 {
        self.emulator().lives()
    }

    /// Agent steps since the reset.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The current 84 x 84 grayscale observation, row-major.
    pub fn observation(&self) -> &[u8] {
        &self.observation
    }

    fn load(&mut self, seed: u64, game: Game) -> anyhow::Result<()> {
        let rom = match &self.game {
            Some((loaded, rom)) if *loaded == game => rom.clone(),
            _ => self.config.roms.rom(game)?,
        };
        // Reloading reseeds ALE's generator, so a seed fixes the sticky actions too.
        self.emulator = Some(Emulator::load(&rom, seed, self.config.sticky)?);
        self.game = Some((game, rom));
        Ok(())
    }

    /// Repeats `action` for the frame skip; the reward summed over its frames.
    fn advance(&mut self, action: i32) -> f32 {
        let skip = self.config.frame_skip.max(1);
        let emulator = self.emulator.as_mut().expect("reset loads a game before stepping");
        let mut reward = 0;
        let mut pooled = false; // the second-to-last frame of this step was captured
        for frame in 0..skip {
            reward += emulator.act(action);
            let over = emulator.game_over();
            if frame + 2 == skip && !over {
                emulator.grayscale(&mut self.screens[0]);
                pooled = true;
            }
            if frame + 1 == skip || over {
                emulator.grayscale(&mut self.screens[1]);
                break;
            }
        }
        if !pooled {
            let [first, last] = &mut self.screens;
            first.copy_from_slice(last);
        }
        self.observation = self.resizer.max_pooled(&self.screens[0], &self.screens[1]);
        reward as f32
    }

    /// One agent step without rendering (what a lookahead uses between `save` and
    /// `restore`): the reward and whether the game ended. The observation is left stale.
    pub fn simulate(&mut self, action: usize) -> (f32, bool) {
        let ale_action = self.emulator().actions()[action.min(self.action_count() - 1)];
        let emulator = self.emulator.as_mut().expect("reset loads a game before stepping");
        let mut reward = 0;
        for _ in 0..self.config.frame_skip.max(1) {
            reward += emulator.act(ale_action);
            if emulator.game_over() {
                return (reward as f32, true);
            }
        }
        self.steps += 1;
        (reward as f32, self.steps >= self.config.max_steps)
    }

    fn frame(&self) -> Frame {
        preprocess::gray_frame(&self.observation, OBSERVATION_SIDE)
    }

    /// The ROM directory this environment reads.
    pub fn rom_dir(&self) -> &Path {
        self.config.roms.path()
    }
}

impl Environment for Atari {
    /// An index into the game's minimal action set.
    type Action = usize;
    type Task = Game;
    type State = AtariState;

    fn reset(&mut self, seed: u64, game: Game) -> anyhow::Result<Frame> {
        self.load(seed, game)?;
        self.steps = 0;
        self.done = false;
        let noops = ChaCha8Rng::seed_from_u64(seed).random_range(0..=self.config.noop_max);
        let noop = self.emulator().actions()[0];
        let emulator = self.emulator.as_ref().expect("loaded above");
        emulator.grayscale(&mut self.screens[1]);
        self.observation = self.resizer.max_pooled(&self.screens[1], &self.screens[1]);
        for _ in 0..noops {
            self.advance(noop);
            if self.emulator().game_over() {
                self.emulator.as_mut().unwrap().reset();
            }
        }
        Ok(self.frame())
    }

    fn step(&mut self, action: &usize) -> Transition {
        let ale_action = self.emulator().actions()[(*action).min(self.action_count() - 1)];
        let reward = if self.done { 0.0 } else { self.advance(ale_action) };
        self.steps += 1;
        self.done = self.done || self.emulator().game_over() || self.steps >= self.config.max_steps;
        Transition {
            observation: self.frame(),
            outcome: Outcome {
                reward,
                done: self.done,
                success: false,
            },
        }
    }

    fn render(&mut self) -> Frame {
        self.frame()
    }

    fn save(&self) -> AtariState {
        AtariState {
            emulator: self.emulator().save(),
            steps: self.steps,
            done: self.done,
            observation: self.observation.clone(),
        }
    }

    fn restore(&mut self, state: &AtariState) {
        self.emulator.as_mut().expect("restore follows a reset").restore(&state.emulator);
        self.steps = state.steps;
        self.done = state.done;
        self.observation.clone_from(&state.observation);
    }
}
