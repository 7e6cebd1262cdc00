//! Demonstrators of graded skill: a knob in [0, 1] moves the episode return from a random
//! player's to a strong one's, so that returns can label demonstrations (d4rl-atari's
//! mixed / medium / expert data, here from players instead of a DQN's replay).
//!
//! - Breakout and Pong: RAM-tracking scripts that put the paddle under (beside) the ball.
//! - Seaquest with any [`Players`]: a screen script that fetches a diver, holds the
//!   submarine at one depth, turns to whatever swims level with it and fires, and goes up
//!   for air; a careful player (probability skill) checks its action for 12 steps ahead, as
//!   at Demon Attack below ([`super::sighted`]).
//! - Demon Attack and Name This Game with [`Players::Screen`]: scripts that read the screen
//!   ([`super::sighted`]): line up under the lowest demon or tentacle tip and shoot, take
//!   the oxygen line when it hangs down. At Demon Attack a careful player (probability
//!   skill) also checks on a cloned emulator that its action, held for 20 steps, loses no
//!   life, and else takes the first that does not (FIRE first).
//! - Demon Attack with [`Players::Guard`]: a screen script that holds the cannon's starting
//!   column, fires, and steps away from lasers within 10 columns: what it does, and why,
//!   the frames show, so a policy that imitates it badly still plays safely.
//! - H.E.R.O., and those two with [`Players::Lookahead`]: a lookahead player that tries
//!   each action ahead on a cloned emulator and keeps the one that loses no life and
//!   scores most; when several are as good (most steps: nothing happens within its
//!   horizon), FIRE. Breaking those ties at random made
//!   its actions uniform over the minimal set whatever the skill, which no policy can
//!   imitate from frames (a four-game run's held-out BC stayed at ln 6 on Demon Attack and
//!   Name This Game); FIRE is also what a strong player of both does between dodges.
//!
//! Skill sets the chance of a uniformly random action, `(1 - skill)`, and the lookahead's
//! depth; skill 0 is the random player in all of them.

use super::actions::*;
use super::sighted::Sight;
use super::{Atari, Game, Players};
use crate::env::Environment;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Chooses an action (an index into the minimal set) for the environment's current state,
/// leaving that state as it found it.
pub trait Player: Send {
    /// The next action.
    fn act(&mut self, env: &mut Atari) -> usize;
}

/// The player of `players` for `game` at `skill`, seeded.
pub fn player(players: Players, game: Game, skill: f32, seed: u64) -> Box<dyn Player> {
    let skill = skill.clamp(0.0, 1.0);
    let rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
    match (game, players) {
        (Game::Breakout, _) => Box::new(Tracker::new(Track::Breakout, skill, rng)),
        (Game::Pong, _) => Box::new(Tracker::new(Track::Pong, skill, rng)),
        (Game::Seaquest, _) => Box::new(Sighted::new(Sight::Seaquest, skill, rng)),
        (Game::DemonAttack, Players::Screen) => {
            Box::new(Sighted::new(Sight::DemonAttack, skill, rng))
        }
        (Game::DemonAttack, Players::Guard) => {
            Box::new(Sighted::new(Sight::DemonGuard, skill, rng))
        }
        (Game::NameThisGame, Players::Screen | Players::Guard) => {
            Box::new(Sighted::new(Sight::NameThisGame, skill, rng))
        }
        _ => Box::new(Lookahead::new(skill, rng)),
    }
}

pub use super::sighted::GUARD_HOME;

/// The columns of Demon Attack's cannon and of the laser its guard ([`Players::Guard`])
/// would be stepping away from on `screen` (ALE's 210 x 160 grayscale), which tells its
/// dodges from its walks home (to [`GUARD_HOME`]); None when it would not dodge.
pub fn demon_guard_laser(screen: &[u8]) -> Option<(f32, f32)> {
    super::sighted::guard_laser(screen)
}

/// d4rl-atari's mixed : medium : expert = 2 : 5 : 3, as skill bands: a band drawn in
/// those proportions, then a skill uniformly inside it.
pub fn mixed_skill(rng: &mut ChaCha8Rng) -> f32 {
    let band = rng.random_range(0..10);
    let (low, high) = match band {
        0..=1 => (0.0, 0.35),
        2..=6 => (0.35, 0.75),
        _ => (0.75, 1.0),
    };
    rng.random_range(low..=high)
}

