//! The Barnes-Hut quadtree of a 2-D map, for t-SNE's repulsive forces: a cell whose side is
//! below `theta` times its distance to a point acts on it as one body at its centre of
//! mass. Leaves hold up to `LEAF` points, stored contiguously, and are summed exactly.

use rayon::prelude::*;

/// Most points in a leaf.
const LEAF: usize = 16;
/// Deepest level; cells there are leaves however many points they hold (duplicates).
const MAX_DEPTH: usize = 24;
/// No child in this quadrant.
const NONE: u32 = u32::MAX;

struct Node {
    /// Centre of mass.
    com: [f32; 2],
    count: f32,
    /// The cell's centre and half-side.
    centre: [f32; 2],
    half: f32,
    children: [u32; 4],
    /// The leaf's points, `start..end` of the tree's arrays (empty for inner cells).
    start: u32,
    end: u32,
}

impl Repulsion {
    /// Adds `count` bodies at offset (dx, dy) from the point.
    fn add(&mut self, dx: f32, dy: f32, count: f32) {
        let w = 1.0 / (1.0 + dx * dx + dy * dy);
        self.z += count * w;
        self.force[0] += count * w * w * dx;
        self.force[1] += count * w * w * dy;
    }
}

/// The smallest and largest coordinates of `points`.
fn bounds(points: &[[f32; 2]]) -> ([f32; 2], [f32; 2]) {
    points.iter().fold(
        ([f32::INFINITY; 2], [f32::NEG_INFINITY; 2]),
        |(lo, hi), p| {
            (
                [lo[0].min(p[0]), lo[1].min(p[1])],
                [hi[0].max(p[0]), hi[1].max(p[1])],
            )
        },
    )
}

impl Node {
    /// Whether the cell's side is below theta times a distance (squared both).
    fn far(&self, distance2: f32, theta2: f32) -> bool {
        4.0 * self.half * self.half < theta2 * distance2
    }

    /// Whether `y` lies in the cell (then the cell may hold the point itself, and is never
    /// summarised: possible only for theta above 1 / sqrt(2)).
    fn holds(&self, y: [f32; 2]) -> bool {
        (y[0] - self.centre[0]).abs() <= self.half && (y[1] - self.centre[1]).abs() <= self.half
    }
}

/// A quadtree over a map's points.
pub struct QuadTree {
    nodes: Vec<Node>,
    /// Positions, grouped by leaf.
    position: Vec<[f32; 2]>,
    /// The original index of each stored position.
    index: Vec<u32>,
}

/// The unnormalised repulsion on one point: sum over others j of w_ij^2 (y_i - y_j), and
/// its share of Z, sum over others j of w_ij, where w_ij = 1 / (1 + |y_i - y_j|^2).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Repulsion {
    pub force: [f32; 2],
    pub z: f32,
}

impl QuadTree {
    /// The tree of `points` (at least one).
    pub fn build(points: &[[f32; 2]]) -> Self {
        let (lo, hi) = bounds(points);
        let half = ((hi[0] - lo[0]).max(hi[1] - lo[1]) / 2.0).max(1e-6) * 1.001;
        let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        let mut tree = Self {
            nodes: Vec::with_capacity(points.len() / 2 + 1),
            position: points.to_vec(),
            index: (0..points.len() as u32).collect(),
        };
        tree.split(0, points.len(), centre, half, 0);
        tree
    }

    /// Builds the cell of stored points `lo..hi` (centred at `centre`, half-side `half`) and
    /// returns its node.
    fn split(&mut self, lo: usize, hi: usize, centre: [f32; 2], half: f32, depth: usize) -> u32 {
        let count = hi - lo;
        let mut com = [0.0f64; 2];
        for p in &self.position[lo..hi] {
            com[0] += p[0] as f64;
            com[1] += p[1] as f64;
        }
        let node = self.nodes.len() as u32;
        self.nodes.push(Node {
            com: [
                (com[0] / count as f64) as f32,
                (com[1] / count as f64) as f32,
            ],
            count: count as f32,
            centre,
            half,
            children: [NONE; 4],
            start: lo as u32,
            end: hi as u32,
        });
        if count <= LEAF || depth == MAX_DEPTH {
            return node;
        }
        let mid = self.partition(lo, hi, |p| p[0] < centre[0]);
        let quarters = [
            (lo, self.partition(lo, mid, |p| p[1] < centre[1])),
            (mid, self.partition(mid, hi, |p| p[1] < centre[1])),
        ];
        let q = half / 2.0;
        let mut children = [NONE; 4];
        for (side, &(start, split)) in quarters.iter().enumerate() {
            let x = centre[0] + if side == 0 { -q } else { q };
            for (c, (a, b)) in [(start, split), (split, if side == 0 { mid } else { hi })]
                .into_iter()
                .enumerate()
            {
                if b > a {
                    let y = centre[1] + if c == 0 { -q } else { q };
                    children[2 * side + c] = self.split(a, b, [x, y], q, depth + 1);
                }
            }
        }
        let n = &mut self.nodes[node as usize];
        n.children = children;
        n.start = 0;
        n.end = 0;
        node
    }

