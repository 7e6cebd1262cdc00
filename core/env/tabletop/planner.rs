//! Shortest collision-free paths among discs, on a grid, then straightened.
//!
//! The oracle plans twice per step with this: the pushed block's centre around the other
//! blocks, and the effector around every block to the point behind the pushed one. A grid
//! search keeps plans deterministic (Language Table's oracle uses a randomised RRT*).

use super::board::Rect;
use rapier2d::glamx::Vec2;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// Grid spacing, metres.
const CELL: f32 = 0.01;

/// A disc to stay out of, with a soft margin around it that paths avoid where they can.
#[derive(Clone, Copy, Debug)]
pub struct Obstacle {
    /// Centre.
    pub centre: Vec2,
    /// Paths never enter this radius.
    pub radius: f32,
    /// Paths pay extra for passing within this radius.
    pub soft_radius: f32,
}

/// Extra cost per metre travelled at the edge of an obstacle's hard radius, falling to zero
/// at its soft radius.
const SOFT_COST: f32 = 3.0;

struct Grid {
    origin: Vec2,
    nx: usize,
    ny: usize,
}

impl Grid {
    fn new(bounds: Rect) -> Self {
        let size = bounds.size();
        Self {
            origin: bounds.min,
            nx: (size.x / CELL).floor() as usize + 1,
            ny: (size.y / CELL).floor() as usize + 1,
        }
    }

    fn point(&self, cell: usize) -> Vec2 {
        let (i, j) = (cell % self.nx, cell / self.nx);
        self.origin + Vec2::new(i as f32, j as f32) * CELL
    }

    fn cell(&self, p: Vec2) -> usize {
        let q = ((p - self.origin) / CELL).round();
        let i = (q.x.max(0.0) as usize).min(self.nx - 1);
        let j = (q.y.max(0.0) as usize).min(self.ny - 1);
        j * self.nx + i
    }

    fn neighbours(&self, cell: usize) -> impl Iterator<Item = (usize, f32)> + '_ {
        let (i, j) = ((cell % self.nx) as isize, (cell / self.nx) as isize);
        const STEPS: [(isize, isize, f32); 8] = [
            (1, 0, 1.0),
            (-1, 0, 1.0),
            (0, 1, 1.0),
            (0, -1, 1.0),
            (1, 1, std::f32::consts::SQRT_2),
            (1, -1, std::f32::consts::SQRT_2),
            (-1, 1, std::f32::consts::SQRT_2),
            (-1, -1, std::f32::consts::SQRT_2),
        ];
        STEPS.iter().filter_map(move |(di, dj, len)| {
            let (a, b) = (i + di, j + dj);
            let inside = a >= 0 && b >= 0 && (a as usize) < self.nx && (b as usize) < self.ny;
            inside.then(|| (b as usize * self.nx + a as usize, len * CELL))
        })
    }
}

/// How much an obstacle that covers the start is shrunk: paths may leave it but never go
/// deeper in, so a block touching the pushed one is pushed away from, not through.
const START_SLACK: f32 = 0.003;

/// Shrinks every obstacle that covers `start` or `goal` so that both are free.
fn clear_endpoints(obstacles: &[Obstacle], start: Vec2, goal: Vec2) -> Vec<Obstacle> {
    obstacles
        .iter()
        .map(|o| {
            let from_start = o.centre.distance(start) - START_SLACK;
            let from_goal = o.centre.distance(goal) - CELL;
            let radius = o.radius.min(from_start).min(from_goal).max(0.0);
            Obstacle { radius, ..*o }
        })
        .collect()
}

fn penalty(obstacles: &[Obstacle], p: Vec2) -> Option<f32> {
    let mut cost = 0.0;
    for o in obstacles {
        let d = o.centre.distance(p);
        if d < o.radius {
            return None;
        }
        if d < o.soft_radius {
            cost += SOFT_COST * (o.soft_radius - d) / (o.soft_radius - o.radius).max(1e-6);
        }
    }
    Some(cost)
}

