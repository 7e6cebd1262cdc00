//! t-SNE of latent means (Barnes-Hut, parallel; bhtsne 0.7, see DESIGN §2). The initial
//! layout is seeded, but the parallel Barnes-Hut sums are not reduced in a fixed order, so two
//! runs on the same points differ slightly (measured: the same clusters, other coordinates).

use anyhow::ensure;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::train::batch::normal;

/// How to run t-SNE.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TsneOptions {
    /// Effective number of neighbours; must be below (points - 1) / 3.
    pub perplexity: f32,
    /// Gradient-descent iterations.
    pub epochs: usize,
    /// Barnes-Hut accuracy (0 is exact, larger is faster).
    pub theta: f32,
    /// Seeds the initial layout.
    pub seed: u64,
}

impl Default for TsneOptions {
    fn default() -> Self {
        Self {
            perplexity: 30.0,
            epochs: 1000,
            theta: 0.5,
            seed: 0,
        }
    }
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
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
    let initial: Vec<f32> = (0..2 * n).map(|_| 1e-4 * normal(&mut rng)).collect();
    let samples: Vec<&[f32]> = points.iter().map(|p| p.as_slice()).collect();
    let mut tsne = bhtsne::tSNE::<f32, &[f32], 2>::new(&samples);
    tsne.perplexity(options.perplexity)
        .epochs(options.epochs)
        .initial_embedding(initial)
        .epoch_callback(move |epoch, _| progress(epoch))
        .barnes_hut(options.theta, |a, b| {
            a.iter()
                .zip(b.iter())
                .map(|(x, y)| (x - y).powi(2))
                .sum::<f32>()
                .sqrt()
        });
    Ok(tsne.embedding().chunks(2).map(|c| [c[0], c[1]]).collect())
}
