//! A scripted pusher in the manner of Language Table's `push_oracle_rrt_slowdown`.
//!
//! Each step it plans a path for the pushed block's centre around the other blocks, takes
//! the path's first waypoint as the push direction, and then:
//! - goes to a point behind the block on that line, along a path around every block;
//! - pushes through the block's centre, re-approaching when the block slips off the line;
//! - re-orients the block first when a push would not land on a flat face (or, for a star,
//!   in a notch), by rubbing its side;
//! - slows down near the goal.
//!
//! Seeded Gaussian noise on every action makes demonstrations differ.

use super::blocks::{Block, Shape};
use super::board::Rect;
use super::physics::EFFECTOR_RADIUS;
use super::planner::{Obstacle, plan};
use super::scene::Scene;
use super::tasks::Family;
use super::tasks::{Objective, Separate, Task, separate};
use super::{Tabletop, TabletopConfig, TaskSpec};
use crate::env::Environment;
use crate::seed::{derive, mix};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rapier2d::glamx::Vec2;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f32::consts::{FRAC_PI_2, TAU};

/// Largest step while travelling to the block, metres (Language Table: 0.3 m/s at 10 Hz).
const TRAVEL_STEP: f32 = 0.03;
/// Largest step while pushing (0.35 m/s).
const PUSH_STEP: f32 = 0.035;
/// Largest step while re-orienting (0.15 m/s).
const ORIENT_STEP: f32 = 0.015;
/// Near the goal the step shrinks: below each distance, this factor.
const SLOWDOWN: [(f32, f32); 5] = [
    (0.02, 0.2),
    (0.04, 0.3),
    (0.06, 0.4),
    (0.08, 0.5),
    (0.1, 0.6),
];
/// The pre-push point is this far beyond the block's outline.
const PRE_PUSH_GAP: f32 = 0.01;
/// Arrived at the pre-push point.
const ARRIVED: f32 = 0.01;
/// Pushing aims this far behind the block's centre, so the effector keeps pressing.
const PUSH_DEPTH: f32 = 0.01;
/// Give up a push when the effector is this far off the push line (radians)...
const PUSH_LOST_ANGLE: f32 = 0.6;
/// ...or this far beyond touching (metres).
const PUSH_LOST_GAP: f32 = 0.03;
/// Re-orienting rubs at this depth from the block's centre.
const ORIENT_RADIUS: f32 = 0.025;
/// And turns the contact point by this much per step.
const ORIENT_TURN: f32 = 0.2;
/// Block paths stay this far inside the board, so the effector fits behind.
const BLOCK_PATH_MARGIN: f32 = 0.045;
/// Waypoints closer than this to the block are skipped.
const WAYPOINT_REACHED: f32 = 0.02;

/// How the oracle behaves.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OracleConfig {
    /// Standard deviation of the Gaussian noise added to each action component, metres.
    pub noise: f32,
}

impl Default for OracleConfig {
    fn default() -> Self {
        Self { noise: 0.002 }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// Travelling to the point behind the block.
    ToPrePush,
    /// Pushing through the block's centre.
    Push,
    /// Turning the block counter-clockwise (`true`) or clockwise.
    Orient { counter_clockwise: bool },
}

/// The scripted demonstrator.
pub struct Oracle {
    config: OracleConfig,
    phase: Phase,
    rng: ChaCha8Rng,
    /// For separate: the side of the others, as an angle, that the block is pushed out to.
    separate_angle: Option<f32>,
}

/// What the oracle sees and derives in one step.
struct View {
    block: Block,
    position: Vec2,
    yaw: f32,
    effector: Vec2,
    /// Where the push should drive the block now (the path's next waypoint).
    direction: Vec2,
    /// Distance from the block to the task's goal.
    to_goal: f32,
    obstacles: Vec<Obstacle>,
}

impl Oracle {
    /// An oracle whose noise is drawn from `seed`.
    pub fn new(config: OracleConfig, seed: u64) -> Self {
        Self {
            config,
            phase: Phase::ToPrePush,
            rng: ChaCha8Rng::seed_from_u64(seed),
            separate_angle: None,
        }
    }

    /// The next action for the environment's episode.
    pub fn act(&mut self, env: &Tabletop) -> [f32; 2] {
        let (task, now) = (env.task(), env.scene());
        let goal = self.goal(task, &now, &env.start_scene());
        let view = View::new(task, &now, goal);
        let (delta, max_step) = self.decide(&view);
        let max_step = match self.phase {
            Phase::ToPrePush => max_step,
            _ => max_step * slowdown(view.to_goal),
        };
        let noise = Vec2::new(self.gaussian(), self.gaussian()) * self.config.noise;
        let delta = (delta.clamp_length_max(max_step) + noise).clamp_length_max(max_step);
        delta.to_array()
    }