/// Whether the straight segment `a`-`b` keeps out of every hard radius.
fn clear(obstacles: &[Obstacle], a: Vec2, b: Vec2) -> bool {
    obstacles.iter().all(|o| {
        let ab = b - a;
        let t = ((o.centre - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
        o.centre.distance(a + ab * t) >= o.radius
    })
}

/// Waypoints from `start` (excluded) to `goal` (included) that stay inside `bounds` and out
/// of every obstacle, or `None` when the goal cannot be reached.
pub fn plan(start: Vec2, goal: Vec2, obstacles: &[Obstacle], bounds: Rect) -> Option<Vec<Vec2>> {
    let obstacles = clear_endpoints(obstacles, start, goal);
    if clear(&obstacles, start, goal) && no_soft_cost(&obstacles, start, goal) {
        return Some(vec![goal]);
    }
    let grid = Grid::new(bounds);
    let cells = grid_search(&grid, &obstacles, start, goal)?;
    let mut points: Vec<Vec2> = cells.iter().map(|c| grid.point(*c)).collect();
    *points.last_mut().expect("a path has at least its goal") = goal;
    Some(straighten(&obstacles, start, &points))
}

fn no_soft_cost(obstacles: &[Obstacle], a: Vec2, b: Vec2) -> bool {
    let soft: Vec<Obstacle> = obstacles
        .iter()
        .map(|o| Obstacle {
            radius: o
                .soft_radius
                .min(o.centre.distance(a))
                .min(o.centre.distance(b)),
            ..*o
        })
        .collect();
    clear(&soft, a, b)
}

/// A* over the grid; the start and goal cells are always passable.
fn grid_search(grid: &Grid, obstacles: &[Obstacle], start: Vec2, goal: Vec2) -> Option<Vec<usize>> {
    let (from, to) = (grid.cell(start), grid.cell(goal));
    let n = grid.nx * grid.ny;
    let mut cost = vec![f32::INFINITY; n];
    let mut parent = vec![usize::MAX; n];
    let mut heap = BinaryHeap::new();
    let heuristic = |c: usize| grid.point(c).distance(grid.point(to));
    cost[from] = 0.0;
    heap.push(Reverse((Key(heuristic(from)), from)));
    while let Some(Reverse((_, cell))) = heap.pop() {
        if cell == to {
            return Some(walk_back(&parent, from, to));
        }
        for (next, len) in grid.neighbours(cell) {
            let extra = if next == to {
                Some(0.0)
            } else {
                penalty(obstacles, grid.point(next))
            };
            let Some(extra) = extra else { continue };
            let candidate = cost[cell] + len * (1.0 + extra);
            if candidate < cost[next] {
                cost[next] = candidate;
                parent[next] = cell;
                heap.push(Reverse((Key(candidate + heuristic(next)), next)));
            }
        }
    }
    None
}

fn walk_back(parent: &[usize], from: usize, to: usize) -> Vec<usize> {
    let mut path = vec![to];
    let mut cell = to;
    while cell != from {
        cell = parent[cell];
        path.push(cell);
    }
    path.pop(); // the start cell
    path.reverse();
    if path.is_empty() {
        path.push(to);
    }
    path
}

/// Skips every waypoint that a straight, clear segment can cut out.
fn straighten(obstacles: &[Obstacle], start: Vec2, points: &[Vec2]) -> Vec<Vec2> {
    let mut out = Vec::new();
    let mut at = start;
    let mut i = 0;
    while i < points.len() {
        let mut j = points.len() - 1;
        while j > i && !clear(obstacles, at, points[j]) {
            j -= 1;
        }
        out.push(points[j]);
        at = points[j];
        i = j + 1;
    }
    out
}

/// Total ordering for finite costs in the heap.
#[derive(Clone, Copy)]
struct Key(f32);
impl PartialEq for Key {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other).is_eq()
    }
}
impl Eq for Key {}
impl PartialOrd for Key {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Key {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wall(centre: Vec2, radius: f32) -> Obstacle {
        Obstacle {
            centre,
            radius,
            soft_radius: radius,
        }
    }

    fn length(start: Vec2, path: &[Vec2]) -> f32 {
        let mut at = start;
        path.iter()
            .map(|p| {
                let d = at.distance(*p);
                at = *p;
                d
            })
            .sum()
    }

    #[test]
    fn a_free_line_is_one_waypoint() {
        let (a, b) = (Vec2::new(0.2, -0.2), Vec2::new(0.5, 0.2));
        assert_eq!(plan(a, b, &[], Rect::BOARD), Some(vec![b]));
    }

    #[test]
    fn goes_around_a_disc_in_the_way_and_never_enters_it() {
        let (a, b) = (Vec2::new(0.35, -0.2), Vec2::new(0.35, 0.2));
        let disc = wall(Vec2::new(0.35, 0.0), 0.05);
        let path = plan(a, b, &[disc], Rect::BOARD).expect("there is room around");
        assert!(path.len() >= 2);
        assert_eq!(*path.last().unwrap(), b);
        // Grid moves may clip the disc by up to half a cell.
        let inner = wall(disc.centre, disc.radius - CELL / 2.0);
        assert!(clear(&[inner], a, path[0]));
        assert!(path.windows(2).all(|w| clear(&[inner], w[0], w[1])));
        // Close to the shortest way round: two tangents and an arc, about 0.41 m.
        assert!(length(a, &path) < 0.44, "{}", length(a, &path));
    }

    #[test]
    fn an_enclosed_goal_cannot_be_reached() {
        let goal = Vec2::new(0.35, 0.0);
        let ring: Vec<_> = (0..24)
            .map(|k| {
                let at = goal + Vec2::from_angle(k as f32 * std::f32::consts::TAU / 24.0) * 0.06;
                wall(at, 0.02)
            })
            .collect();
        assert_eq!(plan(Vec2::new(0.2, -0.2), goal, &ring, Rect::BOARD), None);
    }

    #[test]
    fn obstacles_on_the_endpoints_are_shrunk_out_of_the_way() {
        let (a, b) = (Vec2::new(0.3, 0.0), Vec2::new(0.45, 0.0));
        let on_start = wall(Vec2::new(0.31, 0.0), 0.05);
        let path = plan(a, b, &[on_start], Rect::BOARD).expect("the start is freed");
        assert_eq!(*path.last().unwrap(), b);
    }
}