    /// Reorders stored points `lo..hi` so that those satisfying `left` come first; returns
    /// where the others start.
    fn partition(&mut self, lo: usize, hi: usize, left: impl Fn([f32; 2]) -> bool) -> usize {
        let mut split = lo;
        for i in lo..hi {
            if left(self.position[i]) {
                self.position.swap(i, split);
                self.index.swap(i, split);
                split += 1;
            }
        }
        split
    }

    /// The repulsion on point `i` at `y`, with cells summarised where side < theta * distance:
    /// the textbook traversal, one point at a time, that [`QuadTree::repulsions`] is tested against.
    #[cfg(test)]
    fn repulsion(&self, i: u32, y: [f32; 2], theta: f32) -> Repulsion {
        let theta2 = theta * theta;
        let mut out = Repulsion::default();
        let mut stack = [0u32; 4 * MAX_DEPTH + 4];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node = &self.nodes[stack[top] as usize];
            let (dx, dy) = (y[0] - node.com[0], y[1] - node.com[1]);
            if node.far(dx * dx + dy * dy, theta2) && !node.holds(y) {
                out.add(dx, dy, node.count);
                continue;
            }
            if node.start < node.end {
                for k in node.start as usize..node.end as usize {
                    if self.index[k] != i {
                        let p = self.position[k];
                        out.add(y[0] - p[0], y[1] - p[1], 1.0);
                    }
                }
                continue;
            }
            for &c in node.children.iter().filter(|&&c| c != NONE) {
                stack[top] = c;
                top += 1;
            }
        }
        out
    }
}

impl QuadTree {
    /// The repulsion on every point (by original index), one leaf at a time: a cell is
    /// summarised for all the leaf's points when its side is below `theta` times its
    /// distance to the nearest of them could be (centre distance less the leaf's radius), so
    /// each point gets at least the accuracy of [`QuadTree::repulsion`] for a traversal
    /// shared by up to `LEAF` points.
    pub fn repulsions(&self, theta: f32) -> Vec<Repulsion> {
        let leaves: Vec<usize> = (0..self.nodes.len())
            .filter(|&n| self.nodes[n].start < self.nodes[n].end)
            .collect();
        let per_leaf: Vec<Vec<Repulsion>> = leaves
            .par_iter()
            .map(|&l| self.leaf_repulsion(l, theta))
            .collect();
        let mut out = vec![Repulsion::default(); self.index.len()];
        for (&l, reps) in leaves.iter().zip(per_leaf) {
            let leaf = &self.nodes[l];
            for (k, r) in (leaf.start as usize..leaf.end as usize).zip(reps) {
                out[self.index[k] as usize] = r;
            }
        }
        out
    }

