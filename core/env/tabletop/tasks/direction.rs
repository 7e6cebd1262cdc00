//! The eight directions on the board ("up" is towards the robot's base: smaller x).

use rapier2d::glamx::Vec2;
use serde::{Deserialize, Serialize};

/// A cardinal or diagonal direction on the board.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Direction {
    /// Smaller x.
    Up,
    /// Larger x.
    Down,
    /// Smaller y.
    Left,
    /// Larger y.
    Right,
    /// Up and left.
    UpLeft,
    /// Up and right.
    UpRight,
    /// Down and left.
    DownLeft,
    /// Down and right.
    DownRight,
}

impl Direction {
    /// All eight.
    pub const ALL: [Direction; 8] = [
        Direction::Up,
        Direction::Down,
        Direction::Left,
        Direction::Right,
        Direction::UpLeft,
        Direction::UpRight,
        Direction::DownLeft,
        Direction::DownRight,
    ];

    /// Components in {-1, 0, 1}: a diagonal is (±1, ±1), not normalised.
    pub fn grid(self) -> Vec2 {
        let (x, y) = match self {
            Direction::Up => (-1.0, 0.0),
            Direction::Down => (1.0, 0.0),
            Direction::Left => (0.0, -1.0),
            Direction::Right => (0.0, 1.0),
            Direction::UpLeft => (-1.0, -1.0),
            Direction::UpRight => (-1.0, 1.0),
            Direction::DownLeft => (1.0, -1.0),
            Direction::DownRight => (1.0, 1.0),
        };
        Vec2::new(x, y)
    }

    /// The unit vector.
    pub fn unit(self) -> Vec2 {
        self.grid().normalize()
    }

    /// The diagonal's two parts, vertical first ("up", "left"); `None` for a cardinal.
    pub fn parts(self) -> Option<(Direction, Direction)> {
        match self {
            Direction::UpLeft => Some((Direction::Up, Direction::Left)),
            Direction::UpRight => Some((Direction::Up, Direction::Right)),
            Direction::DownLeft => Some((Direction::Down, Direction::Left)),
            Direction::DownRight => Some((Direction::Down, Direction::Right)),
            _ => None,
        }
    }
}
