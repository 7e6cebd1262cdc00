//! "pull the yellow pentagon apart from the blue moon"

use super::{Objective, Region, inside_reset_bounds};
use crate::env::tabletop::blocks::Block;
use crate::env::tabletop::language::{block_name, pick};
use crate::env::tabletop::scene::Scene;
use rand::Rng;
use rapier2d::glamx::Vec2;
use serde::{Deserialize, Serialize};

/// Blocks closer than this count as joined, metres.
pub const JOINED_THRESHOLD: f32 = 0.08;
/// The target lies this far from the centroid of the blocks to leave, metres.
pub const MAGNITUDE: f32 = 0.1;
/// Success radius around the target, metres.
pub const TARGET_DISTANCE: f32 = 0.025;
const TEMPLATES: [&str; 3] = [
    "pull the {0} apart from the {1}",
    "move the {0} away from the {1}",
    "separate the {0} from the {1}",
];
const GROUP: [&str; 3] = ["group", "clump", "group of blocks"];

/// Push `block` away from the blocks it touches.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Separate {
    /// The block to push away.
    pub block: Block,
    /// The blocks to leave, nearest first.
    pub from: Vec<Block>,
}

impl Separate {
    /// Language Table's choice, which draws nothing at random: the block whose joined
    /// neighbours (closer than [`JOINED_THRESHOLD`]) are nearest on average, pushed away
    /// from them. `None` when no two blocks are joined.
    pub fn sample(scene: &Scene) -> Option<Self> {
        let mut best: Option<(f32, Separate)> = None;
        for (block, p) in scene.positions() {
            let mut near: Vec<(f32, Block)> = scene
                .positions()
                .filter(|(other, _)| *other != block)
                .map(|(other, q)| (p.distance(q), other))
                .filter(|(d, _)| *d < JOINED_THRESHOLD)
                .collect();
            if near.is_empty() {
                continue;
            }
            near.sort_by(|a, b| a.0.total_cmp(&b.0));
            let mean = near.iter().map(|(d, _)| d).sum::<f32>() / near.len() as f32;
            if best.as_ref().is_none_or(|(m, _)| mean < *m) {
                let from = near.into_iter().map(|(_, b)| b).collect();
                best = Some((mean, Separate { block, from }));
            }
        }
        best.map(|(_, task)| task)
    }

    /// Centre of the blocks to leave.
    pub fn centroid(&self, now: &Scene) -> Vec2 {
        let sum: Vec2 = self.from.iter().map(|b| now.position(*b)).sum();
        sum / self.from.len() as f32
    }
}

impl Objective for Separate {
    fn moved_block(&self) -> Block {
        self.block
    }

    fn blocks(&self) -> Vec<Block> {
        std::iter::once(self.block)
            .chain(self.from.iter().copied())
            .collect()
    }

    /// [`MAGNITUDE`] from the centroid, on the ray from the centroid through the block; it
    /// moves as the blocks do.
    fn goal(&self, now: &Scene, _start: &Scene) -> Vec2 {
        let centroid = self.centroid(now);
        let away = now.position(self.block) - centroid;
        centroid + away / (away.length() + f32::EPSILON) * MAGNITUDE
    }

    fn success(&self, now: &Scene, start: &Scene) -> bool {
        now.position(self.block).distance(self.goal(now, start)) < TARGET_DISTANCE
    }

    /// Language Table's separate reset asks only for a target on the board: a start that
    /// already solves the task is kept (unlike the other families').
    fn valid_start(&self, scene: &Scene) -> bool {
        !self.from.is_empty()
            && !self.from.contains(&self.block)
            && inside_reset_bounds(self.goal(scene, scene))
    }

    fn instruction(&self, on_table: &[Block], rng: &mut dyn rand::RngCore) -> String {
        let group = pick(&GROUP, rng);
        let block = block_name(self.block, on_table, rng);
        let names: Vec<_> = self
            .from
            .iter()
            .map(|b| block_name(*b, on_table, rng))
            .collect();
        let others = match names.as_slice() {
            [one] => one.clone(),
            [a, b] => format!("{a} and {b}"),
            [a, b, c] if rng.random_bool(0.5) => format!("{a}, {b}, and {c}"),
            _ => group.to_string(),
        };
        pick(&TEMPLATES, rng)
            .replace("{0}", &block)
            .replace("{1}", &others)
    }

