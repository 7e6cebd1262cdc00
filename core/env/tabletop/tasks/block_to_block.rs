//! "slide the red moon next to the blue cube"

use super::{Objective, Region, two_blocks};
use crate::env::tabletop::blocks::Block;
use crate::env::tabletop::language::{PUSH_VERBS, block_name, pick};
use crate::env::tabletop::scene::Scene;
use rand::Rng;
use rapier2d::glamx::Vec2;
use serde::{Deserialize, Serialize};

/// Success when the two centres are closer than this, metres.
pub const TARGET_DISTANCE: f32 = 0.05;
/// Resets need the two blocks at least this far apart.
pub const RESET_DISTANCE: f32 = TARGET_DISTANCE + 0.01;
const PREPOSITIONS: [&str; 4] = ["to the", "towards the", "close to the", "next to the"];
/// Pairs tried per layout before asking for a new one (Language Table: 10).
const TRIES: usize = 10;

/// Push `block` until it touches `target`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BlockToBlock {
    /// The block to push.
    pub block: Block,
    /// The block to push it to.
    pub target: Block,
}

impl BlockToBlock {
    /// Two blocks at least [`RESET_DISTANCE`] apart.
    pub fn sample<R: Rng + ?Sized>(scene: &Scene, rng: &mut R) -> Option<Self> {
        (0..TRIES).find_map(|_| {
            let (block, target) = two_blocks(scene, rng);
            let task = Self { block, target };
            task.valid_start(scene).then_some(task)
        })
    }

    fn distance(&self, scene: &Scene) -> f32 {
        scene
            .position(self.block)
            .distance(scene.position(self.target))
    }
}

impl Objective for BlockToBlock {
    fn moved_block(&self) -> Block {
        self.block
    }

    fn blocks(&self) -> Vec<Block> {
        vec![self.block, self.target]
    }

    fn goal(&self, now: &Scene, _start: &Scene) -> Vec2 {
        now.position(self.target)
    }

    fn success(&self, now: &Scene, _start: &Scene) -> bool {
        self.distance(now) < TARGET_DISTANCE
    }

    fn valid_start(&self, scene: &Scene) -> bool {
        self.block != self.target && self.distance(scene) >= RESET_DISTANCE
    }

    fn instruction(&self, on_table: &[Block], rng: &mut dyn rand::RngCore) -> String {
        let verb = pick(&PUSH_VERBS, rng);
        let block = block_name(self.block, on_table, rng);
        let target = block_name(self.target, on_table, rng);
        let preposition = pick(&PREPOSITIONS, rng);
        format!("{verb} {block} {preposition} {target}")
    }

    fn region(&self, now: &Scene, _start: &Scene) -> Region {
        Region::Disc {
            centre: now.position(self.target),
            radius: TARGET_DISTANCE,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::tabletop::tasks::testing::{layout, rng};

    const TASK: BlockToBlock = BlockToBlock {
        block: Block::RedMoon,
        target: Block::BlueCube,
    };

    fn scene_at(gap: f32) -> (Vec<Block>, crate::env::tabletop::physics::SimState) {
        layout(&[
            (Block::RedMoon, Vec2::new(0.3, 0.0)),
            (Block::BlueCube, Vec2::new(0.3 + gap * 0.6, gap * 0.8)),
        ])
    }

    #[test]
    fn succeeds_just_inside_five_centimetres_and_not_at_or_beyond() {
        for (gap, expected) in [(0.0499, true), (0.0501, false), (0.2, false)] {
            let (blocks, state) = scene_at(gap);
            let scene = Scene::new(&blocks, &state);
            assert_eq!(TASK.success(&scene, &scene), expected, "gap {gap}");
        }
    }

    #[test]
    fn a_pentagon_is_measured_from_its_mesh_origin_not_its_box_centre() {
        // At yaw 0 the pentagon's mesh origin lies 2.95 mm below (-y) its box centre.
        let task = BlockToBlock {
            block: Block::RedPentagon,
            target: Block::BlueCube,
        };
        let cube = Vec2::new(0.3, 0.0);
        for (centre_y, expected) in [(0.0510, true), (-0.0490, false)] {
            let (blocks, state) = layout(&[
                (Block::RedPentagon, cube + Vec2::new(0.0, centre_y)),
                (Block::BlueCube, cube),
            ]);
            let scene = Scene::new(&blocks, &state);
            assert_eq!(
                task.success(&scene, &scene),
                expected,
                "centre at {centre_y}"
            );
        }
    }

    #[test]
    fn resets_need_six_centimetres() {
        for (gap, expected) in [(0.0599, false), (0.0601, true)] {
            let (blocks, state) = scene_at(gap);
            assert_eq!(
                TASK.valid_start(&Scene::new(&blocks, &state)),
                expected,
                "gap {gap}"
            );
        }
    }

    #[test]
    fn instructions_use_every_verb_and_preposition() {
        let texts = crate::env::tabletop::tasks::testing::draws(&TASK, 300);
        crate::env::tabletop::tasks::testing::assert_covers(&texts, &PUSH_VERBS);
        crate::env::tabletop::tasks::testing::assert_covers(&texts, &PREPOSITIONS);
    }

    #[test]
    fn instructions_name_both_blocks() {
        let mut rng = rng();
        for _ in 0..20 {
            let text = TASK.instruction(&Block::ALL, &mut rng);
            assert!(
                text.contains("red moon") && text.contains("blue cube"),
                "{text}"
            );
            assert!(PUSH_VERBS.iter().any(|v| text.starts_with(v)), "{text}");
        }
    }
}
