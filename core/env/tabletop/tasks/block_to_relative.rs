//! "push the blue cube left", "slightly push the star down"

use super::{Direction, Objective, Region, inside_reset_bounds, one_block};
use crate::env::tabletop::blocks::Block;
use crate::env::tabletop::language::{block_name, pick};
use crate::env::tabletop::scene::Scene;
use rand::Rng;
use rapier2d::glamx::Vec2;
use serde::{Deserialize, Serialize};

/// Success radius around the target point, metres.
pub const TARGET_DISTANCE: f32 = 0.1;
const VERBS: [&str; 3] = ["move the", "push the", "slide the"];
const SLIGHTLY: [&str; 5] = ["slightly", "a bit", "a little", "a little bit", "somewhat"];
const DIAGONAL_TEMPLATES: [&str; 4] = [
    "{0} and {1}",
    "{0} and then {1}",
    "diagonally {0} and {1}",
    "{0} and {1} diagonally",
];
/// (block, direction, magnitude) triples tried per layout (Language Table: 100).
const TRIES: usize = 100;

/// How far to push: "slightly" is near.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Magnitude {
    /// 0.15 m, phrased with a "slightly" word.
    Near,
    /// 0.25 m.
    Far,
}

impl Magnitude {
    /// Metres from the block's start to the target.
    pub fn metres(self) -> f32 {
        match self {
            Magnitude::Near => 0.15,
            Magnitude::Far => 0.25,
        }
    }
}

/// Push `block` some distance in a direction from where it started.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BlockToRelativeLocation {
    /// The block to push.
    pub block: Block,
    /// Which way.
    pub direction: Direction,
    /// How far.
    pub magnitude: Magnitude,
}

impl BlockToRelativeLocation {
    /// A block, a direction and a distance whose target stays inside the reset area.
    pub fn sample<R: Rng + ?Sized>(scene: &Scene, rng: &mut R) -> Option<Self> {
        (0..TRIES).find_map(|_| {
            let task = Self {
                block: one_block(scene, rng),
                direction: Direction::ALL[rng.random_range(0..Direction::ALL.len())],
                magnitude: if rng.random_bool(0.5) {
                    Magnitude::Far
                } else {
                    Magnitude::Near
                },
            };
            task.valid_start(scene).then_some(task)
        })
    }

    /// The target point: the start plus the unit direction times the magnitude.
    pub fn target(&self, start: &Scene) -> Vec2 {
        start.position(self.block) + self.direction.unit() * self.magnitude.metres()
    }
}

impl Objective for BlockToRelativeLocation {
    fn moved_block(&self) -> Block {
        self.block
    }

    fn blocks(&self) -> Vec<Block> {
        vec![self.block]
    }

    fn goal(&self, _now: &Scene, start: &Scene) -> Vec2 {
        self.target(start)
    }

    fn success(&self, now: &Scene, start: &Scene) -> bool {
        now.position(self.block).distance(self.target(start)) < TARGET_DISTANCE
    }

    fn valid_start(&self, scene: &Scene) -> bool {
        inside_reset_bounds(self.target(scene))
    }

    fn instruction(&self, on_table: &[Block], rng: &mut dyn rand::RngCore) -> String {
        let verb = pick(&VERBS, rng);
        let block = block_name(self.block, on_table, rng);
        let direction = direction_words(self.direction, rng);
        match self.magnitude {
            Magnitude::Far => format!("{verb} {block} {direction}"),
            Magnitude::Near => match rng.random_range(0..3) {
                0 => format!("slightly {verb} {block} {direction}"),
                1 => format!("{verb} {block} {} {direction}", pick(&SLIGHTLY, rng)),
                _ => format!("{verb} {block} {direction} {}", pick(&SLIGHTLY, rng)),
            },
        }
    }

    fn region(&self, _now: &Scene, start: &Scene) -> Region {
        Region::Disc {
            centre: self.target(start),
            radius: TARGET_DISTANCE,
        }
    }
}

fn cardinal_words(direction: Direction) -> &'static [&'static str] {
    match direction {
        Direction::Up => &["up", "upwards"],
        Direction::Down => &["down", "downwards"],
        Direction::Left => &["to the left", "left"],
        Direction::Right => &["to the right", "right"],
        _ => unreachable!("diagonals are phrased from their parts"),
    }
}