    fn region(&self, now: &Scene, start: &Scene) -> Region {
        Region::Disc {
            centre: self.goal(now, start),
            radius: TARGET_DISTANCE,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::tabletop::tasks::testing::{layout, rng};

    fn pair_task() -> Separate {
        Separate {
            block: Block::YellowPentagon,
            from: vec![Block::BlueMoon],
        }
    }

    /// Where to put the pentagon's bounding-box centre (at yaw 0) for its mesh origin, the
    /// point the test measures from, to be at `origin`.
    fn pentagon_centre(origin: Vec2) -> Vec2 {
        origin - crate::env::tabletop::blocks::Shape::Pentagon.origin()
    }

    fn success_at(distance: f32) -> bool {
        let moon = Vec2::new(0.35, 0.0);
        let origin = moon + Vec2::new(0.8, 0.6) * distance;
        let (blocks, state) = layout(&[
            (Block::YellowPentagon, pentagon_centre(origin)),
            (Block::BlueMoon, moon),
        ]);
        let scene = Scene::new(&blocks, &state);
        pair_task().success(&scene, &scene)
    }

    #[test]
    fn succeeds_within_two_and_a_half_centimetres_of_ten_from_the_others() {
        assert!(!success_at(0.0749));
        assert!(success_at(0.0751));
        assert!(success_at(0.1));
        assert!(success_at(0.1249));
        assert!(!success_at(0.1251));
    }

    #[test]
    fn a_start_that_is_already_solved_is_kept() {
        use crate::env::tabletop::tasks::{Family, Task};
        // The pentagon sits 7.6 cm from the moon, inside 2.5 cm of the target 10 cm out.
        let moon = Vec2::new(0.35, 0.0);
        let (blocks, state) = layout(&[
            (
                Block::YellowPentagon,
                pentagon_centre(moon + Vec2::new(0.0, 0.076)),
            ),
            (Block::BlueMoon, moon),
        ]);
        let scene = Scene::new(&blocks, &state);
        let task = Task::sample(Family::Separate, &scene, &mut rng()).expect("a valid start");
        assert_eq!(task, Task::Separate(pair_task()));
        assert!(task.success(&scene, &scene));
    }

    #[test]
    fn picks_the_block_nearest_its_neighbours_and_leaves_them() {
        let (blocks, state) = layout(&[
            (Block::RedMoon, Vec2::new(0.30, 0.00)),
            (Block::BlueCube, Vec2::new(0.30, 0.045)),
            (Block::GreenStar, Vec2::new(0.30, 0.11)),
            (Block::YellowPentagon, Vec2::new(0.50, -0.2)),
        ]);
        let task = Separate::sample(&Scene::new(&blocks, &state)).expect("two blocks are joined");
        // The cube has the moon 4.5 cm away and the star 6.5 cm: mean 5.5 cm. The moon has
        // only the cube (4.5 cm), so it wins.
        assert_eq!(task.block, Block::RedMoon);
        assert_eq!(task.from, vec![Block::BlueCube]);
    }

    #[test]
    fn no_task_when_nothing_is_joined() {
        let (blocks, state) = layout(&[
            (Block::RedMoon, Vec2::new(0.30, 0.0)),
            (Block::BlueCube, Vec2::new(0.30, 0.081)),
        ]);
        assert!(Separate::sample(&Scene::new(&blocks, &state)).is_none());
    }

    #[test]
    fn instructions_use_every_template_and_list_two_or_three_blocks() {
        use crate::env::tabletop::tasks::testing::{assert_covers, draws};
        let two = Separate {
            block: Block::RedMoon,
            from: vec![Block::BlueCube, Block::GreenStar],
        };
        let texts = draws(&two, 100);
        assert_covers(
            &texts,
            &[
                "pull the red moon apart from the",
                "move the red moon away from the",
                "separate the red moon from the",
            ],
        );
        assert_covers(&texts, &["blue cube and green star"]);
        let three = Separate {
            block: Block::RedMoon,
            from: vec![Block::BlueCube, Block::GreenStar, Block::YellowStar],
        };
        let texts = draws(&three, 100);
        assert_covers(&texts, &["blue cube, green star, and yellow star"]);
        for g in GROUP {
            assert!(
                texts.iter().any(|t| t.ends_with(&format!("the {g}"))),
                "never used: {g}"
            );
        }
    }

    #[test]
    fn instructions_group_four_or_more_blocks() {
        let task = Separate {
            block: Block::RedMoon,
            from: vec![
                Block::BlueCube,
                Block::GreenStar,
                Block::YellowStar,
                Block::BlueMoon,
            ],
        };
        let mut rng = rng();
        for _ in 0..20 {
            let text = task.instruction(&Block::ALL, &mut rng);
            assert!(
                GROUP.iter().any(|g| text.ends_with(&format!("the {g}"))),
                "{text}"
            );
            assert!(text.contains("red moon"), "{text}");
        }
        let text = pair_task().instruction(&Block::ALL, &mut rng);
        assert!(
            text.contains("yellow pentagon") && text.ends_with("blue moon"),
            "{text}"
        );
    }
}
