//! The eight blocks: colours, shapes, real footprints, and their outlines.
//!
//! Every shape is a polygon in the block's local frame, centred on its bounding box and
//! scaled to Language Table's footprint. Non-convex shapes (moon, star) also come as a list
//! of convex pieces, which is what the physics world collides with.
//!
//! Language Table's success tests read a block's translation, its mesh's origin; that is the
//! bounding-box centre for every shape but the pentagon ([`Shape::origin`]).

use rapier2d::glamx::Vec2;
use serde::{Deserialize, Serialize};
use std::f32::consts::{FRAC_PI_2, TAU};

/// A block's colour.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Colour {
    /// (1, .4, .4)
    Red,
    /// (.4, .4, 1)
    Blue,
    /// (.4, 1, .4)
    Green,
    /// (1, 1, .4)
    Yellow,
}

/// A block's shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shape {
    /// A crescent, 0.0525 x 0.0257 m.
    Moon,
    /// A square, 0.0397 x 0.0397 m.
    Cube,
    /// A five-pointed star, 0.0444 x 0.0408 m.
    Star,
    /// A regular pentagon, 0.0444 x 0.0413 m.
    Pentagon,
}

/// One of Language Table's eight blocks (BLOCK_8).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Block {
    /// red moon
    RedMoon,
    /// red pentagon
    RedPentagon,
    /// blue moon
    BlueMoon,
    /// blue cube
    BlueCube,
    /// green cube
    GreenCube,
    /// green star
    GreenStar,
    /// yellow star
    YellowStar,
    /// yellow pentagon
    YellowPentagon,
}

/// Which blocks are on the table.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BlockSet {
    /// All eight blocks (Language Table's BLOCK_8): every colour and every shape twice.
    #[default]
    Eight,
    /// One block per colour and per shape (BLOCK_4): red moon, blue cube, green star,
    /// yellow pentagon.
    Four,
}

impl BlockSet {
    /// The blocks, in a fixed order that indexes the simulator state.
    pub fn blocks(self) -> &'static [Block] {
        match self {
            BlockSet::Eight => &Block::ALL,
            BlockSet::Four => &[
                Block::RedMoon,
                Block::BlueCube,
                Block::GreenStar,
                Block::YellowPentagon,
            ],
        }
    }
}

impl Colour {
    /// Linear RGB in [0, 1], as Language Table draws it.
    pub fn rgb(self) -> [f32; 3] {
        match self {
            Colour::Red => [1.0, 0.4, 0.4],
            Colour::Blue => [0.4, 0.4, 1.0],
            Colour::Green => [0.4, 1.0, 0.4],
            Colour::Yellow => [1.0, 1.0, 0.4],
        }
    }

    /// The word used in instructions.
    pub fn name(self) -> &'static str {
        match self {
            Colour::Red => "red",
            Colour::Blue => "blue",
            Colour::Green => "green",
            Colour::Yellow => "yellow",
        }
    }
}

impl Shape {
    /// Bounding-box size in metres, along the block's local x and y.
    pub fn footprint(self) -> Vec2 {
        match self {
            Shape::Cube => Vec2::new(0.0397, 0.0397),
            Shape::Moon => Vec2::new(0.0525, 0.0257),
            Shape::Star => Vec2::new(0.0444, 0.0408),
            Shape::Pentagon => Vec2::new(0.0444, 0.0413),
        }
    }

    /// The word used in instructions.
    pub fn name(self) -> &'static str {
        match self {
            Shape::Moon => "moon",
            Shape::Cube => "cube",
            Shape::Star => "star",
            Shape::Pentagon => "pentagon",
        }
    }

    /// The outline, counter-clockwise, in metres in the block's frame.
    pub fn outline(self) -> Vec<Vec2> {
        let unit = match self {
            Shape::Cube => regular_polygon(4, 1.0, std::f32::consts::FRAC_PI_4),
            Shape::Pentagon => regular_polygon(5, 1.0, FRAC_PI_2),
            Shape::Star => star_outline(),
            Shape::Moon => crescent_outline(),
        };
        fit_to_footprint(&unit, self.footprint())
    }

    /// Language Table's mesh origin in the block's frame: the point its block translation
    /// names, which every success test measures from. The bounding-box centre, except for
    /// the pentagon, whose `pentagon.obj` spans z in [-0.023607, 0.017708] (apex to flat
    /// side) with the origin at 0: 2.95 mm from the box's centre towards the flat side, which
    /// our outline has at local -y (its apex points up).
    pub fn origin(self) -> Vec2 {
        match self {
            Shape::Pentagon => Vec2::new(0.0, -PENTAGON_ORIGIN_OFFSET),
            Shape::Cube | Shape::Moon | Shape::Star => Vec2::ZERO,
        }
    }

    /// Convex pieces whose union is the outline, each counter-clockwise.
    pub fn convex_pieces(self) -> Vec<Vec<Vec2>> {
        let outline = self.outline();
        match self {
            Shape::Cube | Shape::Pentagon => vec![outline],
            Shape::Star => star_pieces(&outline),
            Shape::Moon => crescent_pieces(&outline),
        }
    }
}