fn direction_words(direction: Direction, rng: &mut dyn rand::RngCore) -> String {
    match direction.parts() {
        None => pick(cardinal_words(direction), rng).to_string(),
        Some((vertical, horizontal)) => {
            let v = pick(cardinal_words(vertical), rng);
            let h = pick(cardinal_words(horizontal), rng);
            pick(&DIAGONAL_TEMPLATES, rng)
                .replace("{0}", v)
                .replace("{1}", h)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::tabletop::tasks::testing::{layout, rng};

    fn task(direction: Direction, magnitude: Magnitude) -> BlockToRelativeLocation {
        BlockToRelativeLocation {
            block: Block::BlueCube,
            direction,
            magnitude,
        }
    }

    #[test]
    fn target_is_the_start_plus_the_unit_direction_times_the_magnitude() {
        let start = Vec2::new(0.35, 0.0);
        let (blocks, state) = layout(&[(Block::BlueCube, start)]);
        let scene = Scene::new(&blocks, &state);
        let left = task(Direction::Left, Magnitude::Far).target(&scene);
        assert!((left - Vec2::new(0.35, -0.25)).length() < 1e-6);
        let up = task(Direction::Up, Magnitude::Near).target(&scene);
        assert!((up - Vec2::new(0.2, 0.0)).length() < 1e-6);
        let diagonal = task(Direction::DownRight, Magnitude::Near).target(&scene);
        assert!((diagonal.distance(start) - 0.15).abs() < 1e-6);
        assert!(diagonal.x > start.x && diagonal.y > start.y);
    }

    #[test]
    fn succeeds_inside_ten_centimetres_of_the_target() {
        let start = Vec2::new(0.4, 0.1);
        let t = task(Direction::Left, Magnitude::Near);
        let target = start + Vec2::new(0.0, -0.15);
        let (blocks, start_state) = layout(&[(Block::BlueCube, start)]);
        let start_scene = Scene::new(&blocks, &start_state);
        for (offset, expected) in [(0.0999, true), (0.1001, false)] {
            let (_, now) = layout(&[(Block::BlueCube, target + Vec2::new(offset, 0.0))]);
            assert_eq!(
                t.success(&Scene::new(&blocks, &now), &start_scene),
                expected
            );
        }
        // Where the block is now never moves the target: it is fixed at reset.
        assert!(!t.success(&start_scene, &start_scene));
    }

    #[test]
    fn targets_must_stay_inside_the_reset_area() {
        // 0.23 < x < 0.52 and |y| < 0.2248 for the target.
        let (blocks, state) = layout(&[(Block::BlueCube, Vec2::new(0.39, 0.0))]);
        let scene = Scene::new(&blocks, &state);
        assert!(!task(Direction::Up, Magnitude::Far).valid_start(&scene)); // x 0.14
        assert!(task(Direction::Up, Magnitude::Near).valid_start(&scene)); // x 0.24
        assert!(!task(Direction::Left, Magnitude::Far).valid_start(&scene)); // y -0.25
        assert!(task(Direction::Left, Magnitude::Near).valid_start(&scene)); // y -0.15
    }

    #[test]
    fn instructions_use_every_verb_direction_word_and_slightly_word() {
        use crate::env::tabletop::tasks::testing::{assert_covers, draws};
        let mut texts = Vec::new();
        for direction in Direction::ALL {
            for magnitude in [Magnitude::Near, Magnitude::Far] {
                texts.extend(draws(&task(direction, magnitude), 100));
            }
        }
        assert_covers(&texts, &VERBS);
        assert_covers(&texts, &SLIGHTLY);
        assert_covers(
            &texts,
            &["upwards", "downwards", "to the left", "to the right"],
        );
        assert_covers(&texts, &[" and then ", "diagonally ", " diagonally"]);
        // "slightly" first, before the direction, and after it.
        assert!(texts.iter().any(|t| t.starts_with("slightly ")));
        assert!(texts.iter().any(|t| t.ends_with(" a little bit")));
        assert!(
            texts
                .iter()
                .any(|t| t.contains(" somewhat to the") || t.contains(" somewhat up"))
        );
    }

    #[test]
    fn near_targets_are_phrased_with_a_slightly_word_and_far_ones_without() {
        let mut rng = rng();
        let near = task(Direction::UpLeft, Magnitude::Near);
        let far = task(Direction::Right, Magnitude::Far);
        let has_slightly = |t: &str| SLIGHTLY.iter().any(|s| t.contains(s));
        for _ in 0..50 {
            let text = near.instruction(&Block::ALL, &mut rng);
            assert!(has_slightly(&text), "{text}");
            assert!(text.contains("up") && text.contains("left"), "{text}");
            let text = far.instruction(&Block::ALL, &mut rng);
            assert!(!has_slightly(&text) && text.contains("right"), "{text}");
        }
    }
}
