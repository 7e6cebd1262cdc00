//! The five task families: what each asks, how it is phrased, and when it has succeeded.
//!
//! A [`Task`] says what to do in terms of blocks and places ("the red moon to the top left
//! corner"); the layout it is carried out on is the episode's. Success tests read the table
//! now and, where a task refers to where things started, the table at reset.

mod block_to_absolute;
mod block_to_block;
mod block_to_block_relative;
mod block_to_relative;
mod direction;
pub mod separate;

pub use block_to_absolute::{BlockToAbsoluteLocation, Location};
pub use block_to_block::BlockToBlock;
pub use block_to_block_relative::BlockToBlockRelativeLocation;
pub use block_to_relative::{BlockToRelativeLocation, Magnitude};
pub use direction::Direction;
pub use separate::Separate;

use super::blocks::Block;
use super::scene::Scene;
use rand::Rng;
use rapier2d::glamx::Vec2;
use serde::{Deserialize, Serialize};

/// One of Language Table's five task families.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// "slide the red moon next to the blue cube"
    BlockToBlock,
    /// "push the star to the top left corner"
    BlockToAbsoluteLocation,
    /// "push the blue cube left"
    BlockToRelativeLocation,
    /// "put the star to the bottom left side of the red moon"
    BlockToBlockRelativeLocation,
    /// "pull the yellow pentagon apart from the blue moon"
    Separate,
}

impl Family {
    /// All five, in a fixed order.
    pub const ALL: [Family; 5] = [
        Family::BlockToBlock,
        Family::BlockToAbsoluteLocation,
        Family::BlockToRelativeLocation,
        Family::BlockToBlockRelativeLocation,
        Family::Separate,
    ];

    /// The snake_case name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Family::BlockToBlock => "block_to_block",
            Family::BlockToAbsoluteLocation => "block_to_absolute_location",
            Family::BlockToRelativeLocation => "block_to_relative_location",
            Family::BlockToBlockRelativeLocation => "block_to_block_relative_location",
            Family::Separate => "separate",
        }
    }

    /// Parses [`Family::name`].
    pub fn from_name(name: &str) -> anyhow::Result<Self> {
        Family::ALL
            .into_iter()
            .find(|f| f.name() == name)
            .ok_or_else(|| {
                let known: Vec<_> = Family::ALL.iter().map(|f| f.name()).collect();
                anyhow::anyhow!("unknown task family '{name}' (known: {})", known.join(", "))
            })
    }
}

impl std::fmt::Display for Family {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A concrete task of one family.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "family", rename_all = "snake_case")]
pub enum Task {
    /// See [`BlockToBlock`].
    BlockToBlock(BlockToBlock),
    /// See [`BlockToAbsoluteLocation`].
    BlockToAbsoluteLocation(BlockToAbsoluteLocation),
    /// See [`BlockToRelativeLocation`].
    BlockToRelativeLocation(BlockToRelativeLocation),
    /// See [`BlockToBlockRelativeLocation`].
    BlockToBlockRelativeLocation(BlockToBlockRelativeLocation),
    /// See [`Separate`].
    Separate(Separate),
}

/// What every family answers; [`Task`] dispatches to it.
pub trait Objective {
    /// The block the task asks to move.
    fn moved_block(&self) -> Block;
    /// Every block the task mentions (all must be on the table).
    fn blocks(&self) -> Vec<Block>;
    /// Where the moved block should go, given the table now and at reset.
    fn goal(&self, now: &Scene, start: &Scene) -> Vec2;
    /// Language Table's success test.
    fn success(&self, now: &Scene, start: &Scene) -> bool;
    /// Whether an episode may start from this layout: targets on the board and the task not
    /// already done.
    fn valid_start(&self, scene: &Scene) -> bool;
    /// One instruction drawn from the family's templates and synonyms.
    fn instruction(&self, on_table: &[Block], rng: &mut dyn rand::RngCore) -> String;
    /// Where the moved block's [`Scene::position`] must be for success (for drawing; the
    /// success test is the authority).
    fn region(&self, now: &Scene, start: &Scene) -> Region;
}

/// A region of the board, in metres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Region {
    /// Points closer than `radius` to `centre`.
    Disc {
        /// Centre.
        centre: Vec2,
        /// Radius.
        radius: f32,
    },
    /// Points closer than `radius` to the segment `from`-`to`.
    Capsule {
        /// One end.
        from: Vec2,
        /// The other end.
        to: Vec2,
        /// Radius.
        radius: f32,
    },
}

impl Task {
    /// The family this task belongs to.
    pub fn family(&self) -> Family {
        match self {
            Task::BlockToBlock(_) => Family::BlockToBlock,
            Task::BlockToAbsoluteLocation(_) => Family::BlockToAbsoluteLocation,
            Task::BlockToRelativeLocation(_) => Family::BlockToRelativeLocation,
            Task::BlockToBlockRelativeLocation(_) => Family::BlockToBlockRelativeLocation,
            Task::Separate(_) => Family::Separate,
        }
    }

