//! The board: Language Table's workspace bounds and the named places on it.
//!
//! Coordinates are metres in the robot's frame, as in Language Table: x grows away from
//! the robot ("down" in a top-down view, so "top" is small x) and y grows to the right
//! ("left" is small y).

use rapier2d::glamx::Vec2;

/// Smallest x of the workspace (the top edge).
pub const X_MIN: f32 = 0.15;
/// Largest x of the workspace (the bottom edge).
pub const X_MAX: f32 = 0.60;
/// Smallest y of the workspace (the left edge).
pub const Y_MIN: f32 = -0.3048;
/// Largest y of the workspace (the right edge).
pub const Y_MAX: f32 = 0.3048;
/// Resets place blocks and the effector this far inside every edge.
pub const RESET_MARGIN: f32 = 0.08;

/// An axis-aligned rectangle of the board.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    /// Corner with the smallest x and y.
    pub min: Vec2,
    /// Corner with the largest x and y.
    pub max: Vec2,
}

impl Rect {
    /// The whole workspace.
    pub const BOARD: Rect = Rect {
        min: Vec2::new(X_MIN, Y_MIN),
        max: Vec2::new(X_MAX, Y_MAX),
    };

    /// The workspace shrunk by [`RESET_MARGIN`]: where resets and relative targets go.
    pub const RESET: Rect = Rect {
        min: Vec2::new(X_MIN + RESET_MARGIN, Y_MIN + RESET_MARGIN),
        max: Vec2::new(X_MAX - RESET_MARGIN, Y_MAX - RESET_MARGIN),
    };

    /// Whether `p` lies inside, edges included.
    pub fn contains(&self, p: Vec2) -> bool {
        p.cmpge(self.min).all() && p.cmple(self.max).all()
    }

    /// The nearest point inside.
    pub fn clamp(&self, p: Vec2) -> Vec2 {
        p.clamp(self.min, self.max)
    }

    /// Centre of the rectangle.
    pub fn center(&self) -> Vec2 {
        (self.min + self.max) * 0.5
    }

    /// Extent along x and y.
    pub fn size(&self) -> Vec2 {
        self.max - self.min
    }
}
