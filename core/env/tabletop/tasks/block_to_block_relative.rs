//! "put the star to the bottom left side of the red moon"

use super::{Direction, Objective, Region, inside_reset_bounds, two_blocks};
use crate::env::tabletop::blocks::Block;
use crate::env::tabletop::language::{PUSH_VERBS, block_name, pick};
use crate::env::tabletop::scene::Scene;
use rand::Rng;
use rapier2d::glamx::Vec2;
use serde::{Deserialize, Serialize};

/// Offset from the reference block for a cardinal direction, metres.
pub const CARDINAL_OFFSET: f32 = 0.08;
/// Offset along each axis for a diagonal direction, metres.
pub const DIAGONAL_OFFSET: f32 = 0.04;
/// The moved block must come this close to one of the target points, metres.
pub const TARGET_DISTANCE: f32 = 0.04;
/// The reference block may move at most this far from where it started, metres.
pub const DRAGGED_THRESHOLD: f32 = 0.05;
/// The target segment runs from this fraction of the offset...
pub const SEGMENT_START: f32 = 0.5;
/// ...to this one.
pub const SEGMENT_END: f32 = 1.1;
/// Evenly spaced points along the segment, ends included, that the test measures to.
pub const TARGET_POINTS: usize = 10;
/// (pair, direction) draws per layout (Language Table: 100).
const TRIES: usize = 100;

/// Push `block` to one side of `target` without dragging `target` along.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BlockToBlockRelativeLocation {
    /// The block to push.
    pub block: Block,
    /// The block it goes beside.
    pub target: Block,
    /// Which side of `target`.
    pub direction: Direction,
}

impl BlockToBlockRelativeLocation {
    /// A pair and a side whose target point is inside the reset area.
    pub fn sample<R: Rng + ?Sized>(scene: &Scene, rng: &mut R) -> Option<Self> {
        (0..TRIES).find_map(|_| {
            let (block, target) = two_blocks(scene, rng);
            let direction = Direction::ALL[rng.random_range(0..Direction::ALL.len())];
            let task = Self {
                block,
                target,
                direction,
            };
            task.valid_start(scene).then_some(task)
        })
    }

    /// From the reference block to the target point: 0.08 m cardinal, (±0.04, ±0.04) diagonal.
    pub fn offset(&self) -> Vec2 {
        let magnitude = if self.direction.parts().is_some() {
            DIAGONAL_OFFSET
        } else {
            CARDINAL_OFFSET
        };
        self.direction.grid() * magnitude
    }

    /// The target points for the table as it is now: [`TARGET_POINTS`] evenly spaced from
    /// [`SEGMENT_START`] to [`SEGMENT_END`] times the offset from the reference block, as
    /// Language Table's `np.linspace(minpoint, maxpoint, 10)`.
    pub fn target_points(&self, now: &Scene) -> [Vec2; TARGET_POINTS] {
        let anchor = now.position(self.target);
        let offset = self.offset();
        let last = (TARGET_POINTS - 1) as f32;
        std::array::from_fn(|k| {
            let fraction = SEGMENT_START + (SEGMENT_END - SEGMENT_START) * k as f32 / last;
            anchor + offset * fraction
        })
    }

    /// The segment the target points lie on, for the table as it is now.
    pub fn segment(&self, now: &Scene) -> (Vec2, Vec2) {
        let anchor = now.position(self.target);
        let offset = self.offset();
        (
            anchor + offset * SEGMENT_START,
            anchor + offset * SEGMENT_END,
        )
    }