#[derive(Clone, Copy, Debug)]
enum Track {
    Breakout,
    Pong,
}

/// Moves the paddle towards where the ball is, read off the RAM (Breakout, Pong).
struct Tracker {
    track: Track,
    noise: f32,
    rng: ChaCha8Rng,
}

impl Tracker {
    fn new(track: Track, skill: f32, rng: ChaCha8Rng) -> Self {
        Self {
            track,
            noise: 1.0 - skill,
            rng,
        }
    }

    /// The ALE action the script wants.
    fn scripted(&self, ram: &[u8; super::RAM_SIZE]) -> i32 {
        match self.track {
            Track::Breakout => {
                let (ball_x, ball_y, paddle_x) = (ram[99] as i32, ram[101] as i32, ram[72] as i32);
                if ball_y == 0 {
                    return FIRE; // no ball in play: serve
                }
                // The paddle's RAM x is 10 left of the ball's at its centre (the best offset
                // of -8..16 measured with sticky actions).
                steer(paddle_x + 10, ball_x, 4, RIGHT, LEFT)
            }
            Track::Pong => {
                let (player_y, ball_y) = (ram[51] as i32, ram[54] as i32);
                if ball_y == 0 {
                    return FIRE;
                }
                // In Pong RIGHT moves the paddle up (smaller y), LEFT down; the paddle's
                // centre is 6 below its RAM y (measured like Breakout's offset).
                steer(player_y + 6, ball_y, 2, LEFT, RIGHT)
            }
        }
    }
}

/// `towards_larger` when `at` is below `target` by more than `slack`, `towards_smaller`
/// when above, else NOOP.
fn steer(at: i32, target: i32, slack: i32, towards_larger: i32, towards_smaller: i32) -> i32 {
    if at < target - slack {
        towards_larger
    } else if at > target + slack {
        towards_smaller
    } else {
        NOOP
    }
}

impl Player for Tracker {
    fn act(&mut self, env: &mut Atari) -> usize {
        let count = env.action_count();
        if self.rng.random::<f32>() < self.noise {
            return self.rng.random_range(0..count);
        }
        let wanted = self.scripted(&env.ram());
        index_of(env.ale_actions(), wanted)
    }
}

/// The index of ALE action `action` in the minimal set (NOOP's when absent).
fn index_of(actions: &[i32], action: i32) -> usize {
    actions.iter().position(|&a| a == action).unwrap_or(0)
}

/// A screen script with random actions at the rate `1 - skill`; with probability `skill`
/// the action, scripted or random, is checked for safety first (see [`Sight::safety_depth`]),
/// so that careless players die of their random moves and careful ones dodge.
struct Sighted {
    sight: Sight,
    noise: f32,
    rng: ChaCha8Rng,
}

impl Sighted {
    fn new(sight: Sight, skill: f32, rng: ChaCha8Rng) -> Self {
        Self {
            sight,
            noise: 1.0 - skill,
            rng,
        }
    }
}

impl Player for Sighted {
    fn act(&mut self, env: &mut Atari) -> usize {
        let count = env.action_count();
        let random = self.rng.random::<f32>() < self.noise;
        let careful = self.rng.random::<f32>() >= self.noise;
        let wanted = if random {
            self.rng.random_range(0..count)
        } else {
            index_of(
                env.ale_actions(),
                self.sight.scripted(env.screen(), &env.ram()),
            )
        };
        let depth = self.sight.safety_depth();
        if depth == 0 || (random && !careful) || keeps_lives(env, wanted, depth) {
            return wanted;
        }
        let fire = index_of(env.ale_actions(), FIRE);
        let others = std::iter::once(fire).chain((0..count).filter(|&a| a != fire));
        others
            .filter(|&a| a != wanted)
            .find(|&a| keeps_lives(env, a, depth))
            .unwrap_or(wanted)
    }
}

/// Whether holding `action` for `depth` steps loses no life, starts losing none
/// ([`Atari::dying`]) and does not end the game (the episode cap counts as an end, so near
/// the cap nothing is safe and the script's choice stands); the environment is left as it
/// was.
fn keeps_lives(env: &mut Atari, action: usize, depth: usize) -> bool {
    let root = env.save();
    let lives = env.lives();
    let kept = (0..depth).all(|_| {
        let (_, over) = env.simulate(action);
        !over && env.lives() >= lives && !env.dying()
    });
    env.restore(&root);
    kept
}