    fn decide(&mut self, view: &View) -> (Vec2, f32) {
        self.advance_phase(view);
        self.motion(view)
    }

    /// Moves through the phases: travel behind the block, push, and re-orient whenever the
    /// push would not land on a face; re-approach when the block slips off the line.
    fn advance_phase(&mut self, view: &View) {
        let error = orientation_error(view.block.shape(), view.yaw, view.direction);
        let (threshold, settled) = orientation_thresholds(view.block.shape());
        let orient = Phase::Orient {
            counter_clockwise: error > 0.0,
        };
        self.phase = match self.phase {
            Phase::Orient {
                counter_clockwise: true,
            } if error < settled => Phase::ToPrePush,
            Phase::Orient {
                counter_clockwise: false,
            } if error > -settled => Phase::ToPrePush,
            Phase::Push if error.abs() > threshold => orient,
            Phase::Push if view.lost_contact() => Phase::ToPrePush,
            Phase::ToPrePush if view.pre_push().distance(view.effector) < ARRIVED => {
                if error.abs() > threshold {
                    orient
                } else {
                    Phase::Push
                }
            }
            unchanged => unchanged,
        };
    }

    /// The effector's next displacement and the largest step allowed for it.
    fn motion(&self, view: &View) -> (Vec2, f32) {
        match self.phase {
            Phase::ToPrePush => (view.travel_to(view.pre_push()) - view.effector, TRAVEL_STEP),
            Phase::Push => {
                let aim = view.position - view.direction * PUSH_DEPTH;
                (aim - view.effector, PUSH_STEP)
            }
            Phase::Orient { counter_clockwise } => {
                let turn = if counter_clockwise {
                    ORIENT_TURN
                } else {
                    -ORIENT_TURN
                };
                let around = (view.effector - view.position).normalize_or(-view.direction);
                let spot = view.position + Vec2::from_angle(turn).rotate(around) * ORIENT_RADIUS;
                (spot - view.effector, ORIENT_STEP)
            }
        }
    }

    /// The task's goal, except that separate may push the block out on any side of the
    /// others: its success test only asks for the right distance from them.
    fn goal(&mut self, task: &Task, now: &Scene, start: &Scene) -> Vec2 {
        match task {
            Task::Separate(separate) => {
                let angle = *self
                    .separate_angle
                    .get_or_insert_with(|| choose_separate_angle(task, separate, now));
                separate.centroid(now) + Vec2::from_angle(angle) * separate::MAGNITUDE
            }
            _ => task.goal(now, start),
        }
    }

    fn gaussian(&mut self) -> f32 {
        // Box-Muller.
        let u: f32 = self.rng.random_range(f32::EPSILON..1.0);
        let v: f32 = self.rng.random_range(0.0..TAU);
        (-2.0 * u.ln()).sqrt() * v.cos()
    }
}

impl View {
    fn new(task: &Task, now: &Scene, goal: Vec2) -> Self {
        let block = task.moved_block();
        let position = now.position(block);
        let direction = push_direction(position, goal, &block_obstacles(task, now)).0;
        let obstacles = now
            .positions()
            .map(|(b, p)| Obstacle {
                centre: p,
                radius: b.radius() + EFFECTOR_RADIUS + 0.003,
                soft_radius: b.radius() + EFFECTOR_RADIUS + 0.02,
            })
            .collect();
        Self {
            block,
            position,
            yaw: now.yaw(block),
            effector: now.effector(),
            direction,
            to_goal: position.distance(goal),
            obstacles,
        }
    }

    /// Behind the block on the push line, clear of its outline whatever its yaw.
    fn pre_push(&self) -> Vec2 {
        let back = self.block.radius() + EFFECTOR_RADIUS + PRE_PUSH_GAP;
        Rect::BOARD.clamp(self.position - self.direction * back)
    }

    /// The next point on a path around every block to `target`.
    fn travel_to(&self, target: Vec2) -> Vec2 {
        plan(self.effector, target, &self.obstacles, Rect::BOARD)
            .and_then(|p| p.first().copied())
            .unwrap_or(target)
    }

