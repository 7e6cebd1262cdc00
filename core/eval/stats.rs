//! Rank statistics for evaluation tables.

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
