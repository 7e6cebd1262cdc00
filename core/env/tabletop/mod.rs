//! A Rust mirror of Google's Language Table: eight blocks on a board, pushed by a
//! cylindrical effector that moves in the plane.
//!
//! [`Tabletop`] is the environment: seeded resets that honour Language Table's constraints,
//! 2-D delta actions, rapier2d physics, top-down frames, and exact state snapshots.

pub mod blocks;
pub mod board;
pub mod language;
pub mod mirror;
pub mod oracle;

pub mod physics;
mod planner;

pub mod render;
pub mod reset;
pub mod scene;
pub mod tasks;

use crate::env::{Environment, Frame, Outcome, Transition};
use anyhow::Context;
use blocks::{Block, BlockSet};
use board::Rect;
use physics::{Physics, SimState};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rapier2d::glamx::Vec2;
use render::Renderer;
use scene::Scene;
use serde::{Deserialize, Serialize};
use tasks::{Family, Objective, Task};

/// Largest movement of the effector's target per step along each axis, metres.
pub const MAX_ACTION: f32 = 0.1;
/// Episodes end after this many steps (Language Table's evaluation limit).
pub const MAX_STEPS: usize = 200;
/// Layouts drawn for one reset before giving up on the task.
const MAX_LAYOUTS: usize = 10_000;

/// How the tabletop is set up; everything that changes what an episode looks like.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TabletopConfig {
    /// Which blocks are on the table.
    pub block_set: BlockSet,
    /// Frame width in pixels.
    pub width: u32,
    /// Frame height in pixels.
    pub height: u32,
    /// Steps before an episode ends unsolved.
    pub max_steps: usize,
}

impl Default for TabletopConfig {
    fn default() -> Self {
        Self {
            block_set: BlockSet::Eight,
            width: 64,
            height: 64,
            max_steps: MAX_STEPS,
        }
    }
}

/// What a reset asks for.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskSpec {
    /// Any task of this family that suits the drawn layout.
    Family(Family),
    /// This task, on a layout drawn until it is a valid start for it.
    Exact(Task),
}

/// A complete snapshot of an episode.
#[derive(Clone, Debug, PartialEq)]
pub struct TabletopState {
    /// Blocks and effector now.
    pub sim: SimState,
    /// Blocks and effector at reset (some success tests refer to them).
    pub start: SimState,
    /// The task.
    pub task: Task,
    /// The instruction drawn at reset.
    pub instruction: String,
    /// Steps taken so far.
    pub steps: usize,
}

/// The tabletop environment.
pub struct Tabletop {
    config: TabletopConfig,
    physics: Physics,
    renderer: Renderer,
    episode: TabletopState,
}

impl Tabletop {
    /// An environment, holding the episode of seed 0 for block-to-block until reset.
    pub fn new(config: TabletopConfig) -> anyhow::Result<Self> {
        let blocks = config.block_set.blocks();
        let physics = Physics::new(blocks);
        let renderer = Renderer::new(blocks, config.width, config.height)?;
        let first = TaskSpec::Family(Family::BlockToBlock);
        let episode = draw_start(blocks, &physics, 0, &first)?;
        Ok(Self {
            config,
            physics,
            renderer,
            episode,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &TabletopConfig {
        &self.config
    }

    /// The blocks on the table, in state order.
    pub fn blocks(&self) -> &'static [Block] {
        self.config.block_set.blocks()
    }

    /// The table now.
    pub fn scene(&self) -> Scene<'_> {
        Scene::new(self.blocks(), &self.episode.sim)
    }

    /// The table at reset.
    pub fn start_scene(&self) -> Scene<'_> {
        Scene::new(self.blocks(), &self.episode.start)
    }

    /// The episode's task.
    pub fn task(&self) -> &Task {
        &self.episode.task
    }

    /// The instruction drawn at reset.
    pub fn instruction(&self) -> &str {
        &self.episode.instruction
    }

