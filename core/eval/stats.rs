//! Rank statistics for evaluation tables.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Ranks of `values` from 1, ties given the mean of the ranks they span.
pub fn average_ranks(values: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let mut ranks = vec![0.0; values.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && values[order[j + 1]] == values[order[i]] {
            j += 1;
        }
        let rank = (i + j) as f64 / 2.0 + 1.0;
        order[i..=j].iter().for_each(|&k| ranks[k] = rank);
        i = j + 1;
    }
    ranks
}

/// Spearman's rank correlation of paired samples (Pearson's on average ranks); None when
/// fewer than two pairs or either side is constant.
pub fn spearman(x: &[f64], y: &[f64]) -> Option<f64> {
    assert_eq!(x.len(), y.len(), "paired samples");
    if x.len() < 2 {
        return None;
    }
    pearson(&average_ranks(x), &average_ranks(y))
}

/// A 95% bootstrap interval of Spearman's correlation between each group's `x` and the
/// values `y` it holds: each group's values are redrawn with replacement (as many as it
/// has) `resamples` times, seeded, and the 2.5th and 97.5th percentiles of the
/// correlations taken. None when the correlation itself is undefined. Where the groups do
/// not overlap at all, redrawing can only add ties, which raise the correlation, so the
/// interval then lies at or above the sample's.
pub fn spearman_interval(
    groups: &[(f64, &[f64])],
    resamples: usize,
    seed: u64,
) -> Option<[f64; 2]> {
    let x: Vec<f64> = groups
        .iter()
        .flat_map(|(x, ys)| std::iter::repeat_n(*x, ys.len()))
        .collect();
    let y: Vec<f64> = groups
        .iter()
        .flat_map(|(_, ys)| ys.iter().copied())
        .collect();
    spearman(&x, &y)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut drawn = Vec::with_capacity(y.len());
    let mut rhos: Vec<f64> = (0..resamples)
        .map(|_| {
            drawn.clear();
            for (_, ys) in groups {
                drawn.extend((0..ys.len()).map(|_| ys[rng.random_range(0..ys.len())]));
            }
            spearman(&x, &drawn).unwrap_or(0.0) // a draw of equal values shows no order
        })
        .collect();
    rhos.sort_by(f64::total_cmp);
    let at = |q: f64| rhos[((q * (resamples - 1) as f64).round() as usize).min(resamples - 1)];
    (resamples > 0).then(|| [at(0.025), at(0.975)])
}

fn pearson(x: &[f64], y: &[f64]) -> Option<f64> {
    let n = x.len() as f64;
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let cov: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let vx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    let vy: f64 = y.iter().map(|b| (b - my).powi(2)).sum();
    (vx > 0.0 && vy > 0.0).then(|| cov / (vx * vy).sqrt())
}

/// Mean and standard error of the mean (0 for a single sample).
pub fn mean_and_error(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bootstrap_interval_holds_the_correlation_and_tells_order_from_noise() {
        let ordered: [(f64, &[f64]); 3] = [
            (-1.0, &[-1.3, -1.1, -0.9, -1.2]),
            (0.0, &[-0.2, 0.1, 0.0, 0.2]),
            (1.0, &[0.9, 1.2, 1.1, 0.8]),
        ];
        let [lo, _] = spearman_interval(&ordered, 500, 1).unwrap();
        assert!(lo > 0.8, "groups that never overlap: {lo}");
        // Groups that overlap but rise, as rollouts do: the interval holds the correlation
        // (0.718 here) and stays above 0.
        let rising: [(f64, &[f64]); 3] = [
            (-1.0, &[-1.2, -0.4, -0.9, 0.1, -0.6]),
            (0.0, &[-0.5, 0.2, -0.1, 0.6, 0.0]),
            (1.0, &[0.3, -0.2, 0.9, 1.1, 0.5]),
        ];
        let [lo, hi] = spearman_interval(&rising, 500, 1).unwrap();
        let (x, y): (Vec<f64>, Vec<f64>) = rising
            .iter()
            .flat_map(|(x, ys)| ys.iter().map(move |y| (*x, *y)))
            .unzip();
        let rho = spearman(&x, &y).unwrap();
        assert!((rho - 0.718).abs() < 1e-3, "{rho}");
        assert!(0.0 < lo && lo < rho && rho < hi, "{lo} {rho} {hi}");
        // The same values under every target: no order, and the interval says so.
        let same: &[f64] = &[-1.0, 0.5, 0.2, -0.3, 1.1, 0.0];
        let [lo, hi] =
            spearman_interval(&[(-1.0, same), (0.0, same), (1.0, same)], 500, 1).unwrap();
        assert!(lo < 0.0 && hi > 0.0, "{lo} {hi}");
        assert_eq!(
            spearman_interval(&ordered, 500, 1),
            spearman_interval(&ordered, 500, 1),
            "seeded"
        );
        assert_eq!(spearman_interval(&[(0.0, &[1.0, 2.0])], 500, 1), None);
    }

    #[test]
    fn ties_share_their_mean_rank() {
        assert_eq!(
            average_ranks(&[3.0, 1.0, 3.0, 2.0]),
            vec![3.5, 1.0, 3.5, 2.0]
        );
    }

    #[test]
    fn spearman_sees_order_not_scale() {
        let x = [-1.0, -1.0, 0.0, 0.0, 1.0, 1.0];
        let rising = [-5.0, -4.0, 0.5, 0.7, 100.0, 300.0];
        assert!((spearman(&x, &rising).unwrap() - 0.956_182_887).abs() < 1e-6);
        let falling: Vec<f64> = rising.iter().map(|v| -v).collect();
        assert!((spearman(&x, &falling).unwrap() + 0.956_182_887).abs() < 1e-6);
        assert_eq!(
            spearman(&x, &[1.0; 6]),
            None,
            "a constant side has no correlation"
        );
        assert_eq!(spearman(&[1.0], &[2.0]), None);
    }

    #[test]
    fn the_standard_error_shrinks_with_the_square_root_of_the_count() {
        let (mean, error) = mean_and_error(&[1.0, 3.0]);
        assert_eq!(mean, 2.0);
        assert!((error - 1.0).abs() < 1e-12);
        assert_eq!(mean_and_error(&[4.0]), (4.0, 0.0));
    }
}
