//! "push the star to the top left corner"

use super::{Objective, Region, one_block};
use crate::env::tabletop::blocks::Block;
use crate::env::tabletop::language::{PUSH_VERBS, block_name, pick};
use crate::env::tabletop::scene::Scene;
use rand::Rng;
use rapier2d::glamx::Vec2;
use serde::{Deserialize, Serialize};

/// Success radius around every location but the centre, metres.
pub const TARGET_DISTANCE: f32 = 0.115;
/// Success radius around the centre, metres.
pub const CENTER_TARGET_DISTANCE: f32 = 0.1;

/// One of the nine named places on the board.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Location {
    /// Top edge, middle.
    Top,
    /// Top left corner.
    TopLeft,
    /// Top right corner.
    TopRight,
    /// Centre of the board.
    Center,
    /// Left edge, middle.
    CenterLeft,
    /// Right edge, middle.
    CenterRight,
    /// Bottom edge, middle.
    Bottom,
    /// Bottom left corner.
    BottomLeft,
    /// Bottom right corner.
    BottomRight,
}

impl Location {
    /// All nine.
    pub const ALL: [Location; 9] = [
        Location::Top,
        Location::TopLeft,
        Location::TopRight,
        Location::Center,
        Location::CenterLeft,
        Location::CenterRight,
        Location::Bottom,
        Location::BottomLeft,
        Location::BottomRight,
    ];

    /// The point: x in {0.125, 0.35, 0.575} (the board's top, middle and bottom, 0.025 m
    /// towards the robot) and y in {-0.3048, 0, 0.3048}.
    pub fn point(self) -> Vec2 {
        const TOP: f32 = 0.15 - 0.025;
        const MIDDLE: f32 = 0.35;
        const BOTTOM: f32 = 0.60 - 0.025;
        const LEFT: f32 = -0.3048;
        const RIGHT: f32 = 0.3048;
        let (x, y) = match self {
            Location::Top => (TOP, 0.0),
            Location::TopLeft => (TOP, LEFT),
            Location::TopRight => (TOP, RIGHT),
            Location::Center => (MIDDLE, 0.0),
            Location::CenterLeft => (MIDDLE, LEFT),
            Location::CenterRight => (MIDDLE, RIGHT),
            Location::Bottom => (BOTTOM, 0.0),
            Location::BottomLeft => (BOTTOM, LEFT),
            Location::BottomRight => (BOTTOM, RIGHT),
        };
        Vec2::new(x, y)
    }

    /// The success radius.
    pub fn radius(self) -> f32 {
        if self == Location::Center {
            CENTER_TARGET_DISTANCE
        } else {
            TARGET_DISTANCE
        }
    }

    /// Every way an instruction may name it.
    pub fn synonyms(self) -> &'static [&'static str] {
        match self {
            Location::Top => &["top side", "top", "towards your base"],
            Location::TopLeft => &[
                "top left of the board",
                "top left",
                "upper left corner",
                "top left corner",
            ],
            Location::TopRight => &[
                "top right of the board",
                "top right",
                "upper right corner",
                "top right corner",
            ],
            Location::Center => &[
                "middle of the board",
                "center of the board",
                "center",
                "middle",
            ],
            Location::CenterLeft => &["left side of the board", "center left", "left side"],
            Location::CenterRight => &["right side of the board", "center right", "right side"],
            Location::Bottom => &["bottom side", "bottom"],
            Location::BottomLeft => &[
                "bottom left of the board",
                "bottom left",
                "lower left corner",
                "bottom left corner",
            ],
            Location::BottomRight => &[
                "bottom right of the board",
                "bottom right",
                "lower right corner",
                "bottom right corner",
            ],
        }
    }
}

/// Push `block` to a named place on the board.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct BlockToAbsoluteLocation {
    /// The block to push.
    pub block: Block,
    /// Where to.
    pub location: Location,
}

impl BlockToAbsoluteLocation {
    /// A block and a location it is not already at.
    pub fn sample<R: Rng + ?Sized>(scene: &Scene, rng: &mut R) -> Option<Self> {
        let block = one_block(scene, rng);
        let location = Location::ALL[rng.random_range(0..Location::ALL.len())];
        Some(Self { block, location })
    }
}

impl Objective for BlockToAbsoluteLocation {
    fn moved_block(&self) -> Block {
        self.block
    }