    fn phrase(&self) -> &'static [&'static str] {
        match self.direction {
            Direction::Up => &["above the", "to the top side of the", "to the top of the"],
            Direction::Down => &[
                "below the",
                "to the bottom side of the",
                "to the bottom of the",
            ],
            Direction::Left => &[
                "just left of the",
                "to the left of the",
                "left of the",
                "to the left side of the",
            ],
            Direction::Right => &[
                "just right of the",
                "to the right of the",
                "right of the",
                "to the right side of the",
            ],
            Direction::UpLeft => &[
                "to the top left side of the",
                "to the top left of the",
                "diagonally up and to the left of the",
            ],
            Direction::UpRight => &[
                "to the top right side of the",
                "to the top right of the",
                "diagonally up and to the right of the",
            ],
            Direction::DownLeft => &[
                "to the bottom left side of the",
                "to the bottom left of the",
                "diagonally down and to the left of the",
            ],
            Direction::DownRight => &[
                "to the bottom right side of the",
                "to the bottom right of the",
                "diagonally down and to the right of the",
            ],
        }
    }
}

impl Objective for BlockToBlockRelativeLocation {
    fn moved_block(&self) -> Block {
        self.block
    }

    fn blocks(&self) -> Vec<Block> {
        vec![self.block, self.target]
    }

    fn goal(&self, now: &Scene, _start: &Scene) -> Vec2 {
        now.position(self.target) + self.offset()
    }

    /// Language Table's test: within [`TARGET_DISTANCE`] of one of the target points (not
    /// of the segment between them), and the reference block moved at most
    /// [`DRAGGED_THRESHOLD`] since reset.
    fn success(&self, now: &Scene, start: &Scene) -> bool {
        let block = now.position(self.block);
        let near = self
            .target_points(now)
            .iter()
            .any(|p| p.distance(block) < TARGET_DISTANCE);
        let dragged = now
            .position(self.target)
            .distance(start.position(self.target));
        near && dragged <= DRAGGED_THRESHOLD
    }

    fn valid_start(&self, scene: &Scene) -> bool {
        self.block != self.target
            && inside_reset_bounds(self.goal(scene, scene))
            && !self.success(scene, scene)
    }

    fn instruction(&self, on_table: &[Block], rng: &mut dyn rand::RngCore) -> String {
        let verb = pick(&PUSH_VERBS, rng);
        let block = block_name(self.block, on_table, rng);
        let target = block_name(self.target, on_table, rng);
        let side = pick(self.phrase(), rng);
        format!("{verb} {block} {side} {target}")
    }