impl Block {
    /// All eight, in Language Table's BLOCK_8 order.
    pub const ALL: [Block; 8] = [
        Block::RedMoon,
        Block::RedPentagon,
        Block::BlueMoon,
        Block::BlueCube,
        Block::GreenCube,
        Block::GreenStar,
        Block::YellowStar,
        Block::YellowPentagon,
    ];

    /// Its colour.
    pub fn colour(self) -> Colour {
        match self {
            Block::RedMoon | Block::RedPentagon => Colour::Red,
            Block::BlueMoon | Block::BlueCube => Colour::Blue,
            Block::GreenCube | Block::GreenStar => Colour::Green,
            Block::YellowStar | Block::YellowPentagon => Colour::Yellow,
        }
    }

    /// Its shape.
    pub fn shape(self) -> Shape {
        match self {
            Block::RedMoon | Block::BlueMoon => Shape::Moon,
            Block::RedPentagon | Block::YellowPentagon => Shape::Pentagon,
            Block::BlueCube | Block::GreenCube => Shape::Cube,
            Block::GreenStar | Block::YellowStar => Shape::Star,
        }
    }

    /// "red moon", always unambiguous.
    pub fn full_name(self) -> String {
        format!("{} {}", self.colour().name(), self.shape().name())
    }

    /// Half the bounding box's diagonal: no part of the block is farther from its centre.
    pub fn radius(self) -> f32 {
        self.shape().footprint().length() * 0.5
    }
}

/// How far the pentagon's mesh origin lies from its bounding-box centre, metres.
const PENTAGON_ORIGIN_OFFSET: f32 = 0.002_95;

/// `n` vertices on the unit circle, counter-clockwise, the first at angle `start`.
fn regular_polygon(n: usize, radius: f32, start: f32) -> Vec<Vec2> {
    (0..n)
        .map(|k| Vec2::from_angle(start + TAU * k as f32 / n as f32) * radius)
        .collect()
}

/// Inner radius of a regular five-pointed star with outer radius 1: sin 18° / sin 54°.
const STAR_INNER: f32 = 0.381_966;

/// Ten vertices alternating tip and notch, the first tip pointing up.
fn star_outline() -> Vec<Vec2> {
    (0..10)
        .map(|k| {
            let r = if k % 2 == 0 { 1.0 } else { STAR_INNER };
            Vec2::from_angle(FRAC_PI_2 + TAU * k as f32 / 10.0) * r
        })
        .collect()
}

/// The central pentagon (the notches) and one triangle per tip.
fn star_pieces(outline: &[Vec2]) -> Vec<Vec<Vec2>> {
    let notch = |k: usize| outline[(2 * k + 1) % 10];
    let mut pieces = vec![(0..5).map(notch).collect::<Vec<_>>()];
    for k in 0..5 {
        let before = notch((k + 4) % 5);
        pieces.push(vec![before, outline[2 * k], notch(k)]);
    }
    pieces
}

/// Points per arc of the crescent (horn to horn, horns included).
const CRESCENT_ARC_POINTS: usize = 9;
/// The crescent is the unit disk minus a disk of this radius...
const CRESCENT_INNER_RADIUS: f32 = 0.85;
/// ...centred this far above the unit disk's centre.
const CRESCENT_OFFSET: f32 = 0.75;

/// A crescent opening upwards: the outer arc left to right along the bottom, then the inner
/// arc back. Both arcs end at the two horns, where the circles cross.
fn crescent_outline() -> Vec<Vec2> {
    let (r, d) = (CRESCENT_INNER_RADIUS, CRESCENT_OFFSET);
    // The circles x^2 + y^2 = 1 and x^2 + (y - d)^2 = r^2 cross at height h.
    let h = (1.0 + d * d - r * r) / (2.0 * d);
    let w = (1.0 - h * h).sqrt();
    let (left, right) = (Vec2::new(-w, h), Vec2::new(w, h));
    let inner_centre = Vec2::new(0.0, d);
    let n = CRESCENT_ARC_POINTS;
    let outer = ccw_arc(Vec2::ZERO, 1.0, left, right, n);
    let inner = ccw_arc(inner_centre, r, left, right, n);
    // Back along the inner arc, without repeating the horns.
    outer
        .into_iter()
        .chain(inner[1..n - 1].iter().rev().copied())
        .collect()
}

/// `n` points on the circle from `from` counter-clockwise to `to`, both included.
fn ccw_arc(centre: Vec2, radius: f32, from: Vec2, to: Vec2, n: usize) -> Vec<Vec2> {
    let start = (from - centre).to_angle();
    let sweep = ((to - centre).to_angle() - start).rem_euclid(TAU);
    (0..n)
        .map(|k| centre + Vec2::from_angle(start + sweep * k as f32 / (n - 1) as f32) * radius)
        .collect()
}

