//! t-SNE of latent means (van der Maaten 2014), with the schedule openTSNE and Belkina et al.
//! (2019) set: input similarities over each point's 3 x perplexity exact nearest neighbours,
//! a PCA start scaled to 1e-4, a third of the epochs with early exaggeration 12 and momentum
//! 0.5, the rest at momentum 0.8, learning rate n / 12, and Barnes-Hut repulsion. Every
//! point's forces are summed on its own, so the map is the same on any number of threads.

use anyhow::ensure;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use super::barnes_hut::QuadTree;
use super::neighbours::{Neighbour, nearest};
use crate::seed::normal;

/// Early exaggeration (openTSNE's and Belkina et al.'s).
const EXAGGERATION: f32 = 12.0;
/// Scale of the first coordinate of the start.
const START_STD: f64 = 1e-4;

/// How to run t-SNE.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TsneOptions {
    /// Effective number of neighbours; must be below (points - 1) / 3.
    pub perplexity: f32,
    /// Gradient-descent iterations, the first third with early exaggeration.
    pub epochs: usize,
    /// Barnes-Hut accuracy (0 is exact, larger is faster).
    pub theta: f32,
    /// Seeds the start where the data's principal plane is degenerate.
    pub seed: u64,
}

impl Default for TsneOptions {
    fn default() -> Self {
        Self {
            perplexity: 30.0,
            epochs: 750,
            theta: 0.5,
            seed: 0,
        }
    }
}

/// The symmetric input similarities P, row by row (each pair stored in both rows).
struct Affinities {
    rows: Vec<Vec<(u32, f32)>>,
}

/// 2-D coordinates of `points` (all of one dimension); `progress` sees each finished epoch.
pub fn tsne(
    points: &[Vec<f32>],
    options: TsneOptions,
    mut progress: impl FnMut(usize),
) -> anyhow::Result<Vec<[f32; 2]>> {
    let n = points.len();
    ensure!(n >= 4, "t-SNE needs at least 4 points, got {n}");
    ensure!(
        points.iter().all(|p| p.len() == points[0].len()),
        "t-SNE points differ in dimension"
    );
    let limit = (n - 1) as f32 / 3.0;
    ensure!(
        options.perplexity > 0.0 && options.perplexity < limit,
        "perplexity {} must be in (0, {limit:.1}) for {n} points",
        options.perplexity
    );
    let k = ((3.0 * options.perplexity) as usize).clamp(1, n - 1);
    let p = affinities(&nearest(points, k)?, options.perplexity);
    let mut y = pca_start(points, options.seed);
    let mut descent = Descent::new(n);
    let early = options.epochs / 3;
    for epoch in 0..options.epochs {
        let (exaggeration, momentum) = if epoch < early {
            (EXAGGERATION, 0.5)
        } else {
            (1.0, 0.8)
        };
        let grad = gradient(&p, &y, options.theta, exaggeration);
        descent.step(&mut y, &grad, momentum);
        progress(epoch);
    }
    Ok(y)
}

/// P_ij = (p_j|i + p_i|j) / 2n, where p_.|i is a Gaussian over i's neighbours whose
/// perplexity is `perplexity`.
fn affinities(neighbours: &[Vec<Neighbour>], perplexity: f32) -> Affinities {
    let n = neighbours.len();
    let conditional: Vec<Vec<f32>> = neighbours
        .par_iter()
        .map(|row| conditional(row, perplexity))
        .collect();
    let mut rows: Vec<Vec<(u32, f32)>> = vec![Vec::new(); n];
    for (i, (row, p)) in neighbours.iter().zip(&conditional).enumerate() {
        for (nb, &pji) in row.iter().zip(p) {
            let v = pji / (2 * n) as f32;
            rows[i].push((nb.index, v));
            rows[nb.index as usize].push((i as u32, v));
        }
    }
    rows.par_iter_mut().for_each(|row| {
        row.sort_by_key(|e| e.0);
        row.dedup_by(|later, kept| {
            let same = later.0 == kept.0;
            if same {
                kept.1 += later.1;
            }
            same
        });
    });
    Affinities { rows }
}

