//! t-SNE of latents keeps well-separated groups apart.

use groot_core::latent::{TsneOptions, tsne};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn two_clusters() -> Vec<Vec<f32>> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    (0..60)
        .map(|i| {
            let centre = if i < 30 { 0.0 } else { 10.0 };
            (0..8)
                .map(|_| centre + groot_core::train::batch::normal(&mut rng))
                .collect()
        })
        .collect()
}

#[test]
fn tsne_keeps_well_separated_clusters_apart() {
    let points = two_clusters();
    let options = TsneOptions {
        perplexity: 10.0,
        epochs: 500,
        ..TsneOptions::default()
    };
    let mut epochs = 0;
    let a = tsne(&points, options, |_| epochs += 1).unwrap();
    assert_eq!(epochs, 500, "progress sees every epoch");
    let centre = |r: std::ops::Range<usize>| {
        let n = r.len() as f32;
        r.fold([0.0f32; 2], |c, i| [c[0] + a[i][0] / n, c[1] + a[i][1] / n])
    };
    let (c0, c1) = (centre(0..30), centre(30..60));
    let spread = |r: std::ops::Range<usize>, c: [f32; 2]| {
        r.map(|i| ((a[i][0] - c[0]).powi(2) + (a[i][1] - c[1]).powi(2)).sqrt())
            .fold(0.0f32, f32::max)
    };
    let gap = ((c0[0] - c1[0]).powi(2) + (c0[1] - c1[1]).powi(2)).sqrt();
    assert!(
        gap > spread(0..30, c0) + spread(30..60, c1),
        "clusters overlap: gap {gap}"
    );
}

#[test]
fn a_perplexity_too_large_for_the_points_is_an_error() {
    let points = two_clusters();
    let e = tsne(
        &points,
        TsneOptions {
            perplexity: 50.0,
            ..TsneOptions::default()
        },
        |_| {},
    )
    .unwrap_err();
    assert!(e.to_string().contains("perplexity 50"), "{e}");
}
