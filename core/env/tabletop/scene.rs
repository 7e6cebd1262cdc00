//! A read-only view of the table: which blocks are where.

use super::blocks::Block;
use super::physics::{BlockState, SimState};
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

    /// Where Language Table says `block` is: its mesh origin ([`Shape::origin`]), which
    /// every success test, goal and reset distance measures from.
    ///
    /// [`Shape::origin`]: super::blocks::Shape::origin
    pub fn position(&self, block: Block) -> Vec2 {
        reference_position(block, &self.state.blocks[self.index(block)])
    }

    /// Yaw of `block`, radians.
    pub fn yaw(&self, block: Block) -> f32 {
        self.state.blocks[self.index(block)].yaw()
    }

    /// The effector's position.
    pub fn effector(&self) -> Vec2 {
        self.state.effector
    }

    /// Every block with its [`Scene::position`].
    pub fn positions(&self) -> impl Iterator<Item = (Block, Vec2)> + '_ {
        self.blocks
            .iter()
            .zip(&self.state.blocks)
            .map(|(b, s)| (*b, reference_position(*b, s)))
    }
}

/// `block`'s mesh origin on the board when it is posed as `state` (whose position is the
/// bounding-box centre, as the physics and the renderer hold it).
pub fn reference_position(block: Block, state: &BlockState) -> Vec2 {
    state.to_world(block.shape().origin())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f32::consts::FRAC_PI_2;

    #[test]
    fn a_pentagon_is_where_its_mesh_origin_is_and_other_blocks_at_their_centre() {
        let centre = Vec2::new(0.3, 0.1);
        let blocks = [Block::RedPentagon, Block::BlueCube];
        for (yaw, shift) in [
            (0.0, Vec2::new(0.0, -0.00295)),
            (FRAC_PI_2, Vec2::new(0.00295, 0.0)),
        ] {
            let state = SimState {
                blocks: vec![BlockState::at_rest(centre, yaw); 2],
                effector: Vec2::new(0.5, 0.2),
            };
            let scene = Scene::new(&blocks, &state);
            let pentagon = scene.position(Block::RedPentagon);
            assert!(
                pentagon.distance(centre + shift) < 1e-7,
                "yaw {yaw}: {pentagon}"
            );
            assert_eq!(scene.position(Block::BlueCube), centre);
            let listed: Vec<_> = scene.positions().map(|(_, p)| p).collect();
            assert_eq!(listed, [pentagon, centre]);
        }
    }
}
