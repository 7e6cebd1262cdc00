//! Seeded layouts with Language Table's reset constraints.

use super::blocks::Block;
use super::board::Rect;
use super::physics::{BlockState, Physics, SimState};
use super::scene::reference_position;
use rand::Rng;
use rapier2d::glamx::Vec2;
use std::f32::consts::TAU;

/// Block centres at reset are farther apart than this, metres.
pub const BLOCK_DISTANCE: f32 = 0.0175;
/// Block centres at reset are farther than this from the effector, metres.
pub const EFFECTOR_DISTANCE: f32 = 0.06;
/// Block outlines at reset are at least this far apart, metres. Language Table lets blocks
/// overlap and settles them with 200 physics steps; we never start them overlapping.
pub const BLOCK_CLEARANCE: f32 = 0.002;
/// Draws per block before the whole layout is drawn again (Language Table: 20).
const TRIES_PER_BLOCK: usize = 20;

/// A uniform point in `rect`.
fn uniform_in<R: Rng + ?Sized>(rect: Rect, rng: &mut R) -> Vec2 {
    Vec2::new(
        rng.random_range(rect.min.x..rect.max.x),
        rng.random_range(rect.min.y..rect.max.y),
    )
}

/// Draws the effector and then every block uniformly in the reset area with uniform yaw,
/// keeping centres apart, blocks clear of the effector and of each other. The distances
/// are Language Table's, between block translations ([`reference_position`]).
pub fn sample_layout<R: Rng + ?Sized>(
    blocks: &[Block],
    physics: &Physics,
    rng: &mut R,
) -> SimState {
    let effector = uniform_in(Rect::RESET, rng);
    loop {
        if let Some(placed) = place_blocks(blocks, effector, physics, rng) {
            return SimState {
                blocks: placed,
                effector,
            };
        }
    }
}

fn place_blocks<R: Rng + ?Sized>(
    blocks: &[Block],
    effector: Vec2,
    physics: &Physics,
    rng: &mut R,
) -> Option<Vec<BlockState>> {
    let mut placed: Vec<BlockState> = Vec::with_capacity(blocks.len());
    for index in 0..blocks.len() {
        let at = |i: usize, state: &BlockState| reference_position(blocks[i], state);
        let fits = |candidate: &BlockState| {
            let origin = at(index, candidate);
            origin.distance(effector) > EFFECTOR_DISTANCE
                && placed.iter().enumerate().all(|(other, p)| {
                    at(other, p).distance(origin) > BLOCK_DISTANCE
                        && physics.clearance(index, candidate, other, p) > BLOCK_CLEARANCE
                })
        };
        let block = (0..TRIES_PER_BLOCK)
            .map(|_| {
                let position = uniform_in(Rect::RESET, rng);
                BlockState::at_rest(position, rng.random_range(0.0..TAU))
            })
            .find(fits)?;
        placed.push(block);
    }
    Some(placed)
}