    /// Steps taken since reset.
    pub fn steps(&self) -> usize {
        self.episode.steps
    }

    /// Whether the task's success test holds now.
    pub fn success(&self) -> bool {
        self.episode
            .task
            .success(&self.scene(), &self.start_scene())
    }

    /// Distance from the moved block to where the task wants it, metres.
    pub fn distance_to_goal(&self) -> f32 {
        let (now, start) = (self.scene(), self.start_scene());
        let goal = self.episode.task.goal(&now, &start);
        now.position(self.episode.task.moved_block()).distance(goal)
    }

    /// Steps the physics without rendering; [`Environment::step`] is this plus a frame.
    pub fn advance(&mut self, action: [f32; 2]) -> Outcome {
        let mut delta = Vec2::from(action);
        if !delta.is_finite() {
            delta = Vec2::ZERO;
        }
        let delta = delta.clamp(Vec2::splat(-MAX_ACTION), Vec2::splat(MAX_ACTION));
        let target = Rect::BOARD.clamp(self.episode.sim.effector + delta);
        self.episode.sim = self.physics.advance(&self.episode.sim, target);
        self.episode.steps += 1;
        let success = self.success();
        let done = success || self.episode.steps >= self.config.max_steps;
        Outcome {
            reward: if success { 1.0 } else { 0.0 },
            done,
            success,
        }
    }

    /// The current frame with the goal region drawn in, for people (never a policy input).
    pub fn render_annotated(&mut self) -> Frame {
        let region = self.episode.task.region(&self.scene(), &self.start_scene());
        let scene = Scene::new(self.config.block_set.blocks(), &self.episode.sim);
        self.renderer.render_annotated(&scene, &region)
    }
}

/// Draws layouts from `seed` until one is a valid start for `spec`.
fn draw_start(
    blocks: &[Block],
    physics: &Physics,
    seed: u64,
    spec: &TaskSpec,
) -> anyhow::Result<TabletopState> {
    if let TaskSpec::Exact(task) = spec
        && let Some(missing) = task.blocks().into_iter().find(|b| !blocks.contains(b))
    {
        anyhow::bail!(
            "the task needs the {} but it is not on the table",
            missing.full_name()
        );
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for _ in 0..MAX_LAYOUTS {
        let sim = reset::sample_layout(blocks, physics, &mut rng);
        let scene = Scene::new(blocks, &sim);
        let task = match spec {
            TaskSpec::Family(family) => Task::sample(*family, &scene, &mut rng),
            TaskSpec::Exact(task) => task.valid_start(&scene).then(|| task.clone()),
        };
        if let Some(task) = task {
            let instruction = task.instruction(blocks, &mut rng);
            return Ok(TabletopState {
                start: sim.clone(),
                sim,
                task,
                instruction,
                steps: 0,
            });
        }
    }
    anyhow::bail!("no layout in {MAX_LAYOUTS} draws is a valid start for {spec:?}")
}

impl Environment for Tabletop {
    type Action = [f32; 2];
    type Task = TaskSpec;
    type State = TabletopState;

    fn reset(&mut self, seed: u64, task: TaskSpec) -> anyhow::Result<Frame> {
        self.episode = draw_start(self.blocks(), &self.physics, seed, &task)
            .with_context(|| format!("resetting the tabletop with seed {seed}"))?;
        Ok(self.render())
    }

    fn step(&mut self, action: &[f32; 2]) -> Transition {
        let outcome = self.advance(*action);
        Transition {
            observation: self.render(),
            outcome,
        }
    }

    fn render(&mut self) -> Frame {
        let scene = Scene::new(self.config.block_set.blocks(), &self.episode.sim);
        self.renderer.render(&scene)
    }

    fn save(&self) -> TabletopState {
        self.episode.clone()
    }

    fn restore(&mut self, state: &TabletopState) {
        self.episode = state.clone();
    }
}
