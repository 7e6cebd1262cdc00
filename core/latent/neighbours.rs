//! Exact k nearest neighbours of every point, for t-SNE's input similarities and for
//! measuring how well a map keeps them: each row of squared distances is computed directly
//! (no |x|^2 - 2x.y cancellation) and its k smallest picked by a partial sort. Measured on
//! 10,000 latents of 64 numbers on 2 cores: faster than burn's matmul, whose 400 MB
//! product and its read-back took 0.9 s.

use anyhow::ensure;
use rayon::prelude::*;

/// One neighbour: its index and squared Euclidean distance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Neighbour {
    /// Index of the neighbouring point.
    pub index: u32,
    /// Squared Euclidean distance to it.
    pub distance2: f32,
}

/// The `k` nearest other points of every point, nearest first (ties by index).
pub fn nearest(points: &[Vec<f32>], k: usize) -> anyhow::Result<Vec<Vec<Neighbour>>> {
    let n = points.len();
    ensure!(
        k > 0 && k < n,
        "{k} neighbours asked of {n} points (1 to {} can be)",
        n.saturating_sub(1)
    );
    let dim = points[0].len();
    ensure!(
        points.iter().all(|p| p.len() == dim),
        "points differ in dimension"
    );
    Ok((0..n)
        .into_par_iter()
        .map_init(
            || (Vec::with_capacity(n), Vec::with_capacity(n)),
            |(row, scratch), i| {
                row.clear();
                row.extend(points.iter().enumerate().map(|(j, p)| {
                    if j == i {
                        f32::INFINITY
                    } else {
                        squared_distance(&points[i], p)
                    }
                }));
                pick(row, k, scratch)
            },
        )
        .collect())
}

/// The `k` smallest of `distance2` (the point itself is infinite there): the k-th smallest
/// found by a partial sort of a copy, then those below it, sorted.
fn pick(distance2: &[f32], k: usize, scratch: &mut Vec<f32>) -> Vec<Neighbour> {
    scratch.clear();
    scratch.extend_from_slice(distance2);
    let (_, &mut kth, _) = scratch.select_nth_unstable_by(k - 1, f32::total_cmp);
    let mut picked: Vec<Neighbour> = Vec::with_capacity(k);
    for pass in [true, false] {
        for (j, &d) in distance2.iter().enumerate() {
            let take = if pass { d < kth } else { d == kth };
            if take && picked.len() < k {
                picked.push(Neighbour {
                    index: j as u32,
                    distance2: d,
                });
            }
        }
    }
    picked.sort_by(|a, b| {
        a.distance2
            .total_cmp(&b.distance2)
            .then(a.index.cmp(&b.index))
    });
    picked
}

/// The share of each point's `k` nearest neighbours in `points` that are also among its `k`
/// nearest in `map`, averaged over points (1 keeps every neighbourhood; a random map keeps
/// about k / n).
pub fn knn_preservation(points: &[Vec<f32>], map: &[[f32; 2]], k: usize) -> anyhow::Result<f32> {
    ensure!(
        points.len() == map.len(),
        "{} points but {} map positions",
        points.len(),
        map.len()
    );
    let high = nearest(points, k)?;
    let flat: Vec<Vec<f32>> = map.iter().map(|p| p.to_vec()).collect();
    let low = nearest(&flat, k)?;
    let kept: usize = high
        .par_iter()
        .zip(&low)
        .map(|(h, l)| {
            h.iter()
                .filter(|a| l.iter().any(|b| b.index == a.index))
                .count()
        })
        .sum();
    Ok(kept as f32 / (k * points.len()) as f32)
}

/// |a - b|^2, summed in 8 lanes so that it vectorises.
fn squared_distance(a: &[f32], b: &[f32]) -> f32 {
    let mut lanes = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| (x - y) * (x - y))
        .sum();
    for (x, y) in ca.zip(cb) {
        for l in 0..8 {
            lanes[l] += (x[l] - y[l]) * (x[l] - y[l]);
        }
    }
    lanes.iter().sum::<f32>() + tail
}

/// `n` points in `dim` dimensions about 10 seeded centres (N(0, 16) per coordinate), each
/// point its centre plus N(0, 1) noise; the cluster of point i is i % 10. The synthetic input
/// of `groot bench tsne` and the t-SNE tests.
pub fn ten_clusters(n: usize, dim: usize, seed: u64) -> Vec<Vec<f32>> {
    use rand::SeedableRng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let normal = crate::seed::normal;
    let centres: Vec<Vec<f32>> = (0..10)
        .map(|_| (0..dim).map(|_| 4.0 * normal(&mut rng)).collect())
        .collect();
    (0..n)
        .map(|i| {
            centres[i % 10]
                .iter()
                .map(|c| c + normal(&mut rng))
                .collect()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn random_points(n: usize, dim: usize, seed: u64) -> Vec<Vec<f32>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| (0..dim).map(|_| rng.random::<f32>() * 10.0 + 5.0).collect())
            .collect()
    }

    #[test]
    fn nearest_matches_a_brute_force_search() {
        // A dimension that is not a multiple of the 8 lanes.
        let points = random_points(537, 11, 3);
        let k = 9;
        let found = nearest(&points, k).unwrap();
        for (i, row) in found.iter().enumerate() {
            let mut all: Vec<(f32, u32)> = (0..points.len())
                .filter(|&j| j != i)
                .map(|j| (squared_distance(&points[i], &points[j]), j as u32))
                .collect();
            all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
            let want: Vec<u32> = all[..k].iter().map(|p| p.1).collect();
            let got: Vec<u32> = row.iter().map(|p| p.index).collect();
            assert_eq!(got, want, "point {i}");
            assert_eq!(row[0].distance2, all[0].0, "exact distance, point {i}");
        }
    }

    #[test]
    fn a_map_that_is_the_data_keeps_every_neighbourhood_and_a_shuffled_one_few() {
        let points = random_points(300, 2, 5);
        let same: Vec<[f32; 2]> = points.iter().map(|p| [p[0], p[1]]).collect();
        assert_eq!(knn_preservation(&points, &same, 10).unwrap(), 1.0);
        let mut shuffled = same.clone();
        shuffled.rotate_left(150);
        let kept = knn_preservation(&points, &shuffled, 10).unwrap();
        assert!(kept < 0.1, "a shuffled map kept {kept}");
    }

    #[test]
    fn more_neighbours_than_points_is_an_error() {
        let e = nearest(&random_points(5, 2, 0), 5).unwrap_err();
        assert!(
            e.to_string().contains("5 neighbours asked of 5 points"),
            "{e}"
        );
    }
}
