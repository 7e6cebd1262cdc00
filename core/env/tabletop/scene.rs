//! A read-only view of the table: which blocks are where.

use super::blocks::Block;
use super::physics::SimState;
use rapier2d::glamx::Vec2;

/// The blocks on the table and their simulator state, indexed the same way.
#[derive(Clone, Copy, Debug)]
pub struct Scene<'a> {
    /// Blocks on the table, in the block set's order.
    pub blocks: &'a [Block],
    /// Their poses and velocities, and the effector.
    pub state: &'a SimState,
}

impl<'a> Scene<'a> {
    /// Pairs a block list with a state of the same length.
    pub fn new(blocks: &'a [Block], state: &'a SimState) -> Self {
        debug_assert_eq!(blocks.len(), state.blocks.len());
        Self { blocks, state }
    }

    /// Whether `block` is on the table.
    pub fn contains(&self, block: Block) -> bool {
        self.blocks.contains(&block)
    }

    /// Index of `block` in the state.
    ///
    /// # Panics
    /// If the block is not on the table; tasks are checked against the table at reset.
    pub fn index(&self, block: Block) -> usize {
        self.blocks
            .iter()
            .position(|b| *b == block)
            .unwrap_or_else(|| panic!("{block:?} is not on the table"))
    }

    /// Centre of `block`.
    pub fn position(&self, block: Block) -> Vec2 {
        self.state.blocks[self.index(block)].position
    }

    /// Yaw of `block`, radians.
    pub fn yaw(&self, block: Block) -> f32 {
        self.state.blocks[self.index(block)].yaw()
    }

    /// The effector's position.
    pub fn effector(&self) -> Vec2 {
        self.state.effector
    }

    /// Every block with its centre.
    pub fn positions(&self) -> impl Iterator<Item = (Block, Vec2)> + '_ {
        self.blocks
            .iter()
            .zip(&self.state.blocks)
            .map(|(b, s)| (*b, s.position))
    }
}