    fn blocks(&self) -> Vec<Block> {
        vec![self.block]
    }

    fn goal(&self, _now: &Scene, _start: &Scene) -> Vec2 {
        self.location.point()
    }

    fn success(&self, now: &Scene, _start: &Scene) -> bool {
        now.position(self.block).distance(self.location.point()) < self.location.radius()
    }

    fn valid_start(&self, scene: &Scene) -> bool {
        !self.success(scene, scene)
    }

    fn instruction(&self, on_table: &[Block], rng: &mut dyn rand::RngCore) -> String {
        let verb = pick(&PUSH_VERBS, rng);
        let block = block_name(self.block, on_table, rng);
        let location = pick(self.location.synonyms(), rng);
        format!("{verb} {block} to the {location}")
    }

    fn region(&self, _now: &Scene, _start: &Scene) -> Region {
        Region::Disc {
            centre: self.location.point(),
            radius: self.location.radius(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::tabletop::tasks::testing::{layout, rng};

    fn success_at(location: Location, offset: Vec2) -> bool {
        let task = BlockToAbsoluteLocation {
            block: Block::GreenStar,
            location,
        };
        let (blocks, state) = layout(&[(Block::GreenStar, location.point() + offset)]);
        let scene = Scene::new(&blocks, &state);
        task.success(&scene, &scene)
    }

    #[test]
    fn corners_and_sides_succeed_inside_eleven_and_a_half_centimetres() {
        let diagonal = Vec2::new(0.6, 0.8);
        for location in Location::ALL.into_iter().filter(|l| *l != Location::Center) {
            assert!(success_at(location, diagonal * 0.1149), "{location:?}");
            assert!(!success_at(location, diagonal * 0.1151), "{location:?}");
        }
    }

    #[test]
    fn the_centre_needs_ten_centimetres() {
        assert!(success_at(Location::Center, Vec2::new(0.0999, 0.0)));
        assert!(!success_at(Location::Center, Vec2::new(0.1001, 0.0)));
        assert!(!success_at(Location::Center, Vec2::new(0.0, 0.11)));
    }

    #[test]
    fn locations_sit_where_language_table_puts_them() {
        let near = |a: Vec2, b: Vec2| a.distance(b) < 1e-6;
        assert!(near(Location::TopLeft.point(), Vec2::new(0.125, -0.3048)));
        assert!(near(Location::Center.point(), Vec2::new(0.35, 0.0)));
        assert!(near(
            Location::BottomRight.point(),
            Vec2::new(0.575, 0.3048)
        ));
    }

    #[test]
    fn a_block_already_there_is_not_a_valid_start() {
        let task = BlockToAbsoluteLocation {
            block: Block::GreenStar,
            location: Location::Center,
        };
        let (blocks, state) = layout(&[(Block::GreenStar, Vec2::new(0.36, 0.02))]);
        assert!(!task.valid_start(&Scene::new(&blocks, &state)));
    }

    #[test]
    fn instructions_use_every_verb_and_every_location_name() {
        use crate::env::tabletop::tasks::testing::{assert_covers, draws};
        for location in Location::ALL {
            let task = BlockToAbsoluteLocation {
                block: Block::RedMoon,
                location,
            };
            let texts = draws(&task, 200);
            assert_covers(&texts, &PUSH_VERBS);
            let endings: Vec<String> = location
                .synonyms()
                .iter()
                .map(|s| format!("to the {s}"))
                .collect();
            let endings: Vec<&str> = endings.iter().map(|s| s.as_str()).collect();
            assert_covers(&texts, &endings);
        }
    }

    #[test]
    fn instructions_use_a_location_synonym() {
        let task = BlockToAbsoluteLocation {
            block: Block::GreenStar,
            location: Location::TopLeft,
        };
        let mut rng = rng();
        let mut seen = std::collections::HashSet::new();
        for _ in 0..200 {
            let text = task.instruction(&Block::ALL, &mut rng);
            let synonym = Location::TopLeft
                .synonyms()
                .iter()
                .find(|s| text.ends_with(&format!("to the {s}")))
                .unwrap_or_else(|| panic!("no synonym in {text}"));
            seen.insert(*synonym);
        }
        assert_eq!(seen.len(), Location::TopLeft.synonyms().len());
    }
}