    /// Samples a task of `family` suited to this layout, as Language Table's reward resets
    /// do; `None` when the layout admits none (the caller draws a new layout).
    pub fn sample<R: Rng + ?Sized>(family: Family, scene: &Scene, rng: &mut R) -> Option<Task> {
        let task = match family {
            Family::BlockToBlock => Task::BlockToBlock(BlockToBlock::sample(scene, rng)?),
            Family::BlockToAbsoluteLocation => {
                Task::BlockToAbsoluteLocation(BlockToAbsoluteLocation::sample(scene, rng)?)
            }
            Family::BlockToRelativeLocation => {
                Task::BlockToRelativeLocation(BlockToRelativeLocation::sample(scene, rng)?)
            }
            Family::BlockToBlockRelativeLocation => Task::BlockToBlockRelativeLocation(
                BlockToBlockRelativeLocation::sample(scene, rng)?,
            ),
            Family::Separate => Task::Separate(Separate::sample(scene)?),
        };
        task.valid_start(scene).then_some(task)
    }

    fn objective(&self) -> &dyn Objective {
        match self {
            Task::BlockToBlock(t) => t,
            Task::BlockToAbsoluteLocation(t) => t,
            Task::BlockToRelativeLocation(t) => t,
            Task::BlockToBlockRelativeLocation(t) => t,
            Task::Separate(t) => t,
        }
    }
}

impl Objective for Task {
    fn moved_block(&self) -> Block {
        self.objective().moved_block()
    }
    fn blocks(&self) -> Vec<Block> {
        self.objective().blocks()
    }
    fn goal(&self, now: &Scene, start: &Scene) -> Vec2 {
        self.objective().goal(now, start)
    }
    fn success(&self, now: &Scene, start: &Scene) -> bool {
        self.objective().success(now, start)
    }
    fn valid_start(&self, scene: &Scene) -> bool {
        self.objective().valid_start(scene)
    }
    fn instruction(&self, on_table: &[Block], rng: &mut dyn rand::RngCore) -> String {
        self.objective().instruction(on_table, rng)
    }
    fn region(&self, now: &Scene, start: &Scene) -> Region {
        self.objective().region(now, start)
    }
}

/// Two distinct blocks from the table, uniformly.
pub(crate) fn two_blocks<R: Rng + ?Sized>(scene: &Scene, rng: &mut R) -> (Block, Block) {
    let n = scene.blocks.len();
    let a = rng.random_range(0..n);
    let b = (a + rng.random_range(1..n)) % n;
    (scene.blocks[a], scene.blocks[b])
}

/// One block from the table, uniformly.
pub(crate) fn one_block<R: Rng + ?Sized>(scene: &Scene, rng: &mut R) -> Block {
    scene.blocks[rng.random_range(0..scene.blocks.len())]
}

/// Strictly inside the board shrunk by the reset margin, as Language Table's
/// `target_inside_bounds`.
pub(crate) fn inside_reset_bounds(p: Vec2) -> bool {
    let r = super::board::Rect::RESET;
    p.cmpgt(r.min).all() && p.cmplt(r.max).all()
}

#[cfg(test)]
pub(crate) mod testing {
    //! Hand-built layouts for the success tests.

    use crate::env::tabletop::blocks::Block;
    use crate::env::tabletop::physics::{BlockState, SimState};
    use rapier2d::glamx::Vec2;

    /// A state with `blocks` at the given centres, yaw 0, the effector far away.
    pub fn layout(blocks: &[(Block, Vec2)]) -> (Vec<Block>, SimState) {
        let state = SimState {
            blocks: blocks
                .iter()
                .map(|(_, p)| BlockState::at_rest(*p, 0.0))
                .collect(),
            effector: Vec2::new(0.58, 0.29),
        };
        (blocks.iter().map(|(b, _)| *b).collect(), state)
    }

    /// A fixed seeded generator for instruction tests.
    pub fn rng() -> rand_chacha::ChaCha8Rng {
        rand::SeedableRng::seed_from_u64(7)
    }

    /// Draws `n` instructions for `task` on the full table.
    pub fn draws(task: &impl super::Objective, n: usize) -> Vec<String> {
        let mut rng = rng();
        (0..n)
            .map(|_| task.instruction(&Block::ALL, &mut rng))
            .collect()
    }

    /// Fails with the phrases no instruction contains.
    pub fn assert_covers(texts: &[String], phrases: &[&str]) {
        let missing: Vec<_> = phrases
            .iter()
            .filter(|p| !texts.iter().any(|t| t.contains(*p)))
            .collect();
        assert!(missing.is_empty(), "never used: {missing:?}");
    }
}