/// p_j|i over the neighbours (ascending squared distances), with the precision found by
/// bisection so that exp(entropy) = perplexity.
fn conditional(row: &[Neighbour], perplexity: f32) -> Vec<f32> {
    let d0 = row[0].distance2 as f64;
    let shifted: Vec<f64> = row.iter().map(|nb| nb.distance2 as f64 - d0).collect();
    let target = (perplexity as f64).ln();
    let mean = shifted.iter().sum::<f64>() / shifted.len() as f64;
    let mut beta = if mean > 0.0 { 1.0 / mean } else { 1.0 };
    let (mut lo, mut hi) = (0.0f64, f64::INFINITY);
    let mut p = vec![0.0f64; row.len()];
    for _ in 0..200 {
        let entropy = gaussian(&shifted, beta, &mut p);
        if (entropy - target).abs() < 1e-5 {
            break;
        }
        if entropy > target {
            lo = beta;
            beta = if hi.is_finite() {
                (beta + hi) / 2.0
            } else {
                2.0 * beta
            };
        } else {
            hi = beta;
            beta = (beta + lo) / 2.0;
        }
    }
    p.into_iter().map(|v| v as f32).collect()
}

/// Writes the normalised exp(-beta d) into `p` and returns its entropy (nats).
fn gaussian(distance: &[f64], beta: f64, p: &mut [f64]) -> f64 {
    for (q, &d) in p.iter_mut().zip(distance) {
        *q = (-beta * d).exp();
    }
    let sum: f64 = p.iter().sum();
    let mean_d: f64 = p.iter().zip(distance).map(|(q, d)| q * d).sum::<f64>() / sum;
    p.iter_mut().for_each(|q| *q /= sum);
    sum.ln() + beta * mean_d
}

/// dC/dy_i = 4 sum_j (exaggeration p_ij - q_ij) w_ij (y_i - y_j), w_ij = 1 / (1 + |y_i -
/// y_j|^2), q_ij = w_ij / Z: the attraction over P's neighbours, the repulsion from the
/// Barnes-Hut tree.
fn gradient(p: &Affinities, y: &[[f32; 2]], theta: f32, exaggeration: f32) -> Vec<[f32; 2]> {
    let repulsion = QuadTree::build(y).repulsions(theta);
    let z: f64 = repulsion.iter().map(|r| r.z as f64).sum();
    let z = z as f32;
    p.rows
        .par_iter()
        .zip(repulsion.par_iter())
        .enumerate()
        .map(|(i, (row, rep))| {
            let mut attraction = [0.0f32; 2];
            for &(j, pij) in row {
                let (dx, dy) = (y[i][0] - y[j as usize][0], y[i][1] - y[j as usize][1]);
                let pw = pij / (1.0 + dx * dx + dy * dy);
                attraction[0] += pw * dx;
                attraction[1] += pw * dy;
            }
            std::array::from_fn(|a| 4.0 * (exaggeration * attraction[a] - rep.force[a] / z))
        })
        .collect()
}

/// Gradient descent with momentum and per-coordinate gains (Jacobs' delta-bar-delta).
struct Descent {
    update: Vec<[f32; 2]>,
    gains: Vec<[f32; 2]>,
    learning_rate: f32,
}

impl Descent {
    fn new(n: usize) -> Self {
        Self {
            update: vec![[0.0; 2]; n],
            gains: vec![[1.0; 2]; n],
            learning_rate: (n as f32 / EXAGGERATION).max(50.0),
        }
    }