    /// The effector has slipped off the push line or lost the block.
    fn lost_contact(&self) -> bool {
        let to_block = self.position - self.effector;
        let angle = to_block.angle_to(self.direction).abs();
        let touching = self.block.radius() + EFFECTOR_RADIUS;
        angle > PUSH_LOST_ANGLE || to_block.length() > touching + PUSH_LOST_GAP
    }
}

/// The other blocks, as discs the pushed block's centre keeps out of.
fn block_obstacles(task: &Task, now: &Scene) -> Vec<Obstacle> {
    let block = task.moved_block();
    now.positions()
        .filter(|(b, _)| *b != block && !is_destination(task, *b))
        .map(|(b, p)| Obstacle {
            centre: p,
            radius: block.radius() + b.radius() - 0.01,
            soft_radius: block.radius() + b.radius() + 0.03,
        })
        .collect()
}

/// The unit direction to push the block in now (towards the first waypoint of a path round
/// the other blocks), and that path's length (infinite when there is none).
fn push_direction(position: Vec2, goal: Vec2, obstacles: &[Obstacle]) -> (Vec2, f32) {
    let bounds = shrink(Rect::BOARD, BLOCK_PATH_MARGIN);
    let goal = bounds.clamp(goal);
    let Some(path) = plan(position, goal, obstacles, bounds) else {
        return ((goal - position).normalize_or(Vec2::X), f32::INFINITY);
    };
    let waypoint = path
        .iter()
        .copied()
        .find(|w| w.distance(position) > WAYPOINT_REACHED)
        .unwrap_or(goal);
    let mut length = 0.0;
    let mut at = position;
    for w in &path {
        length += at.distance(*w);
        at = *w;
    }
    ((waypoint - position).normalize_or(Vec2::X), length)
}

/// Candidate sides for separate, evenly spaced round the others.
const SEPARATE_SIDES: usize = 16;
/// Cost of a side whose first push needs the effector where a block is, metres of path.
const BLOCKED_PRE_PUSH_COST: f32 = 0.3;

/// The side of the others to push the block out to: the shortest block path whose first
/// push the effector can get behind without shoving another block.
fn choose_separate_angle(task: &Task, separate: &Separate, now: &Scene) -> f32 {
    let centroid = separate.centroid(now);
    let block = separate.block;
    let position = now.position(block);
    let obstacles = block_obstacles(task, now);
    let base = (position - centroid).to_angle();
    let back = block.radius() + EFFECTOR_RADIUS + PRE_PUSH_GAP;
    let cost = |angle: f32| {
        let goal = centroid + Vec2::from_angle(angle) * separate::MAGNITUDE;
        if !shrink(Rect::BOARD, BLOCK_PATH_MARGIN).contains(goal) {
            return f32::INFINITY;
        }
        let (direction, length) = push_direction(position, goal, &obstacles);
        let pre_push = position - direction * back;
        let blocked = !Rect::BOARD.contains(pre_push)
            || now
                .positions()
                .any(|(b, p)| b != block && p.distance(pre_push) < b.radius() + EFFECTOR_RADIUS);
        length + if blocked { BLOCKED_PRE_PUSH_COST } else { 0.0 }
    };
    (0..SEPARATE_SIDES)
        .map(|k| base + TAU * k as f32 / SEPARATE_SIDES as f32)
        .min_by(|a, b| cost(*a).total_cmp(&cost(*b)))
        .expect("there is at least one side")
}

/// Block-to-block asks the moved block to reach this one: it is the goal, not an obstacle.
fn is_destination(task: &Task, block: Block) -> bool {
    matches!(task, Task::BlockToBlock(t) if t.target == block)
}

fn shrink(rect: Rect, margin: f32) -> Rect {
    Rect {
        min: rect.min + Vec2::splat(margin),
        max: rect.max - Vec2::splat(margin),
    }
}

fn slowdown(to_goal: f32) -> f32 {
    SLOWDOWN
        .iter()
        .find(|(d, _)| to_goal < *d)
        .map_or(1.0, |(_, f)| *f)
}

/// Rotational symmetry of the directions a shape is pushed in stably.
fn push_symmetry(shape: Shape) -> u32 {
    match shape {
        Shape::Moon => 2,
        Shape::Cube => 4,
        Shape::Star | Shape::Pentagon => 5,
    }
}

/// (start re-orienting above, stop below), radians; Language Table's values.
fn orientation_thresholds(shape: Shape) -> (f32, f32) {
    match shape {
        Shape::Moon => (0.25, 0.02),
        _ => (0.2, 0.03),
    }
}

/// How far the block must turn (counter-clockwise positive) for a push along `direction` to
/// land on a flat face, or a star's notch. Every shape is pushed stably along its local +y
/// and the directions its symmetry maps that to.
fn orientation_error(shape: Shape, yaw: f32, direction: Vec2) -> f32 {
    let period = TAU / push_symmetry(shape) as f32;
    let error = direction.to_angle() - yaw - FRAC_PI_2;
    (error + period / 2.0).rem_euclid(period) - period / 2.0
}

/// How the oracle did on one family.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FamilyScore {
    /// Which family.
    pub family: Family,
    /// Episodes that succeeded within the step limit.
    pub successes: usize,
    /// Episodes run.
    pub episodes: usize,
    /// Mean steps of the successful episodes.
    pub mean_steps: f32,
}