    /// The capsule round the segment: a hair wider than the union of the discs round the
    /// target points, which is what the test measures, but close enough to draw.
    fn region(&self, now: &Scene, _start: &Scene) -> Region {
        let (from, to) = self.segment(now);
        Region::Capsule {
            from,
            to,
            radius: TARGET_DISTANCE,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::tabletop::tasks::testing::{layout, rng};

    const ANCHOR: Vec2 = Vec2::new(0.35, 0.0);

    fn task(direction: Direction) -> BlockToBlockRelativeLocation {
        BlockToBlockRelativeLocation {
            block: Block::GreenStar,
            target: Block::RedMoon,
            direction,
        }
    }

    /// Success with the star at `star` and the moon moved from ANCHOR to `moon`.
    fn success(direction: Direction, star: Vec2, moon: Vec2) -> bool {
        let (blocks, start) = layout(&[
            (Block::GreenStar, Vec2::new(0.5, 0.2)),
            (Block::RedMoon, ANCHOR),
        ]);
        let (_, now) = layout(&[(Block::GreenStar, star), (Block::RedMoon, moon)]);
        task(direction).success(&Scene::new(&blocks, &now), &Scene::new(&blocks, &start))
    }

    #[test]
    fn offsets_are_eight_centimetres_cardinal_and_four_by_four_diagonal() {
        assert_eq!(task(Direction::Left).offset(), Vec2::new(0.0, -0.08));
        assert_eq!(task(Direction::Up).offset(), Vec2::new(-0.08, 0.0));
        assert_eq!(task(Direction::DownLeft).offset(), Vec2::new(0.04, -0.04));
    }

    #[test]
    fn target_points_run_evenly_from_half_to_one_point_one_times_the_offset() {
        let (blocks, state) = layout(&[
            (Block::GreenStar, Vec2::new(0.5, 0.2)),
            (Block::RedMoon, ANCHOR),
        ]);
        let points = task(Direction::Left).target_points(&Scene::new(&blocks, &state));
        for (k, p) in points.iter().enumerate() {
            let y = -0.04 - 0.048 * k as f32 / 9.0;
            assert!(p.distance(ANCHOR + Vec2::new(0.0, y)) < 1e-6, "{k}: {p}");
        }
    }

    #[test]
    fn succeeds_within_four_centimetres_of_a_target_point() {
        // Left of the moon: the points run from y = -0.04 to y = -0.088, every 5.33 mm;
        // the fourth is at y = -0.056.
        let d = Direction::Left;
        assert!(success(d, ANCHOR + Vec2::new(0.0, -0.06), ANCHOR));
        assert!(success(d, ANCHOR + Vec2::new(0.0399, -0.056), ANCHOR));
        assert!(!success(d, ANCHOR + Vec2::new(0.0401, -0.056), ANCHOR));
        // Past the far end (1.1 x 0.08 = 0.088) by just under and just over 4 cm.
        assert!(success(d, ANCHOR + Vec2::new(0.0, -0.1279), ANCHOR));
        assert!(!success(d, ANCHOR + Vec2::new(0.0, -0.1281), ANCHOR));
        // The wrong side.
        assert!(!success(d, ANCHOR + Vec2::new(0.0, 0.06), ANCHOR));
    }

    #[test]
    fn block_to_block_relative_measures_to_ten_points_of_the_segment() {
        // 3.995 cm beside the segment: within 4 cm of a point opposite one, but not midway
        // between two (2.67 mm along from each, so 4.004 cm from both).
        let d = Direction::Left;
        let beside = 0.03995;
        assert!(success(d, ANCHOR + Vec2::new(beside, -0.056), ANCHOR));
        let between = -0.056 - 0.048 / 18.0;
        assert!(!success(d, ANCHOR + Vec2::new(beside, between), ANCHOR));
        assert!(!success(d, ANCHOR + Vec2::new(-beside, between), ANCHOR));
    }

    #[test]
    fn dragging_the_reference_block_more_than_five_centimetres_fails() {
        let d = Direction::UpRight;
        let at = |moon: Vec2| moon + task(d).offset();
        let moved = |m: f32| ANCHOR + Vec2::new(0.6, 0.8) * m;
        assert!(success(d, at(moved(0.0499)), moved(0.0499)));
        assert!(!success(d, at(moved(0.0501)), moved(0.0501)));
    }

    #[test]
    fn the_segment_follows_the_reference_block() {
        // Below the moon, 16.5 cm down: 3.2 cm past the far end once the moon has moved
        // 4.5 cm down, 7.7 cm past it where the moon started.
        let star = ANCHOR + Vec2::new(0.165, 0.0);
        assert!(success(
            Direction::Down,
            star,
            ANCHOR + Vec2::new(0.045, 0.0)
        ));
        assert!(!success(Direction::Down, star, ANCHOR));
    }

    #[test]
    fn instructions_use_every_verb_and_every_phrase_for_every_side() {
        use crate::env::tabletop::tasks::testing::{assert_covers, draws};
        for direction in Direction::ALL {
            let texts = draws(&task(direction), 200);
            assert_covers(&texts, &PUSH_VERBS);
            assert_covers(&texts, task(direction).phrase());
        }
    }

    #[test]
    fn instructions_name_the_side() {
        let mut rng = rng();
        for _ in 0..30 {
            let text = task(Direction::DownLeft).instruction(&Block::ALL, &mut rng);
            assert!(text.contains("down") || text.contains("bottom"), "{text}");
            assert!(
                text.contains("left") && text.ends_with("of the red moon"),
                "{text}"
            );
            assert!(text.contains("green star"), "{text}");
        }
    }
}
