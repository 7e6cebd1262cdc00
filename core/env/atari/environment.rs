//! The ALE-backed environment: one game, d4rl-atari's preprocessing, exact snapshots.

use super::ale::{self, Emulator};
use super::preprocess::{self, Resizer};
use super::{Game, OBSERVATION_SIDE, RomDir};
use crate::env::{Environment, Frame, Outcome, Transition};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;

pub use super::ale::RAM_SIZE;

/// How episodes are run.
#[derive(Clone, Debug, PartialEq)]
pub struct AtariConfig {
    /// Where the ROMs are.
    pub roms: RomDir,
    /// Emulator frames per agent step; the last two are max-pooled.
    pub frame_skip: usize,
    /// Probability per emulator frame that the previous action repeats (0.25 in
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

/// Sticky actions as ALE 0.6 draws them (each emulator frame keeps the previous action with
/// probability `p`), but here, so that a snapshot holds them: ALE's own snapshots leave out
/// the previous action, and a lookahead that restores one would change what sticks next.
#[derive(Clone, Debug, PartialEq)]
struct Sticky {
    p: f32,
    rng: ChaCha8Rng,
    previous: i32,
}

impl Sticky {
    fn new(p: f32, seed: u64) -> Self {
        Self {
            p,
            rng: ChaCha8Rng::seed_from_u64(crate::seed::derive(seed, STICKY_STREAM, 0)),
            previous: 0,
        }
    }

    /// The ALE action the next emulator frame takes when the agent asks for `wanted`.
    fn frame_action(&mut self, wanted: i32) -> i32 {
        if self.p <= 0.0 || self.rng.random::<f32>() >= self.p {
            self.previous = wanted;
        }
        self.previous
    }
}

const STICKY_STREAM: u64 = 0x571C_C4;

/// Everything an Atari episode's next steps depend on.
#[derive(Clone, Debug, PartialEq)]
pub struct AtariState {
    emulator: Vec<u8>,
    sticky: Sticky,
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
    sticky: Sticky,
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
            screens: [
                vec![0; ale::SCREEN_WIDTH * ale::SCREEN_HEIGHT],
                vec![0; ale::SCREEN_WIDTH * ale::SCREEN_HEIGHT],
            ],
            observation: vec![0; side * side],
            sticky: Sticky::new(0.0, 0),
            steps: 0,
            done: false,
        }
    }

    fn emulator(&self) -> &Emulator {
        self.emulator
            .as_ref()
            .expect("reset loads a game before anything else")
    }

    /// Cuts episodes after `max_steps` agent steps from now on: set it before `reset` (a
    /// dataset may give each game its own cap).
    pub fn set_max_steps(&mut self, max_steps: usize) {
        self.config.max_steps = max_steps;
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

    /// Whether a life is being lost that [`Atari::lives`] does not count off yet: Seaquest's
    /// submarine explodes for 23 agent steps first, counted down in RAM byte 105 (nonzero
    /// from the hit or the empty tank until the counter drops, in 16 of 16 deaths measured).
    /// Other games: false.
    pub fn dying(&self) -> bool {
        match self.game() {
            Some(Game::Seaquest) => self.ram()[105] != 0,
            _ => false,
        }
    }

    /// Agent steps since the reset.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// ALE's 210 x 160 grayscale screen of the last frame that `reset` or `step` rendered
    /// (what the screen scripts read; `simulate` and `restore` leave it alone).
    pub fn screen(&self) -> &[u8] {
        &self.screens[1]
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
        // A fresh emulator for every episode: nothing of the last one carries over.
        self.emulator = Some(Emulator::load(&rom, seed)?);
        self.sticky = Sticky::new(self.config.sticky, seed);
        self.game = Some((game, rom));
        Ok(())
    }

    /// Repeats `action` for the frame skip; the reward summed over its frames.
    fn advance(&mut self, action: i32) -> f32 {
        let skip = self.config.frame_skip.max(1);
        let emulator = self
            .emulator
            .as_mut()
            .expect("reset loads a game before stepping");
        let mut reward = 0;
        let mut pooled = false; // the second-to-last frame of this step was captured
        for frame in 0..skip {
            reward += emulator.act(self.sticky.frame_action(action));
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
        let emulator = self
            .emulator
            .as_mut()
            .expect("reset loads a game before stepping");
        let mut reward = 0;
        for _ in 0..self.config.frame_skip.max(1) {
            reward += emulator.act(self.sticky.frame_action(ale_action));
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
        let reward = if self.done {
            0.0
        } else {
            self.advance(ale_action)
        };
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
            sticky: self.sticky.clone(),
            steps: self.steps,
            done: self.done,
            observation: self.observation.clone(),
        }
    }

    fn restore(&mut self, state: &AtariState) {
        self.emulator
            .as_mut()
            .expect("restore follows a reset")
            .restore(&state.emulator);
        self.sticky.clone_from(&state.sticky);
        self.steps = state.steps;
        self.done = state.done;
        self.observation.clone_from(&state.observation);
    }
}