impl FamilyScore {
    /// Successes over episodes, in [0, 1].
    pub fn rate(&self) -> f64 {
        self.successes as f64 / self.episodes.max(1) as f64
    }
}

/// Runs one oracle episode to its end; returns whether it succeeded and the steps it took.
pub fn run_episode(env: &mut Tabletop, oracle: &mut Oracle) -> (bool, usize) {
    loop {
        let action = oracle.act(env);
        let outcome = env.advance(action);
        if outcome.done {
            return (outcome.success, env.steps());
        }
    }
}

/// The environment seed of oracle evaluation episode `index` of `family`.
pub fn evaluation_seed(seed: u64, family: Family, index: usize) -> u64 {
    derive(seed, family as u64, index as u64)
}

/// Runs `job(state, family, index)` for `episodes` indices of every family in parallel, each
/// rayon worker holding its own state made by `init`; results come back as (family, result).
pub fn per_family_episode<S, T: Send>(
    families: &[Family],
    episodes: usize,
    init: impl Fn() -> S + Sync + Send,
    job: impl Fn(&mut S, Family, usize) -> anyhow::Result<T> + Sync + Send,
) -> anyhow::Result<Vec<(Family, T)>> {
    let jobs: Vec<(Family, usize)> = families
        .iter()
        .flat_map(|f| (0..episodes).map(move |i| (*f, i)))
        .collect();
    jobs.par_iter()
        .map_init(init, |state, &(family, index)| {
            Ok((family, job(state, family, index)?))
        })
        .collect()
}

/// Runs `episodes` seeded episodes of each family in parallel, calling `progress` after
/// each, and scores them.
pub fn evaluate(
    tabletop: &TabletopConfig,
    oracle: OracleConfig,
    families: &[Family],
    episodes: usize,
    seed: u64,
    progress: &(dyn Fn() + Sync),
) -> anyhow::Result<Vec<FamilyScore>> {
    Tabletop::new(tabletop.clone())?;
    let outcomes = per_family_episode(
        families,
        episodes,
        || Tabletop::new(tabletop.clone()).expect("checked above"),
        |env, family, index| {
            let env_seed = evaluation_seed(seed, family, index);
            env.reset(env_seed, TaskSpec::Family(family))?;
            let outcome = run_episode(env, &mut Oracle::new(oracle, mix(env_seed)));
            progress();
            Ok(outcome)
        },
    )?;
    Ok(families
        .iter()
        .map(|family| {
            let mine: Vec<_> = outcomes
                .iter()
                .filter(|(f, _)| f == family)
                .map(|(_, o)| *o)
                .collect();
            let wins: Vec<usize> = mine.iter().filter(|(s, _)| *s).map(|(_, k)| *k).collect();
            FamilyScore {
                family: *family,
                successes: wins.len(),
                episodes: mine.len(),
                mean_steps: wins.iter().sum::<usize>() as f32 / wins.len().max(1) as f32,
            }
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orientation_error_is_zero_along_a_stable_push_and_wraps_by_symmetry() {
        let up = Vec2::from_angle(FRAC_PI_2);
        assert!(orientation_error(Shape::Cube, 0.0, up).abs() < 1e-6);
        assert!(orientation_error(Shape::Cube, FRAC_PI_2, up).abs() < 1e-6);
        let e = orientation_error(Shape::Cube, 0.1, up);
        assert!((e + 0.1).abs() < 1e-5, "{e}");
        // A moon turned a quarter is as wrong as it gets; a half turn is fine again.
        assert!((orientation_error(Shape::Moon, FRAC_PI_2, up).abs() - FRAC_PI_2).abs() < 1e-5);
        assert!(orientation_error(Shape::Moon, std::f32::consts::PI, up).abs() < 1e-5);
        let fifth = TAU / 5.0;
        assert!(orientation_error(Shape::Star, fifth, up).abs() < 1e-5);
        assert!(orientation_error(Shape::Pentagon, 0.3, up) < 0.0);
    }

    #[test]
    fn slows_down_only_near_the_goal() {
        assert_eq!(slowdown(0.5), 1.0);
        assert_eq!(slowdown(0.09), 0.6);
        assert_eq!(slowdown(0.01), 0.2);
    }
}