    fn leaf_repulsion(&self, leaf: usize, theta: f32) -> Vec<Repulsion> {
        let own = &self.nodes[leaf];
        let points = &self.position[own.start as usize..own.end as usize];
        let (lo, hi) = bounds(points);
        let centre = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0];
        let radius = (hi[0] - lo[0]).hypot(hi[1] - lo[1]) / 2.0;
        let mut out = vec![Repulsion::default(); points.len()];
        let mut stack = [0u32; 4 * MAX_DEPTH + 4];
        let mut top = 1;
        while top > 0 {
            top -= 1;
            let node_id = stack[top] as usize;
            let node = &self.nodes[node_id];
            let gap = (centre[0] - node.com[0]).hypot(centre[1] - node.com[1]) - radius;
            if gap > 0.0 && node.far(gap * gap, theta * theta) && !node.holds(centre) {
                for (r, y) in out.iter_mut().zip(points) {
                    r.add(y[0] - node.com[0], y[1] - node.com[1], node.count);
                }
                continue;
            }
            if node.start < node.end {
                for (a, (r, y)) in out.iter_mut().zip(points).enumerate() {
                    for k in node.start as usize..node.end as usize {
                        if node_id != leaf || k != own.start as usize + a {
                            let p = self.position[k];
                            r.add(y[0] - p[0], y[1] - p[1], 1.0);
                        }
                    }
                }
                continue;
            }
            for &c in node.children.iter().filter(|&&c| c != NONE) {
                stack[top] = c;
                top += 1;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn exact(points: &[[f32; 2]], i: usize) -> Repulsion {
        let mut out = Repulsion::default();
        for (_, p) in points.iter().enumerate().filter(|&(j, _)| j != i) {
            let (dx, dy) = (points[i][0] - p[0], points[i][1] - p[1]);
            let w = 1.0 / (1.0 + dx * dx + dy * dy);
            out.z += w;
            out.force[0] += w * w * dx;
            out.force[1] += w * w * dy;
        }
        out
    }

    fn map(n: usize) -> Vec<[f32; 2]> {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let mut points: Vec<[f32; 2]> = (0..n)
            .map(|_| {
                [
                    rng.random::<f32>() * 40.0 - 20.0,
                    rng.random::<f32>() * 10.0,
                ]
            })
            .collect();
        points.extend_from_slice(&[[3.0, 3.0]; 20]); // duplicates beyond a leaf's size
        points
    }

    #[test]
    fn theta_zero_is_the_exact_sum_and_theta_half_is_close() {
        let points = map(500);
        let tree = QuadTree::build(&points);
        let (mut error2, mut force2, mut z_error, mut z) = (0.0, 0.0, 0.0, 0.0);
        for i in 0..points.len() {
            let want = exact(&points, i);
            let got = tree.repulsion(i as u32, points[i], 0.0);
            let scale = want.force[0].hypot(want.force[1]).max(1e-3);
            let error = (got.force[0] - want.force[0]).hypot(got.force[1] - want.force[1]);
            assert!(
                error / scale < 1e-4 && (got.z - want.z).abs() / want.z < 1e-5,
                "point {i}: {got:?} against {want:?}"
            );
            let got = tree.repulsion(i as u32, points[i], 0.5);
            error2 +=
                (got.force[0] - want.force[0]).powi(2) + (got.force[1] - want.force[1]).powi(2);
            force2 += want.force[0].powi(2) + want.force[1].powi(2);
            z_error += (got.z - want.z).abs();
            z += want.z;
        }
        let all = tree.repulsions(0.0);
        for (i, (got, p)) in all.iter().zip(&points).enumerate() {
            let want = tree.repulsion(i as u32, *p, 0.0);
            let error = (got.force[0] - want.force[0]).hypot(got.force[1] - want.force[1]);
            assert!(
                error < 1e-5 && (got.z - want.z).abs() < 1e-4,
                "leafwise, point {i}"
            );
        }
        let (mut leaf_error2, mut leaf_z_error) = (0.0, 0.0);
        for (i, got) in tree.repulsions(0.5).iter().enumerate() {
            let want = exact(&points, i);
            leaf_error2 +=
                (got.force[0] - want.force[0]).powi(2) + (got.force[1] - want.force[1]).powi(2);
            leaf_z_error += (got.z - want.z).abs();
        }
        assert!(
            (leaf_error2 / force2).sqrt() < 0.05 && leaf_z_error / z < 0.01,
            "leafwise"
        );
        // Barnes-Hut at theta 0.5: a few per cent on the forces, less on Z.
        let force_error = (error2 / force2).sqrt();
        assert!(force_error < 0.05, "forces off by {force_error}");
        assert!(z_error / z < 0.01, "Z off by {}", z_error / z);
    }

    #[test]
    fn every_point_is_stored_once() {
        let points = map(300);
        let tree = QuadTree::build(&points);
        let mut seen = tree.index.clone();
        seen.sort();
        assert_eq!(seen, (0..points.len() as u32).collect::<Vec<_>>());
        for (k, &i) in tree.index.iter().enumerate() {
            assert_eq!(tree.position[k], points[i as usize]);
        }
    }
}