/// Quads between matching points of the outer and inner arcs (triangles at the horns).
fn crescent_pieces(outline: &[Vec2]) -> Vec<Vec<Vec2>> {
    let n = CRESCENT_ARC_POINTS;
    let outer = &outline[..n];
    // Inner point k (1..n-1) sits at outline[2n - 2 - k]; the horns are shared.
    let inner = |k: usize| {
        if k == 0 || k == n - 1 {
            outer[k]
        } else {
            outline[2 * n - 2 - k]
        }
    };
    (0..n - 1)
        .map(|k| {
            let mut piece = vec![outer[k], outer[k + 1]];
            if k + 1 < n - 1 {
                piece.push(inner(k + 1));
            }
            if k > 0 {
                piece.push(inner(k));
            }
            piece
        })
        .collect()
}

/// Scales each axis so the bounding box is `footprint`, centred on the origin.
fn fit_to_footprint(points: &[Vec2], footprint: Vec2) -> Vec<Vec2> {
    let min = points.iter().fold(Vec2::INFINITY, |m, p| m.min(*p));
    let max = points.iter().fold(Vec2::NEG_INFINITY, |m, p| m.max(*p));
    let (centre, size) = ((min + max) * 0.5, max - min);
    points
        .iter()
        .map(|p| (*p - centre) / size * footprint)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Twice the signed area (positive when counter-clockwise).
    fn signed_area2(polygon: &[Vec2]) -> f32 {
        let n = polygon.len();
        (0..n)
            .map(|i| polygon[i].perp_dot(polygon[(i + 1) % n]))
            .sum()
    }

    const SHAPES: [Shape; 4] = [Shape::Moon, Shape::Cube, Shape::Star, Shape::Pentagon];

    fn is_convex_ccw(polygon: &[Vec2]) -> bool {
        let n = polygon.len();
        (0..n).all(|i| {
            let (a, b, c) = (polygon[i], polygon[(i + 1) % n], polygon[(i + 2) % n]);
            (b - a).perp_dot(c - b) >= -1e-9
        })
    }

    #[test]
    fn outlines_have_the_real_footprints() {
        for shape in SHAPES {
            let outline = shape.outline();
            let min = outline.iter().fold(Vec2::INFINITY, |m, p| m.min(*p));
            let max = outline.iter().fold(Vec2::NEG_INFINITY, |m, p| m.max(*p));
            let size = max - min;
            assert!(
                (size - shape.footprint()).abs().max_element() < 1e-6,
                "{shape:?} {size}"
            );
            assert!(
                ((min + max) * 0.5).abs().max_element() < 1e-6,
                "{shape:?} is not centred"
            );
        }
    }

    #[test]
    fn convex_pieces_are_convex_and_tile_the_outline() {
        for shape in SHAPES {
            let pieces = shape.convex_pieces();
            for piece in &pieces {
                assert!(
                    is_convex_ccw(piece),
                    "{shape:?} has a non-convex piece {piece:?}"
                );
            }
            let pieces_area: f32 = pieces.iter().map(|p| signed_area2(p)).sum();
            let outline_area = signed_area2(&shape.outline());
            assert!(
                outline_area > 0.0,
                "{shape:?} outline is not counter-clockwise"
            );
            let rel = (pieces_area - outline_area).abs() / outline_area;
            assert!(
                rel < 1e-4,
                "{shape:?}: pieces cover {pieces_area}, outline {outline_area}"
            );
        }
    }

    #[test]
    fn moon_and_star_are_not_convex_but_cube_and_pentagon_are() {
        assert!(!is_convex_ccw(&Shape::Moon.outline()));
        assert!(!is_convex_ccw(&Shape::Star.outline()));
        assert!(is_convex_ccw(&Shape::Cube.outline()));
        assert!(is_convex_ccw(&Shape::Pentagon.outline()));
    }

    #[test]
    fn the_pentagon_origin_lies_towards_its_flat_side_and_other_origins_at_the_centre() {
        for shape in [Shape::Moon, Shape::Cube, Shape::Star] {
            assert_eq!(shape.origin(), Vec2::ZERO, "{shape:?}");
        }
        let outline = Shape::Pentagon.outline();
        // The flat side is the edge whose two ends share the lowest y; the apex is opposite.
        let lowest = outline.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
        let flat: Vec<_> = outline.iter().filter(|p| p.y - lowest < 1e-6).collect();
        assert_eq!(flat.len(), 2, "{outline:?}");
        let origin = Shape::Pentagon.origin();
        assert!((origin.length() - 0.00295).abs() < 1e-7, "{origin}");
        let towards_flat = (*flat[0] + *flat[1]) * 0.5;
        assert!(origin.normalize().dot(towards_flat.normalize()) > 0.999_999);
    }

    #[test]
    fn block_eight_has_every_colour_and_shape_twice() {
        for colour in [Colour::Red, Colour::Blue, Colour::Green, Colour::Yellow] {
            assert_eq!(
                Block::ALL.iter().filter(|b| b.colour() == colour).count(),
                2
            );
        }
        for shape in SHAPES {
            assert_eq!(Block::ALL.iter().filter(|b| b.shape() == shape).count(), 2);
        }
    }
}