/// Tries every action ahead on a saved emulator: the action, then random ones, `depth`
/// steps in all, and keeps the best by (lives kept, reward), FIRE among equals.
struct Lookahead {
    noise: f32,
    depth: usize,
    rng: ChaCha8Rng,
}

/// The deepest look ahead, at skill 1.
const MAX_DEPTH: usize = 8;

impl Lookahead {
    fn new(skill: f32, rng: ChaCha8Rng) -> Self {
        Self {
            noise: 1.0 - skill,
            depth: 1 + (skill * (MAX_DEPTH - 1) as f32).round() as usize,
            rng,
        }
    }

    fn value(&mut self, env: &mut Atari, first: usize, lives: i32) -> f64 {
        let count = env.action_count();
        let mut reward = 0.0;
        for step in 0..self.depth {
            let action = if step == 0 {
                first
            } else {
                self.rng.random_range(0..count)
            };
            let (r, over) = env.simulate(action);
            reward += r as f64;
            if over || env.lives() < lives {
                return reward - 1e6 * (1 + self.depth - step) as f64;
            }
        }
        reward
    }
}

impl Player for Lookahead {
    fn act(&mut self, env: &mut Atari) -> usize {
        let count = env.action_count();
        if self.rng.random::<f32>() < self.noise {
            return self.rng.random_range(0..count);
        }
        let root = env.save();
        let lives = env.lives();
        let mut values = Vec::with_capacity(count);
        let mut jitter = Vec::with_capacity(count);
        for first in 0..count {
            values.push(self.value(env, first, lives));
            jitter.push(self.rng.random::<f64>() * 1e-3);
            env.restore(&root);
        }
        let fire = env.ale_actions().iter().position(|&a| a == FIRE);
        best_of(&values, &jitter, fire)
    }
}

/// The action of the highest value: `preferred` when it is one of the highest, else the
/// highest once each value has its (small) `jitter` added, so that other ties fall at random.
fn best_of(values: &[f64], jitter: &[f64], preferred: Option<usize>) -> usize {
    let top = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if let Some(p) = preferred.filter(|&p| values[p] == top) {
        return p;
    }
    let jittered = values.iter().zip(jitter).map(|(v, j)| v + j);
    let mut best = (f64::NEG_INFINITY, 0);
    for (i, v) in jittered.enumerate() {
        if v > best.0 {
            best = (v, i);
        }
    }
    best.1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steering_moves_towards_the_target_and_rests_inside_the_slack() {
        assert_eq!(steer(10, 30, 4, RIGHT, LEFT), RIGHT);
        assert_eq!(steer(50, 30, 4, RIGHT, LEFT), LEFT);
        assert_eq!(steer(32, 30, 4, RIGHT, LEFT), NOOP);
    }

    #[test]
    fn the_lookahead_fires_among_equals_and_otherwise_keeps_the_best() {
        let jitter = [0.0, 0.0005, 0.0002, 0.0009];
        // Nothing to choose between: FIRE (index 1), not the jitter's pick (3).
        assert_eq!(best_of(&[0.0; 4], &jitter, Some(1)), 1);
        assert_eq!(
            best_of(&[0.0; 4], &jitter, None),
            3,
            "no FIRE: the jitter's pick"
        );
        // A better action wins over FIRE; among the better ones the jitter picks.
        assert_eq!(best_of(&[0.0, 0.0, 10.0, 0.0], &jitter, Some(1)), 2);
        assert_eq!(best_of(&[-1e6, -1e6, 5.0, 5.0], &jitter, Some(1)), 3);
        assert_eq!(best_of(&[-1e6, 5.0, 5.0, 5.0], &jitter, Some(1)), 1);
    }

    #[test]
    fn the_mix_draws_bands_two_five_three() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let skills: Vec<f32> = (0..10_000).map(|_| mixed_skill(&mut rng)).collect();
        let share =
            |lo: f32, hi: f32| skills.iter().filter(|s| **s >= lo && **s < hi).count() as f64 / 1e4;
        assert!((share(0.0, 0.35) - 0.2).abs() < 0.02);
        assert!((share(0.35, 0.75) - 0.5).abs() < 0.02);
        assert!((share(0.75, 1.01) - 0.3).abs() < 0.02);
    }
}
