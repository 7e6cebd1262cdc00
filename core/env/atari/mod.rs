//! Atari 2600 games through the Arcade Learning Environment (ALE 0.6 via `ale-sys`), with
//! d4rl-atari's preprocessing: frame skip 4 with the last two frames max-pooled, 84 x 84
//! grayscale, sticky actions while generating data, the game's minimal action set.
//!
//! The emulator, the ROMs and the players are behind the cargo feature `atari`: ALE is
//! GPL-2.0, so a binary built with it is too. [`Game`] and the preprocessing are not, so
//! Atari datasets can be read and trained on without ALE.

mod game;
pub mod preprocess;

#[cfg(feature = "atari")]
mod actions;
#[cfg(feature = "atari")]
mod ale;
#[cfg(feature = "atari")]
mod environment;
#[cfg(feature = "atari")]
pub mod players;
#[cfg(feature = "atari")]
pub mod roms;
#[cfg(feature = "atari")]
mod sighted;

#[cfg(feature = "atari")]
pub use environment::{Atari, AtariConfig, AtariState, RAM_SIZE};
pub use game::{Game, Players};
#[cfg(feature = "atari")]
pub use roms::RomDir;

/// Side of the square grayscale observation.
pub const OBSERVATION_SIDE: u32 = 84;
/// ALE's full action set: a game's minimal set is a subset of these numbers, so a model that
/// acts in ALE's numbers plays every game with one head.
pub const ALE_ACTIONS: usize = 18;

/// ALE's names of its action numbers.
pub const ACTION_NAMES: [&str; ALE_ACTIONS] = [
    "NOOP",
    "FIRE",
    "UP",
    "RIGHT",
    "LEFT",
    "DOWN",
    "UPRIGHT",
    "UPLEFT",
    "DOWNRIGHT",
    "DOWNLEFT",
    "UPFIRE",
    "RIGHTFIRE",
    "LEFTFIRE",
    "DOWNFIRE",
    "UPRIGHTFIRE",
    "UPLEFTFIRE",
    "DOWNRIGHTFIRE",
    "DOWNLEFTFIRE",
];