    /// One step, then the map is re-centred.
    fn step(&mut self, y: &mut [[f32; 2]], grad: &[[f32; 2]], momentum: f32) {
        let mut mean = [0.0f64; 2];
        for (((yi, g), u), gain) in y
            .iter_mut()
            .zip(grad)
            .zip(&mut self.update)
            .zip(&mut self.gains)
        {
            for a in 0..2 {
                gain[a] = if (g[a] > 0.0) != (u[a] > 0.0) {
                    gain[a] + 0.2
                } else {
                    (gain[a] * 0.8).max(0.01)
                };
                u[a] = momentum * u[a] - self.learning_rate * gain[a] * g[a];
                yi[a] += u[a];
                mean[a] += yi[a] as f64;
            }
        }
        let n = y.len() as f64;
        for yi in y.iter_mut() {
            for a in 0..2 {
                yi[a] -= (mean[a] / n) as f32;
            }
        }
    }
}

/// The points projected on their first two principal axes, scaled so that the first has
/// standard deviation 1e-4; an axis without variance is filled with seeded noise.
fn pca_start(points: &[Vec<f32>], seed: u64) -> Vec<[f32; 2]> {
    let (n, dim) = (points.len(), points[0].len());
    let mut mean = vec![0.0f64; dim];
    for p in points {
        mean.iter_mut()
            .zip(p)
            .for_each(|(m, &v)| *m += v as f64 / n as f64);
    }
    let centred: Vec<Vec<f64>> = points
        .iter()
        .map(|p| p.iter().zip(&mean).map(|(&v, m)| v as f64 - m).collect())
        .collect();
    let mut covariance = vec![vec![0.0f64; dim]; dim];
    for c in &centred {
        for a in 0..dim {
            for b in 0..dim {
                covariance[a][b] += c[a] * c[b];
            }
        }
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let first = top_eigenvector(&covariance, &mut rng);
    deflate(&mut covariance, &first);
    let second = top_eigenvector(&covariance, &mut rng);
    let project = |axis: &[f64]| -> Vec<f64> {
        centred
            .iter()
            .map(|c| c.iter().zip(axis).map(|(x, a)| x * a).sum())
            .collect()
    };
    let (u, v) = (project(&first), project(&second));
    let scale = std_dev(&u);
    let axis = |values: Vec<f64>, rng: &mut ChaCha8Rng| -> Vec<f32> {
        if scale > 0.0 && std_dev(&values) > 1e-6 * scale {
            values
                .iter()
                .map(|x| (x / scale * START_STD) as f32)
                .collect()
        } else {
            (0..n).map(|_| START_STD as f32 * normal(rng)).collect()
        }
    };
    let (u, v) = (axis(u, &mut rng), axis(v, &mut rng));
    u.into_iter().zip(v).map(|(a, b)| [a, b]).collect()
}

/// The unit eigenvector of the largest eigenvalue of a symmetric positive semi-definite
/// matrix, by power iteration from a seeded start.
fn top_eigenvector(m: &[Vec<f64>], rng: &mut ChaCha8Rng) -> Vec<f64> {
    let mut v: Vec<f64> = (0..m.len()).map(|_| normal(rng) as f64).collect();
    for _ in 0..300 {
        let next: Vec<f64> = m
            .iter()
            .map(|row| row.iter().zip(&v).map(|(a, b)| a * b).sum())
            .collect();
        let norm = next.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm == 0.0 {
            break;
        }
        v = next.into_iter().map(|x| x / norm).collect();
    }
    v
}

/// m - lambda v v^T for the unit eigenvector v.
fn deflate(m: &mut [Vec<f64>], v: &[f64]) {
    let mv: Vec<f64> = m
        .iter()
        .map(|row| row.iter().zip(v).map(|(a, b)| a * b).sum())
        .collect();
    let lambda: f64 = mv.iter().zip(v).map(|(a, b)| a * b).sum();
    for (a, row) in m.iter_mut().enumerate() {
        for (b, x) in row.iter_mut().enumerate() {
            *x -= lambda * v[a] * v[b];
        }
    }
}

fn std_dev(x: &[f64]) -> f64 {
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / x.len() as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    fn random_points(n: usize, dim: usize, seed: u64) -> Vec<Vec<f32>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| (0..dim).map(|_| rng.random::<f32>() * 4.0).collect())
            .collect()
    }

    #[test]
    fn each_conditional_distribution_has_the_asked_perplexity() {
        let points = random_points(200, 5, 1);
        for row in nearest(&points, 90).unwrap().iter().step_by(17) {
            let p = conditional(row, 30.0);
            let entropy: f64 = p
                .iter()
                .filter(|&&q| q > 0.0)
                .map(|&q| -(q as f64) * (q as f64).ln())
                .sum();
            assert!((entropy.exp() - 30.0).abs() < 0.01, "{}", entropy.exp());
            assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-5);
            assert!(p.windows(2).all(|w| w[0] >= w[1]), "nearer is likelier");
        }
    }

    #[test]
    fn affinities_are_symmetric_and_sum_to_one() {
        let points = random_points(100, 3, 2);
        let p = affinities(&nearest(&points, 30).unwrap(), 10.0);
        let total: f64 = p.rows.iter().flatten().map(|e| e.1 as f64).sum();
        assert!((total - 1.0).abs() < 1e-5, "{total}");
        for (i, row) in p.rows.iter().enumerate() {
            for &(j, v) in row {
                let back = p.rows[j as usize].iter().find(|e| e.0 == i as u32).unwrap();
                assert_eq!(back.1, v, "P_{i}{j} against P_{j}{i}");
            }
        }
    }

    /// KL(P || Q) of a map, in f64.
    fn kl(p: &Affinities, y: &[[f32; 2]]) -> f64 {
        let w = |i: usize, j: usize| {
            let (dx, dy) = (
                y[i][0] as f64 - y[j][0] as f64,
                y[i][1] as f64 - y[j][1] as f64,
            );
            1.0 / (1.0 + dx * dx + dy * dy)
        };
        let n = y.len();
        let z: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| w(i, j))
            .sum();
        p.rows
            .iter()
            .enumerate()
            .flat_map(|(i, row)| row.iter().map(move |&(j, v)| (i, j as usize, v as f64)))
            .map(|(i, j, v)| v * (v / (w(i, j) / z)).ln())
            .sum()
    }

    #[test]
    fn the_gradient_is_the_derivative_of_kl() {
        let points = random_points(40, 4, 3);
        let p = affinities(&nearest(&points, 15).unwrap(), 5.0);
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let y: Vec<[f32; 2]> = (0..40)
            .map(|_| [2.0 * normal(&mut rng), 2.0 * normal(&mut rng)])
            .collect();
        let grad = gradient(&p, &y, 0.0, 1.0);
        let h = 1e-3f32;
        for i in [0, 7, 23, 39] {
            for a in 0..2 {
                let (mut up, mut down) = (y.clone(), y.clone());
                up[i][a] += h;
                down[i][a] -= h;
                let numeric = (kl(&p, &up) - kl(&p, &down)) / (2.0 * h as f64);
                let analytic = grad[i][a] as f64;
                assert!(
                    (numeric - analytic).abs() < 1e-3 * analytic.abs().max(1e-2),
                    "dC/dy[{i}][{a}]: {analytic} against finite differences {numeric}"
                );
            }
        }
    }

    #[test]
    fn the_start_lies_along_the_principal_axes() {
        // Points spread 10x more along (1, 1, 0) than along (0, 0, 1).
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let points: Vec<Vec<f32>> = (0..300)
            .map(|_| {
                let (a, b) = (10.0 * normal(&mut rng), normal(&mut rng));
                vec![a, a, b]
            })
            .collect();
        let y = pca_start(&points, 0);
        let first: Vec<f64> = y.iter().map(|p| p[0] as f64).collect();
        assert!((std_dev(&first) - START_STD).abs() < 1e-9);
        // The first coordinate is the point's position along (1, 1, 0), up to sign.
        let along: Vec<f64> = points.iter().map(|p| p[0] as f64).collect();
        let corr: f64 = first.iter().zip(&along).map(|(u, v)| u * v).sum::<f64>()
            / (std_dev(&first) * std_dev(&along) * 300.0);
        assert!(corr.abs() > 0.999, "correlation {corr}");
    }
}
